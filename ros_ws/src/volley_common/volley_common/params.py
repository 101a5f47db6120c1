"""Each node parameter declared once: a :class:`ParameterSpec` of :class:`Param` entries.

One spec per node drives ``declare_parameter`` (with the ParameterDescriptor's description,
range and allowed values), the defaults and range checks of the pure library's config
dataclass, the check of the YAML files (every key a declared parameter of its node) and,
through the declared parameters, ``docs/parameters.md`` (``volley docs``).

Written by hand rather than with ``generate_parameter_library``: that library generates
C++/Python from YAML at build time with ament_cmake, which this pip-installed workspace
does not have. The spec is plain Python, so the pure libraries import it without rclpy.

    SPEC = ParameterSpec(
        Param("compute_budget", 0.04, "Δt_comp of Fig. 4, s", range=(0.001, 1.0)),
        Param("bound_method", "mixed", "torque bounds (Sec. IV)", choices=("mixed", "analytic")),
    )
    values = SPEC.declare(node)          # name -> value, validated

Rules across parameters (``min_lead < max_lead``) are :class:`Rule` entries of the spec,
checked with the ranges; their words go into each named parameter's
``additional_constraints`` (and so into docs/parameters.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Callable


class ParameterValueError(ValueError):
    """A parameter value outside its declared range or allowed values; names the parameter."""


@dataclass(frozen=True)
class Param:
    """One parameter: ``default`` is its value, or an rclpy ``Parameter.Type`` name such as
    ``"INTEGER_ARRAY"`` for an array declared without a value (``unset_type``)."""

    name: str
    default: Any
    description: str
    range: tuple[float, float] | None = None  # inclusive; ints use an IntegerRange
    choices: tuple[str, ...] | None = None
    read_only: bool = True
    unset_type: str | None = None
    constraints: str = ""  # more rules in words (ParameterDescriptor.additional_constraints)

    def check(self, value) -> None:
        """ParameterValueError when ``value`` is outside the range or the choices."""
        if value is None:
            return
        if self.choices is not None and value not in self.choices:
            raise ParameterValueError(f"{self.name} must be one of {', '.join(self.choices)}, got {value!r}")
        if self.range is not None:
            lo, hi = self.range
            values = value if isinstance(value, (list, tuple)) else [value]
            for v in values:
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and lo <= v <= hi):
                    raise ParameterValueError(f"{self.name} must be in [{lo:g}, {hi:g}], got {value!r}")

    def descriptor(self):
        """The rclpy ParameterDescriptor: description, read-only, range or allowed values."""
        from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

        d = ParameterDescriptor(description=self.description, read_only=self.read_only)
        scalar = self.default if not isinstance(self.default, (list, tuple)) else None
        if self.range is not None and isinstance(scalar, int) and not isinstance(scalar, bool):
            d.integer_range = [IntegerRange(from_value=int(self.range[0]), to_value=int(self.range[1]), step=1)]
        elif self.range is not None and isinstance(scalar, float):
            d.floating_point_range = [
                FloatingPointRange(from_value=float(self.range[0]), to_value=float(self.range[1]))
            ]
        elif self.range is not None:
            d.additional_constraints = f"each value in [{self.range[0]:g}, {self.range[1]:g}]"
        if self.choices is not None:
            d.additional_constraints = "one of: " + ", ".join(self.choices)
        if self.constraints:
            d.additional_constraints = self.constraints
        if self.unset_type is not None:
            from rcl_interfaces.msg import ParameterType

            d.type = getattr(ParameterType, f"PARAMETER_{self.unset_type}")
        return d


@dataclass(frozen=True)
class Rule:
    """A rule across parameters: ``holds(values)`` is true when ``names`` agree; ``says``
    is the rule in words (the error message and the parameters' constraints)."""

    names: tuple[str, ...]
    holds: Callable[[dict], bool]
    says: str


def less_than(lo: str, hi: str) -> Rule:
    """The rule ``lo < hi``."""
    return Rule((lo, hi), lambda v: v[lo] < v[hi], f"{lo} must be less than {hi}")


class ParameterSpec:
    """The parameters of one node, in declaration order, and the rules across them."""

    def __init__(self, *params: Param, rules: tuple[Rule, ...] = ()):
        self.params = {p.name: p for p in params}
        if len(self.params) != len(params):
            raise ValueError("a parameter is declared twice")
        self.rules = tuple(rules)
        for rule in self.rules:
            for name in rule.names:
                p = self.params[name]  # (scalar ranges stay in the descriptor's own fields)
                self.params[name] = replace(p, constraints="; ".join(x for x in (p.constraints, rule.says) if x))

    def __iter__(self):
        return iter(self.params.values())

    def __contains__(self, name: str) -> bool:
        return name in self.params

    def __add__(self, other: ParameterSpec) -> ParameterSpec:
        spec = ParameterSpec(*self, *other)
        spec.rules = self.rules + other.rules  # the constraints' words are in the params already
        return spec

    def default(self, name: str):
        return self.params[name].default

    def defaults(self) -> dict:
        return {p.name: p.default for p in self if p.unset_type is None}

    def check(self, values: dict) -> None:
        """ParameterValueError for an unknown name, a value outside its range or choices, or
        values that break a rule (rules whose parameters are all in ``values``)."""
        for name, value in values.items():
            if name not in self.params:
                raise ParameterValueError(f"unknown parameter {name!r} (declared: {', '.join(self.params)})")
            self.params[name].check(value)
        for rule in self.rules:
            if all(n in values for n in rule.names) and not rule.holds(values):
                got = ", ".join(f"{n}={values[n]!r}" for n in rule.names)
                raise ParameterValueError(f"{rule.says}, got {got}")

    def declare(self, node) -> dict:
        """Declare every parameter on ``node`` (rclpy); returns name -> value, checked."""
        from rclpy.parameter import Parameter

        values = {}
        for p in self:
            default = getattr(Parameter.Type, p.unset_type) if p.unset_type else p.default
            values[p.name] = node.declare_parameter(p.name, default, p.descriptor()).value
        self.check(values)
        return values

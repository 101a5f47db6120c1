"""``/<robot>/feasibility``: the planner's verdict on each hit request (pure Python + numpy).

One DiagnosticStatus per plan, stamped with the sim time of the verdict, name
``<robot>/deformation_planner``, level OK (execute) or WARN (stop). Its KeyValues (strings):

  plan_id, verdict      the planner's counter; ``Verdict``: execute | stop
  stop_kind             ``StopKind`` on a stop (why), empty on execute
  motion_id             the stored motion deformed (execute), else empty
  return_scale          the return's duration / the motion's own (execute), else empty
  bound_method          mixed | analytic | inf_norm (Sec. IV)
  compute_time_ms       wall ms from the request's receipt to the verdict
  t_request, t_start, t_hit, t_final   sim s ("nan" where a stop has none)
  min_margin            JSON list of 3 (Nm; nulls on a stop): τ_nom − max |τ| per joint
  reasons               JSON list of strings (why it stopped; empty on execute)
  initial_error         JSON {"e": 3, "ed": 3} or null: the |e|, |ė| bounds at t_start the
                        plan was certified from (eq. 30's initial term); null: zero assumed
  bounds                execute only: JSON {"t": K+1 interval edges (sim s), "lo": K×3,
                        "hi": K×3, "e": K×3, "ed": K×3}: the certified commanded-torque
                        enclosure per interval (eqs. 32–39) and the tracking-error bounds (eq. 30);
                        from t_start to t_final, then on past it over the hold after the plan
                        (the controller holding the last point), which the planner certifies too

The planner builds them (``encode``); the referee, the strategy and the report read them
(``decode``). ``plan_in_force`` is the one rule for which plan the arm follows, and
``certified_until`` for how long its bounds cover the commands (to their last edge).
"""

from __future__ import annotations

import enum
import json
import math
from dataclasses import dataclass, field
from typing import Callable, Sequence, TypeVar

import numpy as np

from .contract import ContractError


class Verdict(enum.StrEnum):
    EXECUTE = "execute"
    STOP = "stop"


class StopKind(enum.StrEnum):
    """Why a request was not executed."""

    INFEASIBLE = "infeasible"  # Algorithm 1 certified no motion
    COMPUTE_BUDGET = "compute_budget"  # the budget ran out before a certificate
    STALE = "stale"  # the request came too close to (or after) its hit
    LATE = "late"  # the plan's start passed while computing
    NO_CONTROLLER = "no_controller"  # no controller reads the trajectory topic


class FeasibilityError(ContractError):
    """A feasibility status that cannot be used; ``field`` names the offending key."""


@dataclass
class CertifiedBounds:
    """Per interval k of the grid t[k]..t[k+1]: the commanded-torque enclosure [lo, hi] and
    (when given) the tracking-error bounds |e| ≤ e, |ė| ≤ ed (K×3 each)."""

    t: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    e: np.ndarray | None = None
    ed: np.ndarray | None = None


@dataclass
class FeasibilityRecord:
    plan_id: str
    verdict: Verdict
    stop_kind: StopKind | None = None
    motion_id: str = ""
    return_scale: float | None = None
    bound_method: str = ""
    compute_time_ms: float = math.nan
    t_request: float = math.nan
    t_start: float = math.nan
    t_hit: float = math.nan
    t_final: float = math.nan
    min_margin: list = field(default_factory=lambda: [None, None, None])
    reasons: list = field(default_factory=list)
    initial_error: dict | None = None
    bounds: CertifiedBounds | None = None

    @property
    def executed(self) -> bool:
        return self.verdict == Verdict.EXECUTE


TIMES = ("t_request", "t_start", "t_hit", "t_final")
REQUIRED = ("plan_id", "verdict", "motion_id", "compute_time_ms", *TIMES, "min_margin", "reasons")


def _sec(t: float) -> str:
    return "nan" if not math.isfinite(t) else f"{t:.9f}"


def encode(rec: FeasibilityRecord) -> list[tuple[str, str]]:
    """The status's KeyValues (module docstring) of ``rec``."""
    ok = rec.executed
    values = [
        ("plan_id", str(rec.plan_id)),
        ("verdict", str(rec.verdict)),
        ("motion_id", rec.motion_id if ok else ""),
        ("return_scale", f"{rec.return_scale:g}" if ok and rec.return_scale is not None else ""),
        ("bound_method", rec.bound_method),
        ("compute_time_ms", f"{rec.compute_time_ms:.3f}"),
        *((k, _sec(getattr(rec, k))) for k in TIMES),
        ("min_margin", json.dumps(rec.min_margin if ok else [None, None, None])),
        ("reasons", json.dumps([] if ok else [str(r) for r in rec.reasons])),
        ("stop_kind", "" if ok else str(rec.stop_kind or "")),
        ("initial_error", json.dumps(rec.initial_error)),
    ]
    if ok and rec.bounds is not None:
        values.append(("bounds", bounds_json(rec.bounds)))
    return values


def bounds_json(b: CertifiedBounds) -> str:
    """``json.dumps({"t": .., "lo": .., "hi": .., "e": .., "ed": ..})`` of the arrays (``e``,
    ``ed`` when given), the same text: float arrays of 1 or 2 dimensions through the compiled
    formatter (volley_common.float_json: repr's digits in one pass; imported here only, so
    the readers never load numba), anything else through json.dumps."""
    arrays = {k: np.asarray(getattr(b, k)) for k in ("t", "lo", "hi", "e", "ed") if getattr(b, k) is not None}
    fast = [
        k
        for k, a in arrays.items()
        if a.dtype.kind == "f" and a.itemsize <= 8 and (a.ndim == 1 or (a.ndim == 2 and a.shape[1] > 0))
    ]
    texts = {k: json.dumps(a.tolist()) for k, a in arrays.items() if k not in fast}
    if fast:
        try:
            from . import float_json
        except ImportError:  # numba missing: the same text, slower
            texts.update({k: json.dumps(arrays[k].tolist()) for k in fast})
        else:
            texts.update(zip(fast, float_json.dumps_arrays([arrays[k] for k in fast])))
    return "{" + ", ".join(f"{json.dumps(k)}: {texts[k]}" for k in arrays) + "}"


def _json(values: dict, key: str):
    try:
        return json.loads(values[key])
    except (TypeError, ValueError) as err:
        raise FeasibilityError(key, f"not JSON: {err}") from None


def _times(values: dict, executed: bool) -> dict:
    out = {}
    for k in ("compute_time_ms", *TIMES):
        try:
            out[k] = float(values[k])
        except (TypeError, ValueError):
            if executed:
                raise FeasibilityError(k, f"not a number: {values[k]!r}") from None
            out[k] = math.nan
        if executed and not math.isfinite(out[k]):  # a stop may have no motion times
            raise FeasibilityError(k, f"not finite: {values[k]!r}")
    return out


def decode(values: dict) -> FeasibilityRecord:
    """The record of a status's KeyValues (key -> string); raises FeasibilityError naming the
    key of anything missing or malformed."""
    missing = [k for k in REQUIRED if k not in values]
    if missing:
        raise FeasibilityError(missing[0], f"missing (keys present: {sorted(values)})")
    try:
        verdict = Verdict(values["verdict"])
    except ValueError:
        raise FeasibilityError("verdict", f"{values['verdict']!r}, expected 'execute' or 'stop'") from None
    executed = verdict == Verdict.EXECUTE
    times = _times(values, executed)
    margin, reasons = _json(values, "min_margin"), _json(values, "reasons")
    if not isinstance(reasons, list):
        raise FeasibilityError("reasons", "not a JSON list")
    rec = FeasibilityRecord(
        str(values["plan_id"]),
        verdict,
        motion_id=str(values["motion_id"]),
        bound_method=str(values.get("bound_method", "")),
        **times,
        min_margin=margin if isinstance(margin, list) else [margin],
        reasons=reasons,
        initial_error=_json(values, "initial_error") if values.get("initial_error") else None,
    )
    if not executed:
        kind = values.get("stop_kind", "")
        try:
            rec.stop_kind = StopKind(kind) if kind else None
        except ValueError:
            raise FeasibilityError("stop_kind", f"{kind!r}, expected one of {[k.value for k in StopKind]}") from None
        return rec
    if values.get("return_scale"):
        rec.return_scale = float(values["return_scale"])
    if not rec.t_start <= rec.t_hit <= rec.t_final:
        raise FeasibilityError(
            "t_final", f"t_start {rec.t_start}, t_hit {rec.t_hit}, t_final {rec.t_final}: not in order"
        )
    rec.bounds = _bounds(values)
    return rec


def _bounds(values: dict) -> CertifiedBounds:
    if "bounds" not in values:
        raise FeasibilityError("bounds", "missing on an execute verdict")
    b = _json(values, "bounds")
    if not isinstance(b, dict) or not {"t", "lo", "hi"} <= set(b):
        raise FeasibilityError("bounds", "needs a JSON object with 't', 'lo' and 'hi'")
    try:
        arrays = {k: np.asarray(v, float) for k, v in b.items() if k in ("t", "lo", "hi", "e", "ed")}
    except (TypeError, ValueError) as err:
        raise FeasibilityError("bounds", f"not numeric: {err}") from None
    edges = arrays.pop("t").reshape(-1)
    k = edges.size - 1
    if k < 1 or not np.all(np.isfinite(edges)) or np.any(np.diff(edges) <= 0):
        raise FeasibilityError("bounds.t", "needs >= 2 finite, strictly increasing edges")
    for name, a in arrays.items():
        if a.shape != (k, 3):
            raise FeasibilityError(f"bounds.{name}", f"shape {a.shape}, expected ({k}, 3) for {k + 1} edges")
        if np.any(np.isnan(a)):
            raise FeasibilityError(f"bounds.{name}", "contains NaN")
    if np.any(arrays["lo"] > arrays["hi"]):
        raise FeasibilityError("bounds.lo", "above bounds.hi")
    return CertifiedBounds(edges, arrays["lo"], arrays["hi"], arrays.get("e"), arrays.get("ed"))


P = TypeVar("P")
#: times closer than this are equal (sim times are whole ns; floats carry ~1e-12 s of rounding)
TIME_EPS = 1e-9


def plan_in_force(plans: Sequence[P], t: float, start: Callable[[P], float] = lambda p: p.t_start) -> P | None:  # type: ignore[attr-defined]
    """The plan the arm follows at sim time ``t``: of ``plans`` in the order they reached the
    controller, the last one that has started (``start(p) <= t``). A plan replaces every
    earlier one from its start on (the controller switches at the new trajectory's first
    point, DESIGN.md §5); None before the first. After its ``t_final`` a plan is still the
    one in force: the arm holds its final pose."""
    best = None
    for p in plans:
        if start(p) <= t + TIME_EPS:
            best = p
    return best


def certified_until(t_final: float, edges) -> float:
    """The last time a plan's bounds certify the arm's commands: the last of its ``bounds.t``
    edges, past ``t_final`` when the plan certifies the hold after it (the planner's hold
    intervals), else ``t_final``."""
    return t_final if edges is None or len(edges) == 0 else max(t_final, float(edges[-1]))


def certifies_hold(t_final: float, edges) -> bool:
    """Whether the plan's bounds go on past ``t_final`` (the hold after it is certified): then
    the switch to hold at t_final is inside the certificate, not a boundary."""
    return certified_until(t_final, edges) > t_final + TIME_EPS


def plans_in_force(t: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """``plan_in_force`` for many times at once: per t the index into ``starts`` (the plans'
    starts in arrival order), -1 before the first."""
    idx = np.full(np.shape(t), -1, int)
    for i, s in enumerate(starts):
        idx[t >= s - TIME_EPS] = i
    return idx

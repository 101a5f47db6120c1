"""volley_common.params: one declaration drives the checks and the rclpy declaration."""

import pytest

from volley_common.params import Param, ParameterSpec, ParameterValueError, less_than

SPEC = ParameterSpec(
    Param("budget", 0.04, "Δt_comp, s", range=(0.001, 1.0)),
    Param("method", "mixed", "bounds", choices=("mixed", "analytic")),
    Param("count", 3, "how many", range=(0, 10), read_only=False),
    Param("scales", [1.0], "factors", range=(0.5, 2.0)),
    Param("cpus", None, "CPUs", unset_type="INTEGER_ARRAY"),
)


def test_defaults_and_checks():
    assert SPEC.defaults() == {"budget": 0.04, "method": "mixed", "count": 3, "scales": [1.0]}
    SPEC.check({"budget": 1.0, "method": "analytic", "count": 0, "scales": [0.5, 2.0], "cpus": None})
    for bad, field in [
        ({"budget": 2.0}, "budget"),
        ({"budget": float("nan")}, "budget"),
        ({"method": "fast"}, "method"),
        ({"scales": [1.0, 3.0]}, "scales"),
        ({"count": True}, "count"),
    ]:
        with pytest.raises(ParameterValueError, match=field):
            SPEC.check(bad)
    with pytest.raises(ParameterValueError, match="unknown parameter 'budgt'"):
        SPEC.check({"budgt": 0.1})


def test_a_name_is_declared_once():
    with pytest.raises(ValueError, match="twice"):
        ParameterSpec(Param("a", 1, "x"), Param("a", 2, "y"))
    with pytest.raises(ValueError, match="twice"):
        SPEC + ParameterSpec(Param("budget", 1.0, "again"))


def _node(args):
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node

    context = Context()
    rclpy.init(context=context)
    return Node("spec_probe", cli_args=["--ros-args", *args], use_global_arguments=False, context=context), context


def test_declare_gives_ranges_descriptions_and_values():
    import rclpy

    node, context = _node(["-p", "budget:=0.5", "-p", "cpus:=[1]"])
    try:
        values = SPEC.declare(node)
        assert values == {"budget": 0.5, "method": "mixed", "count": 3, "scales": [1.0], "cpus": [1]}
        d = {x.name: x for x in node.describe_parameters(["budget", "method", "count", "scales"])}
        assert d["budget"].floating_point_range[0].to_value == 1.0 and d["budget"].read_only
        assert d["method"].additional_constraints == "one of: mixed, analytic"
        assert d["count"].integer_range[0].to_value == 10 and not d["count"].read_only
        assert d["scales"].additional_constraints == "each value in [0.5, 2]"
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


@pytest.mark.parametrize("override", ["budget:=5.0", "method:=fast", "scales:=[9.0]"])
def test_declare_refuses_a_value_outside_the_spec(override):
    import rclpy
    from rclpy.exceptions import InvalidParameterValueException

    node, context = _node(["-p", override])
    try:
        with pytest.raises((ParameterValueError, InvalidParameterValueException), match=override.split(":=")[0]):
            SPEC.declare(node)
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_a_rule_across_parameters_is_checked_and_documented():
    spec = ParameterSpec(
        Param("min_lead", 0.3, "s", range=(0.0, 2.0)),
        Param("max_lead", 1.5, "s", range=(0.05, 5.0)),
        rules=(less_than("min_lead", "max_lead"),),
    )
    spec.check({"min_lead": 0.3, "max_lead": 1.5})
    spec.check({"min_lead": 2.0})  # a rule needs all its parameters
    with pytest.raises(
        ParameterValueError, match=r"min_lead must be less than max_lead, got min_lead=2.0, max_lead=1.0"
    ):
        spec.check({"min_lead": 2.0, "max_lead": 1.0})
    combined = spec + SPEC
    with pytest.raises(ParameterValueError, match="min_lead must be less than max_lead"):
        combined.check({"min_lead": 1.0, "max_lead": 1.0, "budget": 0.1})
    assert spec.params["max_lead"].descriptor().additional_constraints == "min_lead must be less than max_lead"


@pytest.mark.parametrize("file_first", [True, False])
def test_params_file_and_p_follow_rcl_last_assignment_wins(tmp_path, file_first):
    """rcl parses the command line's parameter assignments in order and the last one wins,
    file or ``-p`` alike (the nodes add no rule of their own): ``-p`` after ``--params-file``
    overrides the file, before it is overridden."""
    import rclpy

    f = tmp_path / "p.yaml"
    f.write_text("/**:\n  ros__parameters:\n    method: analytic\n")
    args = ["--params-file", str(f), "-p", "method:=mixed"]
    node, context = _node(args if file_first else args[2:] + args[:2])
    try:
        assert SPEC.declare(node)["method"] == ("mixed" if file_first else "analytic")
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)

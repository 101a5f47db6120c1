"""The cell as `volley launch` / `volley demo` start it, checked from the ROS graph:
every key of the parameter files is a parameter the running node declares (a typo would
be silently ignored by rclpy), overrides win over the files, and the cell starts, publishes
and stops cleanly on SIGINT."""

from __future__ import annotations

import subprocess
import sys

import pytest
import yaml
from rcl_interfaces.srv import GetParameters, ListParameters

from volley_bringup import cells
from volley_bringup.orchestration import node_environment

pytestmark = pytest.mark.timeout(120)

SIM_TOPICS = ["/clock", "/left/joint_states", "/right/joint_states", "/sim/puck/ground_truth", "/diagnostics"]


def configured_keys(spec) -> set[str]:
    """Parameter names the spec sets: its files' sections that match the node, plus overrides."""
    keys = set(spec.parameters)
    fqn = spec.fully_qualified_name
    for path in spec.params_files:
        with open(path, encoding="utf-8") as f:
            for pattern, body in yaml.safe_load(f).items():
                if pattern in ("/**", fqn, fqn.lstrip("/")) or (
                    pattern.startswith("/**/") and fqn.endswith(pattern[3:])
                ):
                    keys |= set(body["ros__parameters"])
    return keys


def parameter_value(value):
    """The Python value of an rcl_interfaces/ParameterValue."""
    field = {
        1: "bool_value",
        2: "integer_value",
        3: "double_value",
        4: "string_value",
        5: "byte_array_value",
        6: "bool_array_value",
        7: "integer_array_value",
        8: "double_array_value",
        9: "string_array_value",
    }[value.type]
    result = getattr(value, field)
    return list(result) if field.endswith("array_value") else result


@pytest.mark.parametrize("sync", cells.SYNC_MODES)
def test_nodes_declare_every_configured_parameter(ros_graph, sync):
    specs = cells.cell_nodes(sync=sync)
    ros_graph.start(specs)
    # 30 s per query: the realtime sim serves its services between 1 kHz steps, and on two
    # loaded cores one clean-clone run got no answer to get_parameters within 10 s
    for spec in specs:
        fqn = spec.fully_qualified_name
        lister = ros_graph.wait_for_service(ListParameters, f"{fqn}/list_parameters", timeout=60)
        declared = set(ros_graph.call(lister, ListParameters.Request(), timeout=30.0, resend_every=2.0).result.names)
        undeclared = configured_keys(spec) - declared
        assert not undeclared, f"{fqn} does not declare {sorted(undeclared)} (declared: {sorted(declared)})"

        getter = ros_graph.wait_for_service(GetParameters, f"{fqn}/get_parameters")
        names = sorted(spec.parameters)
        values = ros_graph.call(getter, GetParameters.Request(names=names), timeout=30.0, resend_every=2.0).values
        assert dict(zip(names, map(parameter_value, values))) == spec.parameters  # -p beats the files


def test_volley_launch_cell_publishes_and_stops_cleanly_on_sigint(ros_graph):
    ros_graph.group.start_process(
        "volley",
        [sys.executable, "-m", "volley_bringup.cli", "launch", "cell", "--domain-id", str(ros_graph.domain_id)],
    )
    # Every node up (the controllers' own publishers exist once they are constructed), so
    # the SIGINT tests shutdown, not an interrupted start-up.
    ros_graph.wait_for_topics(SIM_TOPICS + ["/left/reference", "/right/reference"], timeout=60)
    (report,) = ros_graph.group.stop(sigint_timeout=30)
    output = ros_graph.group.output("volley")
    assert (report.ended, report.returncode, report.clean) == ("SIGINT", 0, True), output[-20:]
    assert any(line.startswith("[air_table_sim] ") for line in output)
    row = next(line for line in output if line.startswith("air_table_sim "))
    assert row.split()[-1] == "yes" and "after SIGINT" in row
    assert not any("Traceback" in line for line in output)


@pytest.mark.slow
def test_volley_demo_runs_the_sim_to_its_max_sim_time(ros_graph, tmp_path):
    """`volley demo` (what `make demo` runs): the human scenario recorded to a bag, the
    referee's account of it and the report of the bag."""
    bag = tmp_path / "demo_bag"
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "volley_bringup.cli",
            "demo",
            "--sim-time",
            "2.5",
            "--bag",
            str(bag),
            "--domain-id",
            str(ros_graph.domain_id),
        ],
        capture_output=True,
        text=True,
        timeout=240,
        env=node_environment(ros_graph.domain_id),  # run under this test's domain lock
    )
    out = result.stdout
    assert result.returncode == 0, out[-3000:] + result.stderr[-3000:]
    assert "required node air_table_sim exited (0)" in out
    assert "  sim: 2500 steps, 2.500 s sim time" in out
    assert "  throws 1, rallies" in out  # the first throw comes at 2 s
    assert (bag / "metadata.yaml").is_file() and f"report: {bag / 'report' / 'index.html'}" in out
    assert "Traceback" not in out + result.stderr

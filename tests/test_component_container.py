"""`volley launch cell --compose`: the light nodes (tracker, strategy, thrower, referee) in one
component_container process behave as they do alone -- each with its own name, namespace and
parameter files, the referee counting the thrower's throws -- and each gives its summary when
the container stops."""

from __future__ import annotations

import json

import pytest
from rcl_interfaces.srv import GetParameters

from volley_bringup import cells, container

pytestmark = pytest.mark.timeout(240)
SIM_TIME = 4.5


def test_compose_puts_one_pucks_nodes_in_one_container_and_two_pucks_in_three():
    nodes = cells.cell_nodes("human")
    composed = container.compose(nodes)
    assert [n.label for n in composed] == [
        "air_table_sim",
        "left/ct_pd_controller",
        "right/ct_pd_controller",
        "left/deformation_planner",
        "container_cell",
    ]
    spec = json.loads(open(composed[-1].arguments[0]).read())
    inside = [n for n in nodes if n.label in ("mocap_tracker", "left/hit_strategy", "puck_thrower", "referee")]
    assert [e["label"] for e in spec] == [n.label for n in inside]
    assert [e["ros_args"] for e in spec] == [n.ros_arguments() for n in inside]
    juggle = container.compose(cells.cell_nodes("juggle") + [cells.markers_node("juggle")])
    boxes = {
        n.label: [e["label"] for e in json.loads(open(n.arguments[0]).read())]
        for n in juggle
        if n.executable == "component_container"
    }
    assert boxes == {
        "container_puck": ["mocap_tracker", "left/hit_strategy", "right/hit_strategy", "puck_thrower"],
        "container_puck2": [
            "puck2/mocap_tracker",
            "left/puck2/hit_strategy",
            "right/puck2/hit_strategy",
            "puck2/puck_thrower",
        ],
        "container_referee": ["referee", "cell_markers"],
    }
    assert container.compose(cells.cell_nodes("default")) == cells.cell_nodes("default")  # nothing to compose


def test_a_composed_cell_plays_as_the_separate_one(ros_graph, tmp_path):
    summary = tmp_path / "referee.json"
    nodes = container.compose(
        cells.cell_nodes(
            "human",
            overrides={
                "air_table_sim": {"max_sim_time": SIM_TIME},
                "referee": {"summary_file": str(summary)},
                "left/hit_strategy": {"min_lead": 0.25},
            },
        )
    )
    ros_graph.start(nodes)
    client = ros_graph.wait_for_service(GetParameters, "/left/hit_strategy/get_parameters", timeout=60)
    answer = ros_graph.call(client, GetParameters.Request(names=["min_lead", "mode"]), timeout=30, resend_every=2.0)
    assert [answer.values[0].double_value, answer.values[1].string_value] == [0.25, "human"]
    ros_graph.wait_until(
        lambda: ros_graph.group.poll()["air_table_sim"] is not None,
        timeout=180,
        what=f"the sim's max_sim_time of {SIM_TIME} s",
    )
    ros_graph.group.stop()
    data = json.loads(summary.read_text())
    assert data["score"]["throws"] >= 2, data["score"]  # throws at 2.0 and 4.2 s
    assert data["t_end"] == pytest.approx(SIM_TIME, abs=0.01)
    out = "\n".join(ros_graph.group.output("container_cell"))
    for node in ("/mocap_tracker", "/left/hit_strategy", "/puck_thrower", "/referee"):
        assert f"[{node}]: summary:" in out, out[-3000:]
    assert "Traceback" not in out

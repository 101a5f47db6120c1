"""component_container: several of the cell's light nodes in one process, as a ROS 2
component container runs composable nodes (``volley launch cell --compose``: one container,
or with several pucks one per puck and one for the referee and markers, :func:`compose`).

Each node keeps its own command-line arguments (name, namespace, parameter files, remaps:
the ``--ros-args`` block ``volley run`` would give it, passed as the node's ``cli_args``), so
a composed node behaves as it does alone; all of them share one executor and one DDS
participant's process. rclpy has no composable-node loader (rclcpp_components is C++), so
this module is that loader for our own node classes: ``COMPOSABLE`` names them.

    component_container SPEC.json [--ros-args ...]

SPEC.json: a list of {"class": "module:Class", "label": str, "ros_args": [...]}.
"""

from __future__ import annotations

import importlib
import json
import sys
from pathlib import Path

#: (package, executable) -> the node class a container can load
COMPOSABLE = {
    ("volley_perception", "mocap_tracker"): "volley_perception.mocap_tracker_node:MocapTrackerNode",
    ("volley_planner", "hit_strategy"): "volley_planner.hit_strategy_node:HitStrategyNode",
    ("volley_sim", "puck_thrower"): "volley_sim.puck_thrower_node:PuckThrowerNode",
    ("volley_referee", "referee"): "volley_referee.referee_node:RefereeNode",
    ("volley_bringup", "cell_markers"): "volley_bringup.cell_markers_node:CellMarkersNode",
}


#: a container's process label: PREFIX + its group
PREFIX = "container_"
#: composable nodes that follow every puck, not one
CELL_WIDE = ("referee", "cell_markers")


def group_of(node, pucks: set) -> str:
    """Which container a composable node goes to. With one puck, one container for all. With
    more, one per puck (its tracker, strategies and thrower follow that puck's 1 kHz ground
    truth) and one for the referee and the markers: one container for the juggling cell's
    nine nodes starved them, its executor thread falling behind the sim, and the robots
    returned nothing (bench/cell_rtf.py --scenario juggle, config composed)."""
    if len(pucks) < 2:
        return "cell"
    if node.executable in CELL_WIDE:
        return "referee"
    return _puck(node)


def _puck(node) -> str:
    return str(node.parameters.get("puck", "puck"))


def compose(nodes: list) -> list:
    """``nodes`` (NodeSpecs) with the composable ones moved into one container process per
    :func:`group_of` (itself a NodeSpec, labelled ``container_<group>``); a group of one node
    and the nodes that are not composable stay as they are."""
    composable = [n for n in nodes if (n.package, n.executable) in COMPOSABLE]
    pucks = {_puck(n) for n in composable if n.executable not in CELL_WIDE}
    groups: dict[str, list] = {}
    for n in composable:
        groups.setdefault(group_of(n, pucks), []).append(n)
    containers, inside = [], []
    for group, members in groups.items():
        if len(members) > 1:
            containers.append(_container(PREFIX + group, members))
            inside += members
    return [n for n in nodes if n not in inside] + containers


def _container(name: str, members: list):
    from .orchestration import NodeSpec, content_file

    spec = [
        {"class": COMPOSABLE[(n.package, n.executable)], "label": n.label, "ros_args": n.ros_arguments()}
        for n in members
    ]
    path = content_file(json.dumps(spec, indent=1, sort_keys=True), ".json", prefix=f"{name}_")
    return NodeSpec(
        "volley_bringup", "component_container", name, arguments=[str(path)], required=any(n.required for n in members)
    )


def load_class(path: str):
    module, _, name = path.partition(":")
    return getattr(importlib.import_module(module), name)


def node_factories(spec: list[dict]) -> list:
    """One factory per entry: the class built with the entry's own ``--ros-args`` only."""

    def factory(entry):
        cls = load_class(entry["class"])
        return lambda: cls(cli_args=list(entry["ros_args"]), use_global_arguments=False)

    return [factory(e) for e in spec]


def main(argv=None) -> int:
    from volley_common.node_runtime import run_nodes

    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0].startswith("-"):
        print("usage: component_container SPEC.json [--ros-args ...]", file=sys.stderr)
        return 2
    spec = json.loads(Path(argv[0]).read_text())
    return run_nodes(node_factories(spec), Path(argv[0]).stem, [sys.argv[0], *argv[1:]])


if __name__ == "__main__":
    sys.exit(main())

"""The cell's node graph as data (DESIGN.md §5), shared by ``volley launch``, ``volley demo``,
the integration tests and ``launch/cell.launch.py``, so all of them start the same nodes with
the same parameters.

    cell_nodes()                                          # default scenario, lockstep
    cell_nodes(sync="realtime")
    cell_nodes(overrides={"air_table_sim": {"max_sim_time": 3.0}})

Parameter files live in ``share/volley_bringup/config`` (found through the ament index).
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping

from .orchestration import NodeSpec

PACKAGE = "volley_bringup"
SYNC_MODES = ("lockstep", "realtime")
ROBOTS = ("left", "right")
#: scenario name -> what it runs (shown by ``volley launch --help``).
SCENARIOS = {
    "default": "the simulator and a CT+PD controller per arm holding rest",
    "human": "the puck_thrower throws at the left robot; it returns each throw over the net (eq. 40, K = 0)",
    "rally": "both robots, one puck, cooperative returns (eq. 40, R, K > 0)",
}
#: robots that play in each scenario (hit_strategy + deformation_planner each)
PLAYERS = {"default": (), "human": ("left",), "rally": ROBOTS}


def config_dir() -> Path:
    """``share/volley_bringup/config`` of the installed package; the source tree's ``config``
    when the package is not on the ament index (plain pytest on a fresh checkout)."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:  # pragma: no cover - ament_index_python ships with rclpy
        return Path(__file__).resolve().parents[1] / "config"
    try:
        return Path(get_package_share_directory(PACKAGE)) / "config"
    except (PackageNotFoundError, ValueError, OSError):   # OSError: no AMENT_PREFIX_PATH
        return Path(__file__).resolve().parents[1] / "config"


def config_file(name: str) -> Path:
    path = config_dir() / name
    if not path.is_file():
        raise FileNotFoundError(f"parameter file {path} missing (rebuild the workspace: make build)")
    return path


def sim_node(sync: str = "lockstep") -> NodeSpec:
    """The simulator owns /clock, so it alone does not get use_sim_time (cell_common.yaml)."""
    return NodeSpec(
        package="volley_sim",
        executable="air_table_sim",
        name="air_table_sim",
        params_files=[config_file("air_table_sim.yaml")],
        # The cell has a controller per robot: do not let the arms fall while they start.
        parameters={"sync_mode": sync, "robots": list(ROBOTS), "wait_for_controllers": 30.0},
        required=True,  # no sim, no cell: its exit (e.g. max_sim_time reached) ends the run
    )


def cell_node(package: str, executable: str, name: str, namespace: str = "", params_file: str | None = None,
              parameters: Mapping[str, object] | None = None, required: bool = False) -> NodeSpec:
    """Any node other than the sim: cell_common.yaml (use_sim_time: true) first, then the
    node's own file from config/, then explicit parameters."""
    files = [config_file("cell_common.yaml")] + ([config_file(params_file)] if params_file else [])
    return NodeSpec(package, executable, name, namespace, files, dict(parameters or {}), required=required)


def controller_nodes(robots=ROBOTS) -> list[NodeSpec]:
    """One CT+PD controller per robot, in the robot's namespace (/left, /right)."""
    return [cell_node("volley_control", "ct_pd_controller", "ct_pd_controller", robot, "ct_pd_controller.yaml")
            for robot in robots]


def cell_nodes(scenario: str = "default", sync: str = "lockstep",
               overrides: Mapping[str, Mapping[str, object]] | None = None) -> list[NodeSpec]:
    """Every node of the cell for ``scenario``; ``overrides`` maps a node label (``air_table_sim``,
    ``left/ct_pd_controller``) to parameters that win over the files."""
    if scenario not in SCENARIOS:
        raise ValueError(f"unknown scenario {scenario!r}; known: {', '.join(SCENARIOS)}")
    if sync not in SYNC_MODES:
        raise ValueError(f"unknown sync mode {sync!r}; expected one of {', '.join(SYNC_MODES)}")

    nodes = [sim_node(sync)] + controller_nodes()
    players = PLAYERS[scenario]
    if players:
        nodes.append(cell_node("volley_perception", "mocap_tracker", "mocap_tracker", params_file="mocap_tracker.yaml"))
        mode = "human" if scenario == "human" else "cooperative"
        for robot in players:
            nodes.append(cell_node("volley_planner", "hit_strategy", "hit_strategy", robot, "hit_strategy.yaml",
                                   {"mode": mode}))
            # Lockstep runs the whole cell at ~0.4x real time on two cores: Algorithm 1 may then
            # spend compute_budget / 0.5 of wall time (the 'late' check still uses the sim's clock).
            nodes.append(cell_node("volley_planner", "deformation_planner", "deformation_planner", robot,
                                   "deformation_planner.yaml",
                                   {"max_real_time_factor": 0.5 if sync == "lockstep" else 1.0}))
        # human: a throw every 2.2 s (a return needs ~0.6 s to the hit + up to 1.2 s of flight
        # to land beyond the net); rally: one throw per rally, at alternating robots.
        # The first throw at 2 s of sim time: DDS discovery between planner and controller
        # takes a moment (a plan nobody hears is not executed: "no_controller").
        thrower = ({"target": "left", "mode": "schedule", "period": 2.2} if scenario == "human"
                   else {"target": "alternate", "mode": "per_rally", "rally_timeout": 120.0})
        thrower["first_throw_at"] = 2.0
        nodes.append(cell_node("volley_sim", "puck_thrower", "puck_thrower", params_file="puck_thrower.yaml",
                               parameters=thrower))
        nodes.append(cell_node("volley_sim", "referee", "referee", params_file="referee.yaml"))
    return _apply_overrides(nodes, overrides or {})


def _apply_overrides(nodes: list[NodeSpec], overrides: Mapping[str, Mapping[str, object]]) -> list[NodeSpec]:
    by_label = {node.label: node for node in nodes}
    unknown = sorted(set(overrides) - set(by_label))
    if unknown:
        raise ValueError(f"overrides for nodes not in the cell: {', '.join(unknown)}; nodes: {', '.join(by_label)}")
    for label, params in overrides.items():
        by_label[label].parameters.update(params)
    return nodes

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
    "juggle": "both robots, two pucks on two orbits (left->right low, right->left high), cooperative (Fig. 11)",
}
#: robots that play in each scenario (hit_strategy + deformation_planner each)
PLAYERS = {"default": (), "human": ("left",), "rally": ROBOTS, "juggle": ROBOTS}
#: pucks on the table in each scenario (the sim's ``pucks``; one tracker and strategy per puck)
PUCKS = {"default": ("puck",), "human": ("puck",), "rally": ("puck",), "juggle": ("puck", "puck2")}
#: juggling orbits (Fig. 11): the apex band (table y, m) of the returns each robot plays.
#: Left sends both pucks right on a low parabola, right sends them back on a high one, so the
#: orbits do not cross between the hit regions; the flight-time bands keep the cycle's period
#: (and so the phase between the pucks) nearly constant.
JUGGLE_ORBITS = {
    "left": {"apex_min": 0.55, "apex_max": 0.85, "flight_time": [1.0, 1.6]},
    "right": {"apex_min": 0.95, "apex_max": 1.3, "flight_time": [1.3, 1.9]},
}
#: no update of a juggling hit in its last 130 ms: the planner's compute budget there is
#: 80 ms, so a later update could start only at the hit (never certified) and stop instead
JUGGLE_FREEZE_LEAD = 0.13
#: juggling hits stay near the stored motions (eq. 41 term 4x, at most 0.1 m from a stored
#: hit): requests far from every stored hit state certify much less often from rest
#: (bench/juggle_database.py measures it on a recorded run)
JUGGLE_DATABASE = {"database_weight": 4.0, "max_database_distance": 0.1}
#: the wrist (joint-3 axis) stays within this distance of the base (m; l1 + l2 = 1.3 m) while
#: some admissible hit can: the stretched arm certifies worst, and the outermost stored hit's
#: wrist is at 1.122 m (varied_03)
JUGGLE_MAX_WRIST_DISTANCE = 1.16
#: one arm meets both pucks: a swing from rest (0.38-0.44 s) needs the return of the hit before
#: it done (0.37-0.5 s after that hit). Hits closer in time squeeze the swing or re-deform the
#: returning arm, and those rarely certify; where the spacing cannot be kept, the hits
#: farthest from the other puck's are taken.
JUGGLE_HIT_SPACING = 1.0
#: the planners' returns to rest tried in turn (Algorithm1 "Slower returns"): more first
#: requests of a flight certify from rest; a request nothing certifies takes longer to stop
JUGGLE_RETURN_SCALES = [1.0, 1.25, 1.5]
#: the strategy's ``opponent_spacing`` (s): off, it did not improve the play
JUGGLE_OPPONENT_SPACING = 0.0
#: the first throw of each puck in ``juggle`` (target, sim time): ``puck`` at the left robot;
#: ``puck2`` at the right one about half a cycle later, thrown from the left side while
#: ``puck`` flies back high (the two pass 0.4 m apart), so each robot meets a puck every
#: ~0.9 s (a return plus a swing fit between).
JUGGLE_FIRST_THROWS = {"puck": ("left", 2.0), "puck2": ("right", 3.7)}
#: where the throws of a puck pass (the thrower's target_x, target_y, m, for a throw at the left
#: robot); {} keeps the thrower's defaults (x -0.75..-0.45, y 0.35..0.75)
JUGGLE_THROW_TARGETS: dict = {}
#: a lost puck is thrown in again in turn with the other one: once that one moves away from the
#: target robot between JUGGLE_TURN_BAND_START and that + JUGGLE_TURN_BAND m past the net
#: (negative: still in the target's field). The thrown puck reaches the robot ~0.75 s after the
#: throw, so a band at the net throws it about half a cycle after the other puck's hit.
JUGGLE_TURN_BAND = 0.35
JUGGLE_TURN_BAND_START = 0.0


def config_dir() -> Path:
    """``share/volley_bringup/config`` of the installed package; the source tree's ``config``
    when the package is not on the ament index (plain pytest on a fresh checkout)."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:  # pragma: no cover - ament_index_python ships with rclpy
        return Path(__file__).resolve().parents[1] / "config"
    try:
        return Path(get_package_share_directory(PACKAGE)) / "config"
    except (PackageNotFoundError, ValueError, OSError):  # OSError: no AMENT_PREFIX_PATH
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


def cell_node(
    package: str,
    executable: str,
    name: str,
    namespace: str = "",
    params_file: str | None = None,
    parameters: Mapping[str, object] | None = None,
    required: bool = False,
) -> NodeSpec:
    """Any node other than the sim: cell_common.yaml (use_sim_time: true) first, then the
    node's own file from config/, then explicit parameters."""
    files = [config_file("cell_common.yaml")] + ([config_file(params_file)] if params_file else [])
    return NodeSpec(package, executable, name, namespace, files, dict(parameters or {}), required=required)


def controller_nodes(robots=ROBOTS) -> list[NodeSpec]:
    """One CT+PD controller per robot, in the robot's namespace (/left, /right)."""
    return [
        cell_node("volley_control", "ct_pd_controller", "ct_pd_controller", robot, "ct_pd_controller.yaml")
        for robot in robots
    ]


def cell_nodes(
    scenario: str = "default", sync: str = "lockstep", overrides: Mapping[str, Mapping[str, object]] | None = None
) -> list[NodeSpec]:
    """Every node of the cell for ``scenario``; ``overrides`` maps a node label (``air_table_sim``,
    ``left/ct_pd_controller``) to parameters that win over the files."""
    if scenario not in SCENARIOS:
        raise ValueError(f"unknown scenario {scenario!r}; known: {', '.join(SCENARIOS)}")
    if sync not in SYNC_MODES:
        raise ValueError(f"unknown sync mode {sync!r}; expected one of {', '.join(SYNC_MODES)}")
    pucks = PUCKS[scenario]
    nodes = [sim_node(sync)] + controller_nodes()
    if pucks != ("puck",):
        nodes[0].parameters["pucks"] = list(pucks)
    if PLAYERS[scenario]:
        nodes += [
            cell_node(
                "volley_perception",
                "mocap_tracker",
                "mocap_tracker",
                _puck_ns("", puck),
                "mocap_tracker.yaml",
                _puck_param(puck),
            )
            for puck in pucks
        ]
        for robot in PLAYERS[scenario]:
            nodes += [strategy_node(scenario, robot, puck) for puck in pucks]
            nodes.append(planner_node(scenario, sync, robot))
        nodes += [thrower_node(scenario, i, puck) for i, puck in enumerate(pucks)]
        referee = {} if pucks == ("puck",) else {"pucks": list(pucks)}
        nodes.append(cell_node("volley_referee", "referee", "referee", params_file="referee.yaml", parameters=referee))
    return _apply_overrides(nodes, overrides or {})


def strategy_node(scenario: str, robot: str, puck: str) -> NodeSpec:
    """The hit_strategy of ``robot`` for ``puck``: the scenario's mode (and the juggling presets)."""
    pucks = PUCKS[scenario]
    params = {"mode": "human" if scenario == "human" else "cooperative", **_puck_param(puck)}
    if scenario == "juggle":
        params.update(
            {**JUGGLE_ORBITS[robot], **JUGGLE_DATABASE},
            hit_spacing=JUGGLE_HIT_SPACING,
            max_wrist_distance=JUGGLE_MAX_WRIST_DISTANCE,
            opponent_spacing=JUGGLE_OPPONENT_SPACING,
            motion_database="juggle",
            freeze_lead=JUGGLE_FREEZE_LEAD,
            avoid_pucks=[o for o in pucks if o != puck],
        )
    node = cell_node(
        "volley_planner", "hit_strategy", "hit_strategy", _puck_ns(robot, puck), "hit_strategy.yaml", params
    )
    if puck != "puck":
        # /<robot>/<puck>/hit_strategy: its prediction and its requests stay in its namespace
        # (the robot's one planner listens to /<robot>/<puck>/hit_request, so it knows the
        # puck), the planner's verdicts come from the robot's
        node.parameters["robot"] = robot
        node.ros_args += ["-r", f"feasibility:=/{robot}/feasibility"]
    return node


def planner_node(scenario: str, sync: str, robot: str) -> NodeSpec:
    """The deformation_planner of ``robot``: its wall budget for the sync mode, the juggling presets."""
    # Lockstep runs the whole cell at ~0.4x real time on two cores: Algorithm 1 may then
    # spend compute_budget / 0.5 of wall time (the 'late' check still uses the sim's clock).
    planner: dict = {"max_real_time_factor": 0.5 if sync == "lockstep" else 1.0}
    if scenario == "juggle":
        # motions made for the orbits' hit states; on two cores the juggling cell (15
        # processes) runs lockstep at ~0.2x real time; the orbits' hits are planned 0.5-1.3 s
        # ahead, so Algorithm 1 may take 80 ms of sim time (their motions are near the
        # torque limit: the certificate refines many intervals); a request topic per puck
        planner.update(
            motion_database="juggle",
            max_real_time_factor=0.25 if sync == "lockstep" else 1.0,
            compute_budget=0.08,
            pucks=list(PUCKS[scenario]),
            return_duration_scales=JUGGLE_RETURN_SCALES,
        )
    return cell_node(
        "volley_planner", "deformation_planner", "deformation_planner", robot, "deformation_planner.yaml", planner
    )


def thrower_node(scenario: str, i: int, puck: str) -> NodeSpec:
    """The puck_thrower of the ``i``-th puck.

    human: a throw every 2.2 s (a return needs ~0.6 s to the hit + up to 1.2 s of flight to
    land beyond the net); rally: one throw per rally, at alternating robots, the next 0.3 s
    after the puck touched the bottom board. The first throw at 2 s of sim time: DDS
    discovery between planner and controller takes a moment (a plan nobody hears is not
    executed: "no_controller"). juggle: each puck is thrown in once, and again 0.3 s after it
    was lost (touched the bottom board: the referee's landing, which ends its rally)."""
    pucks = PUCKS[scenario]
    if scenario == "human":
        thrower = {"target": "left", "mode": "schedule", "period": 2.2, "first_throw_at": 2.0}
    elif scenario == "juggle":
        target, first = JUGGLE_FIRST_THROWS[puck]
        thrower = {
            "target": target,
            "mode": "per_rally",
            "rally_timeout": 120.0,
            "rest_speed": 0.3,
            "lost_below_y": 0.04,
            "avoid_pucks": [o for o in pucks if o != puck],
            "turn_band": JUGGLE_TURN_BAND,
            "turn_band_start": JUGGLE_TURN_BAND_START,
            "first_throw_at": first,
            "seed": i,
            **JUGGLE_THROW_TARGETS.get(puck, {}),
            **_puck_param(puck),
        }
    else:
        thrower = {
            "target": "alternate",
            "mode": "per_rally",
            "rally_timeout": 120.0,
            "first_throw_at": 2.0,
            "lost_below_y": 0.04,
        }
    return cell_node("volley_sim", "puck_thrower", "puck_thrower", _puck_ns("", puck), "puck_thrower.yaml", thrower)


def markers_node(scenario: str = "default") -> NodeSpec:
    """The cell_markers node for ``scenario``'s pucks (``volley demo`` adds it to the cell)."""
    pucks = PUCKS[scenario]
    return cell_node(
        "volley_bringup",
        "cell_markers",
        "cell_markers",
        params_file="cell_markers.yaml",
        parameters={} if pucks == ("puck",) else {"pucks": list(pucks)},
    )


def seed_overrides(scenario: str, seed: int) -> dict[str, dict[str, int]]:
    """Node label -> ``{"seed": ...}``: the ``i``-th puck's thrower and mocap tracker get
    ``seed + i``, so one number picks a different but reproducible run (lockstep)."""
    out: dict[str, dict[str, int]] = {}
    if PLAYERS[scenario]:
        for i, puck in enumerate(PUCKS[scenario]):
            ns = _puck_ns("", puck)
            for name in ("puck_thrower", "mocap_tracker"):
                out[f"{ns}/{name}".lstrip("/")] = {"seed": seed + i}
    return out


def _puck_ns(namespace: str, puck: str) -> str:
    """Namespace of a per-puck node: the first puck's nodes keep theirs (``/left/hit_strategy``),
    the others' get the puck's name below it (``/left/puck2/hit_strategy``, ``/puck2/mocap_tracker``),
    so the node names -- and with them the ``/**/name`` sections of the parameter files -- stay."""
    return namespace if puck == "puck" else f"{namespace}/{puck}".lstrip("/")


def _puck_param(puck: str) -> dict:
    return {} if puck == "puck" else {"puck": puck}


def _apply_overrides(nodes: list[NodeSpec], overrides: Mapping[str, Mapping[str, object]]) -> list[NodeSpec]:
    by_label = {node.label: node for node in nodes}
    unknown = sorted(set(overrides) - set(by_label))
    if unknown:
        raise ValueError(f"overrides for nodes not in the cell: {', '.join(unknown)}; nodes: {', '.join(by_label)}")
    for label, params in overrides.items():
        by_label[label].parameters.update(params)
    return nodes

"""The declared parameters of the sim's nodes (volley_common.params): one spec per node.

The node declares its spec; the YAML files are checked against it and docs/parameters.md is
generated from what it declares.
"""

from __future__ import annotations

from volley_common.params import Param, ParameterSpec
from volley_common.realtime import REALTIME_PARAMETERS
from volley_common.stamps import MAX_FUTURE_PARAMETERS

from .throws import ThrowRanges

SIM_PARAMETERS = (
    ParameterSpec(
        Param(
            "sync_mode",
            "lockstep",
            "lockstep: step when every active controller answered (or timeout); realtime: step on the wall clock",
            choices=("lockstep", "realtime"),
        ),
        Param("robots", ["left", "right"], "arms whose effort commands the sim applies and publishes state for"),
        Param(
            "pucks",
            ["puck"],
            "puck names: one puck body each, topics /sim/<name>/ground_truth and /sim/<name>/set_state; unique names of the form [a-z][a-z0-9_]*",
            constraints="non-empty, unique, each matching [a-z][a-z0-9_]*",
        ),
        Param(
            "lockstep_timeout",
            0.05,
            "lockstep: wall seconds to wait for a controller's answer before holding its last command and counting a miss",
            range=(0.0005, 10.0),
            read_only=False,
        ),
        Param(
            "command_max_age",
            0.02,
            "realtime: an effort command older than this (sim s) is stale and rejected",
            range=(0.001, 1.0),
            read_only=False,
        ),
        Param(
            "another_sim_check",
            0.5,
            "wall s the sim looks for another simulator on its domain (a /clock publisher, or a node of its own name) before it starts; one found: FATAL, exit 2 (one sim per domain); 0: no check",
            range=(0.0, 10.0),
        ),
        Param(
            "command_timeout",
            0.02,
            "an active controller's newest command older than this (sim s) is not held: its arm gets the brake (cell.yaml brake_kp / brake_kv) until a fresh command, as ros2_control's command timeout",
            range=(0.002, 1.0),
            read_only=False,
        ),
        Param(
            "real_time_factor", 1.0, "realtime: target sim seconds per wall second", range=(0.01, 10.0), read_only=False
        ),
        Param(
            "max_sim_time",
            0.0,
            "stop (exit 0, with a summary) at this sim time in s; 0 runs until shut down",
            range=(0.0, 1000000.0),
            read_only=False,
        ),
        Param(
            "clock_period",
            0.01,
            "sim seconds between /clock messages (a multiple of the 1 ms step). Every node with use_sim_time handles each one (at 1 ms ~17 % of a core per rclpy node at RTF 1); nodes needing finer time read the stamps of the data they act on, as with Gazebo's 10 Hz clock (bench/clock_rate.py, bench/cell_rtf.py)",
            range=(0.001, 0.1),
            read_only=False,
        ),
        Param(
            "diagnostics_period", 0.1, "sim seconds between /diagnostics reports", range=(0.001, 60.0), read_only=False
        ),
        Param(
            "warn_throttle",
            1.0,
            "wall seconds between repeated warnings about the same problem",
            range=(0.0, 60.0),
            read_only=False,
        ),
        Param(
            "wait_for_controllers",
            0.0,
            "before the first step, wait up to this many wall seconds for a controller of every robot to appear (0: start at once)",
            range=(0.0, 600.0),
            read_only=False,
        ),
        Param(
            "executor",
            "events",
            "rclpy executor: events (fast, rclpy.experimental) or single_threaded",
            choices=("events", "single_threaded"),
        ),
        Param("cell_file", "", "cell.yaml to load; empty: volley_description's default"),
    )
    + REALTIME_PARAMETERS
)

THROWER_PARAMETERS = (
    ParameterSpec(
        Param("target", "left", "robot to throw at: left, right or alternate", choices=("left", "right", "alternate")),
        Param("mode", "per_rally", "schedule (every period) or per_rally", choices=("schedule", "per_rally")),
        Param("period", 2.0, "schedule: sim seconds between throws", range=(0.2, 600.0), read_only=False),
        Param("first_throw_at", 0.5, "sim time of the first throw (s)", range=(0.0, 600.0), read_only=False),
        Param(
            "settle_time",
            0.3,
            "per_rally: the puck rests this long (s) before the next throw",
            range=(0.0, 60.0),
            read_only=False,
        ),
        Param(
            "rest_speed",
            0.05,
            "per_rally: below this speed (m/s) the puck counts as resting (juggling: a puck sliding on the bottom board is lost long before it stops)",
            range=(0.0, 5.0),
            read_only=False,
        ),
        Param(
            "lost_below_y",
            0.0,
            "per_rally: a puck whose centre comes below this y (m) touched the bottom board and is lost: thrown again settle_time later (juggling); 0: off",
            range=(0.0, 1.0),
            read_only=False,
        ),
        Param(
            "rally_timeout",
            6.0,
            "per_rally: throw again after this long (s) whatever the puck does",
            range=(0.5, 600.0),
            read_only=False,
        ),
        Param("max_throws", 0, "stop after this many throws; 0: no limit", range=(0, 1000000), read_only=False),
        Param("seed", 0, "seed of the throw distribution"),
        Param(
            "target_x",
            list(ThrowRanges.target_x),
            "[lo, hi] m: where a throw passes, drawn uniformly, in x of a throw at the left robot (mirrored for the right one; in its field: hi < 0)",
        ),
        Param("target_y", list(ThrowRanges.target_y), "[lo, hi] m: ... and in y (above the bottom board)"),
        Param(
            "puck",
            "puck",
            "the puck thrown: publishes /sim/<puck>/set_state, follows /sim/<puck>/ground_truth",
            constraints="a name of the form [a-z][a-z0-9_]*",
        ),
        Param(
            "avoid_pucks",
            [""],
            "other pucks a throw keeps clear of (juggling: follows /sim/<puck>/ground_truth); ['']: none",
        ),
        Param(
            "throw_clearance",
            0.15,
            "avoid_pucks: closest approach, m, centre to centre, of a throw's free flight to another puck's",
            range=(0.0, 2.0),
            read_only=False,
        ),
        Param(
            "clearance_horizon",
            0.8,
            "avoid_pucks: s of flight that closest approach is judged over",
            range=(0.05, 5.0),
            read_only=False,
        ),
        Param("max_draws", 20, "avoid_pucks: throws drawn before waiting", range=(1, 1000), read_only=False),
        Param(
            "retry_after",
            0.05,
            "avoid_pucks: s of sim time before drawing again when no throw was clear",
            range=(0.001, 10.0),
            read_only=False,
        ),
        Param(
            "turn_band",
            0.0,
            "avoid_pucks: a throw after the first waits until every other puck in play is at most this far (m) past the net, moving away from the target robot (juggling: in turn); 0: off",
            range=(0.0, 1.2),
            read_only=False,
        ),
        Param(
            "turn_band_start",
            0.0,
            "turn_band: where the band starts, m past the net away from the target robot (negative: in the target robot's field, i.e. sooner after its hit)",
            range=(-1.2, 1.2),
            read_only=False,
        ),
        Param(
            "turn_max_wait",
            2.5,
            "turn_band: throw anyway after waiting this long (s of sim time)",
            range=(0.0, 60.0),
            read_only=False,
        ),
        Param("cell_file", "", "cell.yaml; empty: volley_description's default"),
    )
    + MAX_FUTURE_PARAMETERS
)

"""The hit_strategy node's parameters, declared once (volley_common.params), and the pure
configs they feed.

``STRATEGY_PARAMETERS`` drives the node's ``declare_parameter`` calls, ``docs/parameters.md``
and the defaults of ``StrategyConfig`` (the eq. 40 search, ``hit_search``), ``FilterConfig``
(the request hysteresis, ``request_filter``) and ``session.SessionConfig``.
"""

from __future__ import annotations

from dataclasses import dataclass

from volley_common.params import Param, ParameterSpec, less_than
from volley_common.stamps import MAX_FUTURE_PARAMETERS

#: eq. 40 weight sets (``hit_search.weights_for_mode``)
MODES = ("cooperative", "competitive", "human")

_SEARCH = (
    Param("robot", "", "left or right; empty: from the namespace"),
    Param("puck", "puck", "which puck: follows /mocap/<puck>/pose (one node per robot and puck when juggling)"),
    Param(
        "mode",
        "cooperative",
        "eq. 40 weights: cooperative (R, K > 0), competitive (R, K < 0), human (K = 0)",
        choices=MODES,
    ),
    Param("min_lead", 0.3, "a new hit is at least this far ahead, s (swing + compute budget)", range=(0.0, 2.0)),
    Param("max_lead", 1.5, "hits further ahead than this are not planned, s", range=(0.05, 5.0)),
    Param("flight_time", [0.6, 1.2], "[lo, hi] s of the return from the hit to the bottom board"),
    Param("landing_fraction", [0.25, 0.75], "[lo, hi] where the return lands in the opponent half, 0 = net, 1 = board"),
    Param(
        "apex_min", 0.0, "lowest apex y of the return, m (juggling orbits; used when apex_max > 0)", range=(0.0, 2.0)
    ),
    Param(
        "apex_max", 0.0, "highest apex y of the return, m; 0: only the net and the top board limit it", range=(0.0, 2.0)
    ),
    Param("net_clearance", 0.03, "m between the puck edge and the net top", range=(0.0, 0.5)),
    Param("max_paddle_speed", 2.5, "largest paddle speed a hit may need, m/s", range=(0.1, 10.0)),
    Param(
        "database_weight",
        1.0,
        "weight of the distance to the stored motions' hit states (eq. 41 metric) in eq. 40",
        range=(0.0, 100.0),
    ),
    Param(
        "max_database_distance",
        0.2,
        "hit positions at most this far from a stored motion's, m; 0: no limit",
        range=(0.0, 5.0),
    ),
    Param(
        "max_wrist_distance",
        0.0,
        "m: the wrist (joint-3 axis) of a hit at most this far from the base while some admissible hit "
        "keeps it (the stretched arm certifies worst); 0: off",
        range=(0.0, 2.0),
    ),
)

_JUGGLING = (
    Param(
        "avoid_pucks",
        [""],
        "other pucks whose predicted flights (their strategies' puck_prediction, both robots) a return "
        "keeps clear of (juggling); [''] or []: none",
    ),
    Param(
        "puck_clearance",
        0.12,
        "closest approach, m, centre to centre, of a return to another puck's predicted flight "
        "(avoid_pucks); 2 radii = 0.07",
        range=(0.0, 1.0),
    ),
    Param(
        "hit_spacing",
        0.0,
        "s: a hit keeps this far in time from the robot's planned hits of other pucks (its planner's "
        "'execute' verdicts for requests not from this node) while some admissible hit can, else it is "
        "as far from them as can be; 0: off",
        range=(0.0, 3.0),
    ),
    Param(
        "opponent_spacing",
        0.0,
        "s: a return's arrival at the partner robot keeps this far in time from the other pucks' "
        "predicted visits to its hitting region (avoid_pucks) while some admissible return can; 0: off",
        range=(0.0, 3.0),
    ),
    Param("use_motion_database", True, "load the motion database for that term"),
    Param(
        "motion_database",
        "",
        "that database: '' the default one, 'juggle' the juggling one, or a directory (use the deformation planner's)",
    ),
)

_FILTER = (
    Param("position_tolerance", 0.005, "re-issue when the hit pose moves more than this, m", range=(0.0, 0.1)),
    Param("velocity_tolerance", 0.05, "or the hit velocity by more than this, m/s", range=(0.0, 2.0)),
    Param("t_window", 0.01, "an update may move t_h by this much, s", range=(0.0, 0.2)),
    Param("freeze_lead", 0.08, "no updates closer than this to t_h, s", range=(0.0, 1.0)),
    Param("min_interval", 0.04, "s of sim time between two requests", range=(0.0, 1.0)),
    Param("evaluate_period", 0.02, "re-plan a committed hit at most this often, s of sim time", range=(0.0, 1.0)),
    Param(
        "replan_on_infeasible",
        True,
        "a request the planner did not execute (feasibility: stop, infeasible, compute_budget or late) "
        "is avoided and another hit chosen for the same flight; false: the requests depend on the "
        "frames alone",
    ),
)

_SESSION = (
    Param("min_frames", 10, "frames the estimate must have fused before it is used", range=(2, 1000)),
    Param(
        "max_velocity_sigma",
        0.03,
        "the estimate is used once its velocity sigma is below this, m/s",
        range=(1e-4, 10.0),
    ),
    Param("path_dt", 0.01, "s between poses of puck_prediction", range=(0.001, 0.5)),
    Param("warn_throttle", 1.0, "wall seconds between repeated warnings about the same field", range=(0.0, 60.0)),
    Param("diagnostics_period", 1.0, "sim seconds between /diagnostics reports", range=(0.001, 60.0)),
    Param("cell_file", "", "cell.yaml; empty: volley_description's default"),
)

STRATEGY_PARAMETERS = (
    ParameterSpec(*_SEARCH, *_JUGGLING, *_FILTER, *_SESSION, rules=(less_than("min_lead", "max_lead"),))
    + MAX_FUTURE_PARAMETERS
)
_P = STRATEGY_PARAMETERS


@dataclass(frozen=True)
class StrategyWeights:
    """R (diagonal, on (u_x, u_y, ω) of the opponent's hit) and K of eq. 40."""

    R: tuple = (1.0, 1.0, 0.001)
    K: float = 1.0


def weights_for_mode(mode: str) -> StrategyWeights:
    if mode == "cooperative":
        return StrategyWeights((1.0, 1.0, 0.001), 1.0)
    if mode == "competitive":
        return StrategyWeights((-1.0, -1.0, -0.001), -1.0)
    if mode == "human":
        return StrategyWeights((1.0, 1.0, 0.001), 0.0)
    raise ValueError(f"unknown strategy mode {mode!r}; expected one of {', '.join(MODES)}")


@dataclass(frozen=True)
class StrategyConfig:
    """The eq. 40 search; the defaults of the node's parameters from ``STRATEGY_PARAMETERS``."""

    mode: str = _P.default("mode")
    weights: StrategyWeights | None = None  # None: weights_for_mode(mode)
    omega_max: float = 15.0  # rad/s: ω_d of the competitive mode
    hit_time_step: float = 0.02  # s between evaluated hit times (fresh plans)
    min_lead: float = _P.default("min_lead")  # s: t_h - now at least (swing + Δt_comp)
    max_lead: float = _P.default("max_lead")  # s: do not plan hits further ahead
    landing_fraction: tuple = tuple(_P.default("landing_fraction"))  # in the opponent half, net → board
    n_landing: int = 4
    flight_time: tuple = tuple(_P.default("flight_time"))  # s from the hit to the bottom board
    n_flight: int = 5
    apex_band: tuple | None = None  # (y_min, y_max) of the apex; None: net/top board only
    net_clearance: float = _P.default("net_clearance")  # m above the net (puck edge)
    top_clearance: float = 0.05  # m below the top board (puck edge)
    max_paddle_speed: float = _P.default("max_paddle_speed")  # m/s of the contact point
    require_opponent_reach: bool | None = None  # None: when K > 0 (cooperative)
    database_weight: float = _P.default("database_weight")
    # m: hit position at most this far from a stored one
    max_database_distance: float = _P.default("max_database_distance")
    # m from the base to the wrist (joint 3) while some admissible hit keeps it; 0: off
    max_wrist_distance: float = _P.default("max_wrist_distance")
    own_speed_weight: float = 0.01
    opponent_samples: int = 16
    arm_inertia: bool = True  # the paddle yields: task-space inertia (see plan)
    contact_shift: float | None = None  # s; None: half the soft paddle contact (centring)
    avoid_position: float = 0.03  # m: around a hit the planner could not certify ...
    avoid_velocity: float = 0.3  # m/s: ... no new request (plan(avoid=...))
    # m between the return's centre and another puck's predicted centre (HitStrategy.traffic);
    # 0: off (the node's puck_clearance applies only with avoid_pucks)
    puck_clearance: float = 0.0
    clearance_samples: int = 24  # samples of the return flight for that check
    # s from the robot's planned hits of other pucks (HitStrategy.other_hits, juggling; else as
    # far from them as the flight allows); 0: off
    hit_spacing: float = _P.default("hit_spacing")
    # s between the return's arrival at the opponent and the other pucks' time in its hitting
    # region (HitStrategy.traffic, juggling); 0: off
    opponent_spacing: float = _P.default("opponent_spacing")

    def resolved_weights(self) -> StrategyWeights:
        return self.weights if self.weights is not None else weights_for_mode(self.mode)


@dataclass(frozen=True)
class FilterConfig:
    position_tolerance: float = _P.default("position_tolerance")  # m: re-issue when the hit pose moves more
    angle_tolerance: float = 0.03  # rad
    velocity_tolerance: float = _P.default("velocity_tolerance")  # m/s (and rad/s)
    t_window: float = _P.default("t_window")  # s: t_h may move by this much on an update
    freeze_lead: float = _P.default("freeze_lead")  # s: no updates closer than this to t_h
    min_interval: float = _P.default("min_interval")  # s between two requests
    release_after: float = 0.15  # s after t_h: the hit is over, plan anew
    evaluate_period: float = _P.default("evaluate_period")  # s: evaluate (plan or re-plan) at most
    # this often (an update cannot go out faster than min_interval anyway)

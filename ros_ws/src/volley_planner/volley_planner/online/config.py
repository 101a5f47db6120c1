"""The deformation planner's parameters and the online layer's configuration.

``PLANNER_PARAMETERS`` is the one declaration of every ``deformation_planner`` parameter
(name, default, range, description, volley_common.params): the node declares it, the YAML
files are checked against it, docs/parameters.md is generated from it, and
:class:`OnlineConfig` takes its defaults from it (:meth:`OnlineConfig.from_parameters`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from volley_common.stamps import MAX_FUTURE_PARAMETERS
from volley_common.hit_request import HitRequest
from volley_common.params import Param, ParameterSpec
from volley_description.kinematics import wrap_angle

from volley_planner.algorithm1.algorithm1 import DT, Disturbance, ReturnToRest
from volley_planner.bounds.torque_bounds import TORQUE_BOUND_METHODS

PLANNER_PARAMETERS = (
    ParameterSpec(
        Param("robot", "", "left or right; empty: taken from the namespace"),
        Param(
            "max_swing_duration",
            0.45,
            "from rest, start the swing at most this long before the hit, s (wait at rest before; the stored swings last 0.375-0.44 s)",
            range=(0.05, 2.0),
        ),
        Param(
            "same_hit_window",
            0.15,
            "a request whose hit time is within this of the active hit (s) updates it; a later one is the next hit and waits (juggling)",
            range=(0.01, 5.0),
        ),
        Param("hit_done_after", 0.03, "the next hit is planned this long (s) after the active hit", range=(0.0, 1.0)),
        Param(
            "min_swing_from_rest",
            0.3,
            "chain from rest after the active motion when that leaves a swing of at least this (s); else re-deform from the returning arm",
            range=(0.05, 2.0),
        ),
        Param(
            "return_duration_scales",
            [1.0],
            "the returns to rest tried in turn, as factors of each stored motion's own return duration: a motion that failed only after the hit is tried again with the next, slower one (algorithm1, Slower returns); [1.0]: the paper's fixed return",
            range=(0.01, 100.0),
        ),
        Param(
            "certify_contact",
            False,
            "put the hit's contact model (contact_force, contact_friction, contact_offset, contact_before, contact_after) into the torque bounds as eq. 27's [F_ext]; false: the bounds leave the contact out and the referee counts the torques around a hit apart",
        ),
        Param(
            "contact_force",
            20.0,
            "peak push of the puck on the paddle at a hit, N: the contact model's bound (bench/contact_wrench.py measures the pushes in MuJoCo; this is their peak with a margin, tests/test_contact_model.py checks it)",
            range=(0.0, 1000.0),
        ),
        Param(
            "contact_friction",
            0.3,
            "the contact model's bound of the tangential over the normal push: the friction coefficient of the puck-paddle pairs (cell.yaml friction.paddle)",
            range=(0.0, 2.0),
        ),
        Param("contact_offset", 0.03, "contact point at most this far from the paddle centre, m", range=(0.0, 0.2)),
        Param(
            "contact_before",
            0.015,
            "s of the contact window before the requested t_hit (the push can start early: the hit's timing error)",
            range=(0.0, 0.1),
        ),
        Param(
            "contact_after",
            0.025,
            "s of the contact window after the requested t_hit (the soft contact lasts ~15 ms)",
            range=(0.0, 0.2),
        ),
        Param(
            "compute_budget",
            0.04,
            "Δt_comp: sim s between receiving a request and the start of the new motion (Fig. 4); Algorithm 1 gets it in wall time",
            range=(0.001, 1.0),
        ),
        Param(
            "bound_method",
            "analytic",
            "torque bounds of the certificate: analytic, mixed or inf_norm (Sec. IV); without a disturbance all three agree, with one analytic is the tightest here (mixed encloses M^-1 by the light wrist's eigenvalue; inf_norm certified none of bench/disturbance_methods.py's requests)",
            choices=tuple(TORQUE_BOUND_METHODS),
        ),
        Param(
            "disturbance_torque",
            [0.0, 0.0, 0.0],
            "assumed |tau_dist| per joint, Nm (eq. 29); one value or three (> 0: use bound_method analytic, bench/disturbance_methods.py)",
            range=(0.0, 1000.0),
        ),
        Param(
            "trajectory_point_period",
            0.005,
            "spacing of the joint_trajectory points, s (the 1 ms samples before the hit, the hit and the end are always points)",
            range=(0.001, 0.05),
        ),
        Param(
            "sampled_loop_error",
            True,
            "include the 1 kHz loop's own tracking error (torque held for 1 ms on the simulator's semi-implicit steps, volley_planner.bounds.sampled_loop) in the torque bounds; false: the continuous-time loop of Sec. IV-C only, whose bounds the commanded torque can leave by ~0.02 Nm",
        ),
        Param(
            "sampled_loop_margin",
            0.05,
            "relative widening of the predicted loop error (the prediction is within 3e-4 of MuJoCo's; test_sampled_loop.py)",
            range=(0.0, 1.0),
        ),
        Param(
            "warm_start",
            True,
            "certify every database motion once at start-up and reuse its refinement grid (algorithm1)",
        ),
        Param(
            "warm_start_torque_fraction",
            0.8,
            "the warm start refines each motion's grid further as if the torque limit were this fraction of tau_nom, so a request near it needs no refinement pass of its own (Algorithm1._learn_grid)",
            range=(0.05, 1.0),
        ),
        Param("max_candidates", 0, "i_max of Algorithm 1: motions tried per request; 0: all", range=(0, 1000)),
        Param(
            "max_real_time_factor",
            1.0,
            "sim s per wall s at most (lockstep ~0.8, realtime 1.0): Algorithm 1's wall budget is compute_budget / this",
            range=(0.01, 100.0),
        ),
        Param(
            "budget_clock",
            "sim",
            "sim: Algorithm 1 may compute until compute_budget - min_start_lead - publish_reserve sim s passed (read from /clock while it computes); wall: for compute_budget / max_real_time_factor - publish_reserve wall s",
            choices=("sim", "wall"),
        ),
        Param(
            "max_compute_budget",
            0.2,
            "sim s: a motion that starts later than now + compute_budget (a swing from rest) may compute until its start, at most this long; 0: compute_budget only",
            range=(0.0, 5.0),
        ),
        Param(
            "min_real_time_factor",
            0.05,
            "budget_clock sim: count at least this many sim s per wall s (a stalled sim still ends the computation)",
            range=(1e-06, 100.0),
        ),
        Param(
            "publish_reserve",
            0.002,
            "wall s of the budget kept for building and sending the trajectory",
            range=(0.0, 0.5),
        ),
        Param(
            "min_start_lead",
            0.0005,
            "publish only if the start is still this far (sim s) ahead of the sim, else report 'late'",
            range=(0.0, 0.5),
        ),
        Param(
            "replan_position_threshold",
            0.002,
            "while a plan is active, ignore requests whose hit position moved less than this (m) ...",
            range=(0.0, 1.0),
        ),
        Param(
            "replan_angle_threshold", 0.01, "... and whose hit angle moved less than this (rad) ...", range=(0.0, 3.2)
        ),
        Param(
            "replan_velocity_threshold",
            0.02,
            "... and whose hit velocity changed less than this (m/s) ...",
            range=(0.0, 10.0),
        ),
        Param(
            "replan_angular_velocity_threshold",
            0.1,
            "... and angular velocity less than this (rad/s) ...",
            range=(0.0, 100.0),
        ),
        Param("replan_time_threshold", 0.002, "... and whose hit time moved less than this (s)", range=(0.0, 1.0)),
        Param(
            "initial_error_from_tracking",
            True,
            "certify each plan from the controller's newest tracking_error (|e|, |ė| at t_start bounded by the free error dynamics); false: assume zero error at t_start",
        ),
        Param(
            "tracking_error_max_age",
            0.05,
            "sim s: an older tracking_error is not used (zero error assumed)",
            range=(0.001, 10.0),
        ),
        Param(
            "controller_answer_timeout",
            0.1,
            "sim s a request waits for the controller's trajectory_status answer to the active plan before it is deformed from that plan anyway; 0: never waits (once the controller answered any plan)",
            range=(0.0, 5.0),
        ),
        Param("warn_throttle", 1.0, "wall s between repeated warnings about the same cause", range=(0.0, 60.0)),
        Param("diagnostics_period", 1.0, "wall s between /diagnostics reports", range=(0.01, 60.0)),
        Param("cell_file", "", "cell.yaml; empty: volley_description's default"),
        Param(
            "pucks",
            ["puck"],
            "the pucks whose hit strategies send requests: the first on hit_request, each other one on <puck>/hit_request (juggling: [puck, puck2])",
        ),
        Param(
            "kernels",
            "compiled",
            "the certificate's hot path: compiled (numba kernels, compiled or loaded from the cache at "
            "start-up) or numpy (the reference implementation, to check a surprising verdict; also "
            "VOLLEY_KERNELS=numpy: numpy if either says so)",
            choices=("compiled", "numpy"),
        ),
        Param(
            "motion_database",
            "",
            "motion database: '' the default one volley_planner ships, 'juggle' the juggling one (motion_database_juggle), or a directory",
        ),
    )
    + MAX_FUTURE_PARAMETERS
)
_P = PLANNER_PARAMETERS.default


@dataclass(frozen=True)
class ReplanThresholds:
    """A request closer than all of these to the active plan's request is ignored:
    ``position`` (m, |Δ(x, y)|), ``angle`` (rad, |Δφ|), ``velocity`` (m/s, |Δ(ẋ, ẏ)|),
    ``angular_velocity`` (rad/s, |Δω|), ``time`` (s, |Δt_h|)."""

    position: float = _P("replan_position_threshold")
    angle: float = _P("replan_angle_threshold")
    velocity: float = _P("replan_velocity_threshold")
    angular_velocity: float = _P("replan_angular_velocity_threshold")
    time: float = _P("replan_time_threshold")

    def same(self, a: HitRequest, b: HitRequest) -> bool:
        dphi = wrap_angle(a.x[2] - b.x[2])
        return (
            math.hypot(*(a.x[:2] - b.x[:2])) < self.position
            and abs(dphi) < self.angle
            and math.hypot(*(a.xd[:2] - b.xd[:2])) < self.velocity
            and abs(a.xd[2] - b.xd[2]) < self.angular_velocity
            and abs(a.t_hit - b.t_hit) < self.time
        )


@dataclass(frozen=True)
class OnlineConfig:
    """``compute_budget``: Δt_comp in sim seconds (t_start >= now + Δt_comp);
    ``max_real_time_factor``: sim seconds per wall second at most; ``publish_reserve``: wall
    seconds of the budget kept for building and sending the message; ``budget_clock``: 'sim'
    (Algorithm 1's budget in sim seconds when :meth:`OnlinePlanner.decide` gets a sim clock) or
    'wall'; ``min_real_time_factor``: sim seconds counted per wall second at least (a stalled
    sim still ends the computation); ``max_compute_budget``: when the new motion starts later
    than now + compute_budget (a swing from rest waits for its start), Algorithm 1 may use the
    time until that start, up to this many sim seconds (0: compute_budget only); ``min_start_lead``: the
    start must still be this far (sim s) ahead of the latest sim time when publishing;
    ``trajectory_point_period``: spacing of the trajectory points (s, a multiple of 1 ms);
    ``bound_method``, ``disturbance``, ``max_candidates``: passed to Algorithm 1;
    ``same_hit_window``, ``hit_done_after``, ``min_swing_from_rest``: chaining hits (module
    docstring, *Next hit*); ``return_duration_scales``: the returns Algorithm 1 tries in turn,
    as factors of each motion's own (``ReturnToRest.duration_scales``; (1,): the paper's)."""

    compute_budget: float = _P("compute_budget")
    bound_method: str = _P("bound_method")
    disturbance: Disturbance = Disturbance()
    max_candidates: int | None = None  # None: all
    trajectory_point_period: float = _P("trajectory_point_period")
    max_real_time_factor: float = _P("max_real_time_factor")
    publish_reserve: float = _P("publish_reserve")
    budget_clock: str = _P("budget_clock")
    min_real_time_factor: float = _P("min_real_time_factor")
    max_compute_budget: float = _P("max_compute_budget")
    min_start_lead: float = _P("min_start_lead")
    thresholds: ReplanThresholds = ReplanThresholds()
    max_swing_duration: float = _P("max_swing_duration")
    certify_contact: bool = _P("certify_contact")
    contact_force: float = _P("contact_force")
    contact_friction: float = _P("contact_friction")
    contact_offset: float = _P("contact_offset")
    contact_before: float = _P("contact_before")
    contact_after: float = _P("contact_after")
    same_hit_window: float = _P("same_hit_window")
    hit_done_after: float = _P("hit_done_after")
    min_swing_from_rest: float = _P("min_swing_from_rest")
    initial_error_from_tracking: bool = _P("initial_error_from_tracking")
    tracking_error_max_age: float = _P("tracking_error_max_age")
    controller_answer_timeout: float = _P("controller_answer_timeout")
    return_duration_scales: tuple = tuple(_P("return_duration_scales"))

    def __post_init__(self):
        PLANNER_PARAMETERS.check({f.name: getattr(self, f.name) for f in fields(self) if f.name in PLANNER_PARAMETERS})
        if not 0 <= self.publish_reserve < self.compute_budget / self.max_real_time_factor:
            raise ValueError(
                f"publish_reserve must be in [0, compute_budget / max_real_time_factor), got {self.publish_reserve}"
            )
        if not self.sim_budget > 0:
            raise ValueError(f"compute_budget - min_start_lead - publish_reserve must be > 0, got {self.sim_budget}")
        if not 0 <= self.hit_done_after < self.same_hit_window:
            raise ValueError(
                f"need 0 <= hit_done_after < same_hit_window, got {self.hit_done_after} and {self.same_hit_window}"
            )
        # validated (and made a tuple of floats) by the ReturnToRest it becomes
        object.__setattr__(
            self, "return_duration_scales", ReturnToRest(duration_scales=self.return_duration_scales).duration_scales
        )
        if not self.trajectory_point_period >= DT - 1e-12:
            raise ValueError(f"trajectory_point_period must be >= {DT} s, got {self.trajectory_point_period}")

    @property
    def wall_budget(self) -> float:
        """Wall seconds Algorithm 1 may use."""
        return self.compute_budget / self.max_real_time_factor - self.publish_reserve

    @property
    def sim_budget(self) -> float:
        """Sim seconds Algorithm 1 may use (budget_clock='sim'): the start must still be
        min_start_lead ahead once the message is built and sent (publish_reserve, at most as
        many sim seconds as wall seconds in realtime, fewer in lockstep)."""
        return self.compute_budget - self.min_start_lead - self.publish_reserve

    def budgets(self, slack: float) -> tuple[float, float]:
        """(sim, wall) seconds Algorithm 1 may use for a motion that starts ``slack`` sim s
        after now: the time until the start (less the lead and the publishing reserve), at
        least the compute_budget's share, at most max_compute_budget."""
        sim, wall = self.sim_budget, self.wall_budget
        if self.max_compute_budget > 0:
            until_start = min(self.max_compute_budget, slack - self.min_start_lead)
            sim = max(sim, until_start - self.publish_reserve)
            wall = max(wall, until_start / self.max_real_time_factor - self.publish_reserve)
        return sim, wall

    @classmethod
    def from_parameters(cls, values: dict) -> OnlineConfig:
        """The config of the deformation_planner's parameter values (``PLANNER_PARAMETERS``
        names): same-named fields directly, the replan thresholds, the disturbance and
        ``max_candidates`` (0: all) composed."""
        direct = {f.name: values[f.name] for f in fields(cls) if f.name in values}
        dist = list(values["disturbance_torque"])
        if len(dist) not in (1, 3):
            raise ValueError(f"disturbance_torque must be 1 or 3 values >= 0 (Nm), got {dist}")
        direct.update(
            disturbance=Disturbance(tau_dist=dist if len(dist) == 3 else dist[0]),
            max_candidates=values["max_candidates"] or None,
            return_duration_scales=tuple(values["return_duration_scales"]),
            thresholds=ReplanThresholds(
                *(
                    values[f"replan_{k}_threshold"]
                    for k in ("position", "angle", "velocity", "angular_velocity", "time")
                )
            ),
        )
        return cls(**direct)

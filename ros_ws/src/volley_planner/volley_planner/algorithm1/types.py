"""The input and result types of Algorithm 1, its constants and the joint limits it certifies.

:class:`PlanningInput` in, :class:`PlanningResult` out (in the spirit of Ruckig's
``InputParameter`` / ``Trajectory``); the 1 ms samples of the result; :class:`Reason` and
:class:`CandidateVerdict` say why a candidate failed. Pure numpy, no rclpy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from volley_planner.bounds.bernstein import PiecewisePolynomial
from volley_planner.bounds.kinematic_bounds import KinematicBounds
from volley_planner.bounds.sampled_loop import LoopError
from volley_planner.bounds.samples import TimeSamples
from volley_planner.bounds.torque_bounds import Disturbance, TorqueBounds

DT = 1e-3
ORDER = 2  # cubic deformation: positions and velocities at the boundaries
STOP, EXECUTE = "stop", "execute"


def task_vector(v, name) -> np.ndarray:
    """``v`` as a read-only (3,) array of finite numbers (x, y, phi or its derivatives)."""
    a = np.asarray(v, float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be 3 finite numbers (x, y, phi), got {v!r}")
    a.setflags(write=False)
    return a


# ---------------------------------------------------------------------- input types
@dataclass(frozen=True)
class TaskState:
    """Task state (x, y, phi) in the robot base frame and its first two derivatives."""

    x: np.ndarray
    xd: np.ndarray = (0.0, 0.0, 0.0)
    xdd: np.ndarray = (0.0, 0.0, 0.0)

    def __post_init__(self):
        for k in ("x", "xd", "xdd"):
            object.__setattr__(self, k, task_vector(getattr(self, k), k))


@dataclass(frozen=True)
class ReturnToRest:
    """The end of phase 2: ``pose`` (default: the cell's ``arm.rest_task``) at rest at the
    absolute time ``t_final`` (default: t_hit + s x the chosen motion's own return duration).

    ``duration_scales``: the factors s tried in turn when ``t_final`` is not given (module
    docstring, *Slower returns*): a motion that failed only after the hit is tried again
    with the next, slower return. The default (1,) is the paper's fixed return."""

    pose: np.ndarray | None = None
    t_final: float | None = None
    duration_scales: tuple = (1.0,)

    def __post_init__(self):
        if self.pose is not None:
            object.__setattr__(self, "pose", task_vector(self.pose, "pose"))
        scales = tuple(float(s) for s in np.atleast_1d(np.asarray(self.duration_scales, float)))
        if not scales or not all(math.isfinite(s) and s > 0 for s in scales):
            raise ValueError(f"duration_scales must be positive finite factors, got {self.duration_scales!r}")
        object.__setattr__(self, "duration_scales", scales)


@dataclass(frozen=True)
class SelectionWeights:
    """k_c1 (velocity, s^2/m^2), k_c2 (position, 1/m^2), k_c3 (duration, 1/s^2) of eq. 41.
    The defaults weigh 0.1 m/s of hit velocity like 3.2 cm of hit position and 32 ms of
    phase duration (the paper gives no values)."""

    k_c1: float = 1.0
    k_c2: float = 10.0
    k_c3: float = 10.0


@dataclass(frozen=True)
class HitContact:
    """A short contact around the hit (eq. 27, Fig. 16c): an external wrench (F_x, F_y, M_z)
    in the base frame within [force_lo, force_hi] on [t_hit - before, t_hit + after]. The
    planner turns it into a :class:`torque_bounds.ContactDisturbance` per candidate
    (``contact_torque_from_force``) and puts the window's ends on the grid."""

    force_lo: np.ndarray
    force_hi: np.ndarray
    before: float = 0.005
    after: float = 0.005
    angle_margin: float = 0.02


@dataclass(frozen=True)
class PlanningInput:
    """One request to Algorithm 1 (times in seconds on the caller's clock, task states in
    the robot base frame).

    ``current_time``: when the request is made (t_start of Fig. 4). ``start_state``: the
    desired state at ``start_time`` (default ``current_time``), where the new motion takes
    over; an online caller uses start_time >= current_time + compute_budget.
    ``motion_start_time``: start of the current swing (default start_time; see the module
    docstring on re-deformation). ``hit_state`` (x_h, xd_h; its xdd is ignored) at ``t_hit``.
    ``compute_budget``: Δt_comp (s). ``bound_method``: 'mixed' | 'analytic' | 'inf_norm'.
    ``disturbance``: the assumed |tau_dist| etc. (``torque_bounds.Disturbance``; zero by
    default); ``hit_contact``: optional contact around the hit. ``weights``: eq. 41.
    ``max_candidates``: i_max of Algorithm 1 (default: the whole database).
    ``budget_spent``: optional ``() -> seconds`` of ``compute_budget`` spent so far, on the
    caller's clock (default: the planner's wall clock since plan() began). ``loop_state``:
    ``(e, ė, qdd_before)`` of the sampled loop at the start, as the current plan's
    prediction says (:meth:`sampled_loop.LoopError.state_at` and the reference acceleration
    the controller commands there; default: zero error, and no switch term; only with
    ``sampled_loop``)."""

    current_time: float
    start_state: TaskState
    hit_state: TaskState
    t_hit: float
    return_to_rest: ReturnToRest = ReturnToRest()
    compute_budget: float = 0.01
    bound_method: str = "analytic"
    disturbance: Disturbance = Disturbance()
    hit_contact: HitContact | None = None
    weights: SelectionWeights = SelectionWeights()
    start_time: float | None = None
    motion_start_time: float | None = None
    max_candidates: int | None = None
    budget_spent: Callable[[], float] | None = None
    loop_state: tuple | None = None

    @property
    def t_start(self) -> float:
        return float(self.current_time if self.start_time is None else self.start_time)

    @property
    def t_motion_start(self) -> float:
        return self.t_start if self.motion_start_time is None else float(self.motion_start_time)


@dataclass(frozen=True)
class JointLimits:
    """Kinematic limits of the certificate: ``position (3, 2)`` (default: cell.yaml
    ``arm.joint_range``), optional ``velocity`` and ``acceleration`` (rad/s, rad/s^2; one
    number or one per joint; the cell defines none)."""

    position: np.ndarray
    velocity: np.ndarray | None = None
    acceleration: np.ndarray | None = None


# ---------------------------------------------------------------------- result types
def _with_return(motion_id: str, return_scale: float) -> str:
    """A motion's name, with its return's scale where that is not the motion's own."""
    return motion_id if return_scale == 1.0 else f"{motion_id} (return x{return_scale:g})"


@dataclass
class JointTrajectorySamples(TimeSamples):
    """The motion to execute, every ``dt`` from the start time: ``t (N,)``, ``q, qd, qdd,
    tau (N, 3)`` (tau: nominal inverse dynamics, zero tracking error, no disturbance)."""

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    dt: float = DT


@dataclass
class TaskTrajectorySamples(TimeSamples):
    """The deformed task-space motion x_d at the same times: ``x, xd, xdd (N, 3)``."""

    x: np.ndarray
    xd: np.ndarray
    xdd: np.ndarray


@dataclass
class DeformedMotion:
    """x_d = x_o(re-timed) + x_s as functions of time (for re-deformation: evaluate the
    current plan's desired state at a later start time). ``original``: the re-timed x_o on
    [motion_start_time, t_final]; ``spline``: x_s on [start, t_hit, t_final] including the
    translation of eq. 13 (per phase); ``time_scale``: (s1, s2), stored / requested phase
    duration."""

    original: PiecewisePolynomial
    spline: PiecewisePolynomial
    times: np.ndarray
    time_scale: tuple

    def __call__(self, t, derivative: int = 0) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, float))
        return self.original(t, derivative) + self.spline(t, derivative)

    def derivatives(self, t, orders=(0, 1, 2)) -> tuple[np.ndarray, ...]:
        """``tuple(self(t, k) for k in orders)``, each polynomial evaluated in one pass."""
        t = np.atleast_1d(np.asarray(t, float))
        return tuple(o + s for o, s in zip(self.original.derivatives(t, orders), self.spline.derivatives(t, orders)))

    def state(self, t: float) -> TaskState:
        return TaskState(*(v[0] for v in self.derivatives(t)))


@dataclass
class Reason:
    """Why a candidate (or the whole request) failed. ``bound``: 'timing', 'compute_budget',
    'reach' (out of the workspace / singular), 'joint_position', 'joint_velocity',
    'joint_acceleration', 'torque', 'tracking_certificate', 'hold' (the hold after t_final);
    ``interval``: index in the
    candidate's superimposed grid (None where not applicable) and its time range
    ``[t_start, t_end]`` (a 'timing' reason: the phase's); ``joint`` 1..3 (None: not
    joint-specific); ``value`` vs ``limit``; ``sampled``: True if the 1 ms samples themselves
    violate the limit (a certain violation), False if only the conservative bound does (not
    certifiable)."""

    bound: str
    message: str
    motion_id: str | None = None
    interval: int | None = None
    t_start: float | None = None
    t_end: float | None = None
    joint: int | None = None
    value: float | None = None
    limit: float | None = None
    sampled: bool = False

    def __str__(self) -> str:
        where = f"{self.motion_id}: " if self.motion_id else ""
        return where + self.message


@dataclass
class CandidateVerdict:
    """One database motion as tried by Algorithm 1 (in eq. 41 order)."""

    motion_id: str
    index: int
    cost: float
    cost_terms: tuple
    time_scale: tuple
    verdict: str  # 'feasible' | 'infeasible' | 'late' | 'not checked'
    reasons: list = field(default_factory=list)
    n_intervals: int = 0
    refinements: int = 0
    compute_time: float = 0.0
    deformation_size: tuple = (math.nan, math.nan)  # max |D| position, velocity at the boundaries
    return_scale: float = 1.0  # phase 2 / the motion's own return (*Slower returns*)

    @property
    def label(self) -> str:
        return _with_return(self.motion_id, self.return_scale)


@dataclass
class PlanningResult:
    """Outcome of :meth:`Algorithm1.plan`.

    ``feasible`` / ``verdict`` ('execute' | 'stop'); for a feasible plan: ``motion_id``,
    ``trajectory`` (1 ms joint samples), ``task`` (task samples), ``motion`` (x_d as
    functions), ``kinematics`` (the certified KinematicBounds), ``bounds`` (the TorqueBounds
    that certified it), ``margins`` (tau_nom - |tau| bound, per interval and joint) and
    ``min_margin`` (per joint). ``reasons``: why it stopped (per tried motion the worst
    violation per bound and joint, plus budget / timing reasons). ``tried``: per candidate
    verdicts in eq. 41 order. ``ranking``: (motion index, eq. 41 cost) of all motions.
    ``compute_time``: seconds from the start of plan(). ``loop_error``: the sampled loop's
    predicted error along the trajectory (with ``sampled_loop``), else None. ``hold``: the
    torque bounds of the hold after t_final (``certify.hold_bounds``), certified too."""

    feasible: bool
    verdict: str
    motion_id: str | None = None
    motion_index: int | None = None
    trajectory: JointTrajectorySamples | None = None
    task: TaskTrajectorySamples | None = None
    motion: DeformedMotion | None = None
    kinematics: KinematicBounds | None = None
    bounds: TorqueBounds | None = None
    margins: np.ndarray | None = None
    min_margin: np.ndarray | None = None
    reasons: list = field(default_factory=list)
    tried: list = field(default_factory=list)
    ranking: list = field(default_factory=list)
    compute_time: float = 0.0
    return_scale: float = 1.0  # of the executed plan's phase 2 (*Slower returns*)
    loop_error: LoopError | None = None
    hold: TorqueBounds | None = None  # the certified hold after t_final (certify.hold_bounds)

    def summary(self) -> str:
        """One line for logs / the feasibility topic."""
        tried = ", ".join(f"{v.label}:{v.verdict}" for v in self.tried)
        if self.feasible:
            return (
                f"execute {_with_return(self.motion_id, self.return_scale)} (min torque margin "
                f"{np.round(self.min_margin, 3).tolist()} Nm, "
                f"{self.kinematics.grid.n_intervals} intervals, {self.bounds.method}) in "
                f"{self.compute_time * 1e3:.2f} ms; tried {tried}"
            )
        first = str(self.reasons[0]) if self.reasons else "no reason"
        return f"stop after {self.compute_time * 1e3:.2f} ms: {first} (+{len(self.reasons) - 1} more); tried {tried}"

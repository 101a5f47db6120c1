"""Algorithm 1 of the paper: motion selection (eq. 41), spline deformation, feasibility check.

    planner = Algorithm1(MotionDatabase.load(), load_cell())
    result = planner.plan(PlanningInput(current_time=0.0, start_state=TaskState(rest),
                                        hit_state=TaskState(x_h, xd_h), t_hit=0.375))
    if result.feasible: execute result.trajectory (1 ms samples of q, qd, qdd)
    else:               stop; result.reasons says which bound, interval, joint

Explicit input and result types in the spirit of Ruckig's ``InputParameter`` / ``Trajectory``:
:class:`PlanningInput` in, :class:`PlanningResult` out. Pure numpy, no rclpy.

The loop (Algorithm 1, Sec. II-B; Sec. V-B):

1. Sort the database motions by eq. 41,
   ``k_c1 |xd_h - xd_h,i|^2 + k_c2 |x_h - x_h,i|^2 + k_c3 (duration mismatch)^2``, with the
   stored hit states of the motions and, as the duration term, the squared mismatch of the
   phase durations (phase 1: motion start -> t_hit; phase 2: t_hit -> t_final when the request
   fixes t_final). Full task vectors (x, y, phi) and (vx, vy, omega).
2. For each motion in that order, while the compute budget lasts:

   a. *Re-time* x_o onto the requested boundary times (see "Timing" below);
   b. *deform* it (Sec. III, cubic, n = 2: position and velocity prescribed at the start, at
      the hit and at the rest pose at t_final);
   c. sample the deformed motion every 1 ms and map it to joint space (q = IK(x_d),
      qd = J^-1 xd_d, qdd = J^-1 (xdd_d - Jdot qd)), with the nominal torques: a cheap
      *necessary* check -- a sample outside the workspace, the joint range or the torque
      limit rejects the motion with the exact time and joint;
   d. *certify* it (Sec. IV): kinematic bounds on the superimposed grid (eqs. 19, 24-26;
      reach / singularity, joint range, optional speed and acceleration limits) and torque
      bounds with the requested method (analytic, mixed, inf-norm; eqs. 27-39, disturbance
      and an optional contact around the hit; with ``sampled_loop``, the 1 kHz loop's own
      tracking error predicted from the samples of c, :mod:`sampled_loop`). Intervals whose
      bound exceeds a limit are
      split and re-bounded (adaptive refinement, below); the first motion whose every
      interval is certified is returned.
3. Stop ("stop" verdict) when no motion is certified or the budget is spent, with reasons.

Timing: the paper fixes the boundary times -- "The time to reach the hit point and the time
back to the resting position are fixed both for original and deformed trajectories" (Fig. 8)
-- and aligns the original's grid with the deformation grid at the fixed boundary times
(Fig. 4); eq. 41 weighs the duration mismatch so that a motion of about the right duration is
chosen. The requested times rarely equal a stored motion's, so x_o is re-timed onto the
requested phase durations: phase 1 of the original, [0, t_h^o], is mapped affinely onto
[motion_start_time, t_hit], phase 2, [t_h^o, t_f^o], onto [t_hit, t_final] (t_final
defaults to t_hit + the motion's own return duration, i.e. a pure shift of phase 2). On the
shared normalised power form (``bernstein``) an affine re-timing is only a relabelling of
the breakpoints: the coefficients stay, the eq. 19 bounds of [x_o] stay, those of [xd_o] and
[xdd_o] scale exactly by s and s^2 (s = stored / requested duration of the piece), so the
offline precomputation still applies. Each phase keeps its position and its derivative
profile up to the constant factor s^k; with eq. 41's duration term s stays near 1, and s = 1
(the request's timing equals the stored one) is the paper's setting exactly. Alternatives
considered: a pure time shift (the paper's Δt_comp formula of Sec. IV-B) would need a
stored motion of exactly the requested duration or idle waiting at rest -- with five motions
most requests would be served late or not at all; a uniform scaling of the whole motion
cannot match both phase durations. The two phases are scaled independently, so the re-timed
x_o may have a velocity kink at t_hit; the deformation is therefore solved per phase (one
two-point Hermite problem each, exactly the problem of ``deformation.deform_trajectory``,
whose solution splits per interval anyway when every boundary state is prescribed) with the
one-sided original states at t_hit. The deformed motion is C^1 at t_hit (position and
velocity prescribed; the acceleration jumps there, as for any cubic deformation, Sec. III).
``time_scale_range`` rejects candidates that would need an extreme re-timing.

Slower returns: the paper fixes the return's duration too, and so does the first pass here.
When no motion is certified, the motions whose every failure lay after the hit (phase 2:
torque, reach or joint range on an interval from t_hit on) are tried again with phase 2 lasting
s x their own return, for the next s of ``ReturnToRest.duration_scales`` (e.g. (1, 1.25, 1.5)),
within the same compute budget. Phase 1 and its deformation do not depend on the return, so a
motion that failed before the hit would fail again and is not retried. The re-timing of
phase 2 by 1/s scales its accelerations of x_o by 1/s^2 and gives the deformation that brings
the arm from the hit state back to rest more time. Of the left robot's first requests of a
flight in a recorded 30 s ``juggle`` run (156, planned from rest), 143 certified with the
stored returns and 153 with (1, 1.25, 1.5): 6 with 1.25 x, 4 with 1.5 x; none more of the
right robot's 49 (43), which fail by up to 89 Nm on joint 1 (``bench/juggle_database.py
--return-scales``). A request nothing certifies takes ~3x as long to stop (146 against 46 ms
median there). The arm is back at rest later, which a next hit (juggling) sees through the
plan's t_final.

Re-deformation mid-motion: ``start_state`` is the robot's desired state at ``start_time``
(default ``current_time``); ``motion_start_time`` is when the current swing started (default:
``start_time``, a swing from rest). Phase 1 of x_o is mapped onto [motion_start_time, t_hit]
and deformed from start_time on, so a request that only moves the hit state a little keeps
re-using the same part of the same original motion. An online caller passes start_time >=
current_time + compute_budget (Fig. 4: the robot keeps following its previous plan while
Algorithm 1 runs) and the desired state of that plan at start_time. Only position and
velocity are prescribed at start_time (n = 2): the acceleration (torque) may jump there.

Adaptive refinement: the database motions are fast (e.g. |xdd_phi| up to 265 rad/s^2, qdd_3
up to 350 rad/s^2) and on the stored 34-interval grid the interval extensions of eq. 32 lose
the correlation between the joint accelerations: the certified bound of the paper example's
|tau_1| is 148 Nm (mixed, no disturbance) for a true maximum of 13.7 Nm. Bounds on
sub-intervals are still bounds, so intervals that fail are split into ``split`` equal parts and
the bounds recomputed (original pieces restricted to the sub-intervals, ``original_mode=
"restrict"``), at most ``max_refinements`` times and up to ``max_intervals`` intervals
(a failed tracking-error certificate is retried once only). Starting from the stored grid, the
paper example certifies after two refinements (118 intervals, ~10 ms). Warm start
(``warm_start=True``, at construction, ~0.15 s): every stored motion is certified once at its
own timing and the refinement points it needed are kept in phase-normalised time, then refined
on as if the torque limit were ``warm_start_torque_fraction`` (0.8) x tau_nom; a request
starts from that grid, re-timed, so a nearby request needs no refinement (at fraction 1, half
of them needed one: ``bench/planner_latency.py``). Without any
refinement points the precomputed eq. 19 bounds of the original intervals are used (the
paper's method); on a finer grid the original pieces are restricted to the sub-intervals.
Every step only ever uses enclosures on each interval, so any grid certifies soundly.

Frames: task states are in the robot's base frame. The database is the left arm's; the right
arm is its mirror image with the same joint-space dynamics in its own base frame, so one
planner serves both arms in their own base frames.

Budget: the clock (``clock``, default ``time.perf_counter``) is read from the start of
:meth:`Algorithm1.plan`, unless the input brings its own measure of the spent budget
(``PlanningInput.budget_spent``, e.g. the sim seconds that passed: online_planner). Before each candidate and each refinement level, a spent budget
stops the search; a motion certified only after the budget is not returned (Algorithm 1:
``t >= Δt_comp`` counts as failure) -- its start time would already have passed.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from volley_planner.database import optimal_motion as om
from volley_planner.bounds.arm_dynamics import ArmDynamics
from volley_planner.bounds.bernstein import PiecewisePolynomial
from volley_planner.deformation.deformation import BoundaryConditions, deform_trajectory
from volley_planner.bounds.intervals import EPS, _stack
from volley_planner.bounds.kinematic_bounds import (
    KinematicBounds,
    OriginalBounds,
    TaskBounds,
    equitemporal_grid,
    kinematic_bounds,
    superimposed_grid,
)
from volley_planner.bounds.sampled_loop import LoopError, SampledLoop, sampled_loop_error
from volley_planner.bounds.torque_bounds import (
    TORQUE_BOUND_METHODS,
    ContactDisturbance,
    Disturbance,
    PDGains,
    TorqueBounds,
    contact_torque_from_force,
)

DT = 1e-3
ORDER = 2  # cubic deformation: positions and velocities at the boundaries
STOP, EXECUTE = "stop", "execute"


def _vec3(v, name) -> np.ndarray:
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
            object.__setattr__(self, k, _vec3(getattr(self, k), k))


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
            object.__setattr__(self, "pose", _vec3(self.pose, "pose"))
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
    bound_method: str = "mixed"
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


# ---------------------------------------------------------------------- result types
def _with_return(motion_id: str, return_scale: float) -> str:
    """A motion's name, with its return's scale where that is not the motion's own."""
    return motion_id if return_scale == 1.0 else f"{motion_id} (return x{return_scale:g})"


@dataclass
class JointTrajectorySamples:
    """The motion to execute, every ``dt`` from the start time: ``t (N,)``, ``q, qd, qdd,
    tau (N, 3)`` (tau: nominal inverse dynamics, zero tracking error, no disturbance)."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    dt: float = DT

    def index_of(self, t: float) -> int:
        i = int(np.argmin(np.abs(self.t - t)))
        if abs(self.t[i] - t) > 1e-9:
            raise ValueError(f"no sample at t = {t}")
        return i


@dataclass
class TaskTrajectorySamples:
    """The deformed task-space motion x_d at the same times: ``x, xd, xdd (N, 3)``."""

    t: np.ndarray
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
    'joint_acceleration', 'torque', 'tracking_certificate'; ``interval``: index in the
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
    predicted error along the trajectory (with ``sampled_loop``), else None."""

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


def _release_error_envelopes() -> None:
    """torque_bounds caches its (3, K, K) error-envelope matrices per grid (lru_cache, 64
    entries). Online every request has a new grid, so the cache never hits across requests
    and would hold up to 64 matrices of a few MB to tens of MB each (K up to
    ``max_intervals``); release them after each plan. (Only used with a non-zero
    disturbance.)"""
    from volley_planner.bounds import torque_bounds

    clear = getattr(getattr(torque_bounds, "_envelope_matrices", None), "cache_clear", None)
    if clear is not None:
        clear()


def _only_after(reasons: list, t_hit: float) -> bool:
    """Every reason lies after the hit: an interval or sample of phase 2, or phase 2's re-timing
    (its reason spans [t_hit, t_final]; the grid has a breakpoint at t_hit, so no interval
    straddles it). Phase 1 does not depend on the return, so a motion with any other reason
    (or one without a time) fails again with a slower one."""
    return bool(reasons) and all(r.t_start is not None and r.t_start >= t_hit for r in reasons)


# ---------------------------------------------------------------------- the planner
@dataclass(frozen=True)
class JointLimits:
    """Kinematic limits of the certificate: ``position (3, 2)`` (default: cell.yaml
    ``arm.joint_range``), optional ``velocity`` and ``acceleration`` (rad/s, rad/s^2; one
    number or one per joint; the cell defines none)."""

    position: np.ndarray
    velocity: np.ndarray | None = None
    acceleration: np.ndarray | None = None


@dataclass
class _Motion:
    """A database motion in the form the online loop needs (computed once)."""

    index: int
    name: str
    grid: np.ndarray
    hit_index: int
    t_hit: float
    t_final: float
    hit: np.ndarray
    hit_velocity: np.ndarray
    trajectory: PiecewisePolynomial
    bounds: TaskBounds
    subdivisions: int
    grid_hint: np.ndarray = field(default_factory=lambda: np.zeros(0))  # phase-normalised u in (0, 2)


class Algorithm1:
    """Algorithm 1 over a motion database (see the module docstring).

    ``database``: a :class:`motion_database.MotionDatabase` (checked against the cell's arm);
    ``cell``: ``volley_description.load_cell()``; ``gains``: the CT + PD gains the torque
    bounds assume; ``limits``: :class:`JointLimits`; refinement: ``max_refinements`` levels,
    each splitting a failing interval into ``split`` parts, while the grid stays within
    ``max_intervals``; ``initial_intervals``: an optional equitemporal grid (eq. 2) added at
    level 0; ``time_scale_range``: admissible s = stored / requested phase duration;
    ``dt``: sampling of the result; ``warm_start``: learn a refinement grid per motion at
    construction, refined to ``warm_start_torque_fraction`` x tau_nom (:meth:`_learn_grid`);
    ``clock``: seconds, for the compute budget; ``sampled_loop``: a
    :class:`sampled_loop.SampledLoop` (its ``dt`` must be ``dt``) to include the sampled
    control loop's own tracking error in the torque bounds, or None for the continuous-time
    loop of Sec. IV-C alone."""

    #: default of ``warm_start_torque_fraction`` (:meth:`_learn_grid`)
    WARM_START_TORQUE_FRACTION = 0.8

    def __init__(
        self,
        database,
        cell,
        gains: PDGains = PDGains(),
        limits: JointLimits | None = None,
        max_refinements: int = 3,
        split: int = 4,
        max_intervals: int = 600,
        initial_intervals: int = 0,
        time_scale_range: tuple = (0.5, 2.0),
        dt: float = DT,
        warm_start: bool = True,
        warm_start_torque_fraction: float = WARM_START_TORQUE_FRACTION,
        clock: Callable[[], float] = time.perf_counter,
        sampled_loop: SampledLoop | None = None,
    ):
        self.cell = cell
        self.arm = cell.kinematics()
        self.params = om.ArmParameters.from_cell(cell, "left")
        database.check_arm(self.params)
        self.dyn = ArmDynamics.from_cell(cell)
        self.gains = gains
        self.tau_nom = float(cell.tau_nom)
        a = cell.params["arm"]
        self.rest = _vec3(a["rest_task"], "rest_task")
        if limits is None:
            limits = JointLimits(np.asarray(a["joint_range"], float))
        self.limits = JointLimits(
            np.asarray(limits.position, float).reshape(3, 2),
            None if limits.velocity is None else np.broadcast_to(np.asarray(limits.velocity, float), (3,)),
            None if limits.acceleration is None else np.broadcast_to(np.asarray(limits.acceleration, float), (3,)),
        )
        self.max_refinements, self.split, self.max_intervals = int(max_refinements), int(split), int(max_intervals)
        self.initial_intervals = int(initial_intervals)
        self.time_scale_range = (float(time_scale_range[0]), float(time_scale_range[1]))
        self.dt = float(dt)
        self.clock = clock
        if sampled_loop is not None and abs(sampled_loop.dt - self.dt) > 1e-12:
            raise ValueError(
                f"the sampled loop's dt ({sampled_loop.dt} s) must be the sampling dt ({self.dt} s): "
                "its error is predicted on the 1 ms samples"
            )
        self.sampled_loop = sampled_loop
        self.motions = []
        for i, m in enumerate(database):
            ob = m.original_bounds()
            self.motions.append(
                _Motion(
                    i,
                    m.name,
                    np.asarray(m.grid, float),
                    m.spec.hit_index,
                    m.t_hit,
                    m.t_final,
                    np.asarray(m.spec.hit, float),
                    np.asarray(m.spec.hit_velocity, float),
                    ob.trajectory,
                    ob.bounds,
                    ob.subdivisions,
                )
            )
        if not self.motions:
            raise ValueError("empty motion database")
        self._hits = np.array([m.hit for m in self.motions])
        self._hit_velocities = np.array([m.hit_velocity for m in self.motions])
        self._phase1 = np.array([m.t_hit for m in self.motions])
        self._phase2 = np.array([m.t_final - m.t_hit for m in self.motions])
        if not 0.0 < warm_start_torque_fraction <= 1.0:
            raise ValueError(f"warm_start_torque_fraction must be in (0, 1], got {warm_start_torque_fraction}")
        self.warm_start_torque_fraction = float(warm_start_torque_fraction)
        self.warm_start_report: list[tuple[str, int, bool]] = []  # (motion, hint intervals, certified)
        if warm_start:
            for m in self.motions:
                m.grid_hint = self._learn_grid(m)

    def _learn_grid(self, m: _Motion) -> np.ndarray:
        """Warm start of the refinement: certify the stored motion itself (its own timing, mixed
        bounds, no disturbance) and keep the refinement points it needed, as phase-normalised
        times u (phase 1: u = t / t_h in [0, 1], phase 2: 1 + (t - t_h) / (t_f - t_h)). A
        request then starts from that grid, re-timed; deterministic (no learning online).

        Then, for a grid with room left (under half of ``max_intervals``), the refinement goes
        on from it as if the torque limit were ``warm_start_torque_fraction`` x tau_nom, within
        half of ``max_intervals``, and that finer grid is kept whether or not the motion
        certifies so (the bounds overestimate; most do not): a request deforms the motion and
        moves its torques, and a grid that only just certifies the stored motion needed another
        refinement pass for half of the requests near it (``bench/planner_latency.py``). The
        cap leaves a request room for its own refinement. ``warm_start_report``: per motion,
        the hint's intervals and whether the motion certified at tau_nom."""
        inp = PlanningInput(
            0.0,
            TaskState(self.rest),
            TaskState(m.hit, m.hit_velocity),
            m.t_hit,
            ReturnToRest(self.rest, m.t_final),
            compute_budget=math.inf,
        )
        pp, ob, _ = self._retime(m, inp)
        motion, _ = self._deform(m, inp, pp, (1.0, 1.0))
        loop_error = None if self.sampled_loop is None else self._loop_error(self._samples(motion)[1], m.t_hit)

        def certify(refine, **kw):
            v = CandidateVerdict(m.name, m.index, 0.0, (0.0, 0.0, 0.0), (1.0, 1.0), "")
            return self._certify(m, inp, motion, ob, [], refine, v, lambda: 0.0, math.inf, loop_error=loop_error, **kw)

        ok, kin, _ = certify(np.zeros(0))
        cap = self.max_intervals // 2
        if self.warm_start_torque_fraction < 1.0 and kin.grid.n_intervals < cap:
            _, kin, _ = certify(
                np.setdiff1d(kin.grid.times, pp.breakpoints),
                max_intervals=cap,
                tau_limit=self.warm_start_torque_fraction * self.tau_nom,
            )
        self.warm_start_report.append((m.name, kin.grid.n_intervals, ok))
        t = np.setdiff1d(kin.grid.times, pp.breakpoints)
        return np.where(t <= m.t_hit, t / m.t_hit, 1.0 + (t - m.t_hit) / (m.t_final - m.t_hit))

    # ------------------------------------------------------------------ eq. 41
    def selection_costs(self, inp: PlanningInput) -> tuple[np.ndarray, np.ndarray]:
        """Eq. 41 for every database motion: ``(cost (n_p,), terms (n_p, 3))``, terms = the
        weighted velocity, position and duration mismatches."""
        w = inp.weights
        dv = np.sum((inp.hit_state.xd - self._hit_velocities) ** 2, axis=1)
        dx = np.sum((inp.hit_state.x - self._hits) ** 2, axis=1)
        dt = (inp.t_hit - inp.t_motion_start - self._phase1) ** 2
        if inp.return_to_rest.t_final is not None:
            dt = dt + (inp.return_to_rest.t_final - inp.t_hit - self._phase2) ** 2
        terms = np.stack([w.k_c1 * dv, w.k_c2 * dx, w.k_c3 * dt], axis=1)
        return terms.sum(axis=1), terms

    def ranking(self, inp: PlanningInput) -> list[tuple[int, float]]:
        """Database motions sorted by eq. 41 (stable: ties keep the database order)."""
        cost, _ = self.selection_costs(inp)
        order = np.argsort(cost, kind="stable")
        return [(int(i), float(cost[i])) for i in order]

    # ------------------------------------------------------------------ the loop
    def plan(self, inp: PlanningInput) -> PlanningResult:
        t_begin = self.clock()
        wall = lambda: self.clock() - t_begin  # noqa: E731
        elapsed = wall if inp.budget_spent is None else inp.budget_spent
        if inp.bound_method not in TORQUE_BOUND_METHODS:
            raise ValueError(f"bound_method must be one of {sorted(TORQUE_BOUND_METHODS)}, got {inp.bound_method!r}")
        cost, terms = self.selection_costs(inp)
        order = np.argsort(cost, kind="stable")
        ranking = [(int(i), float(cost[i])) for i in order]
        result = PlanningResult(False, STOP, ranking=ranking)

        problem = self._timing_problem(inp)
        if problem is not None:
            result.reasons.append(Reason("timing", problem))
            result.compute_time = wall()
            return result
        budget = float(inp.compute_budget)
        n_max = len(order) if inp.max_candidates is None else min(len(order), int(inp.max_candidates))
        rtr = inp.return_to_rest
        candidates = [int(i) for i in order[:n_max]]
        for scale in (1.0,) if rtr.t_final is not None else rtr.duration_scales:
            retry: list[int] = []
            if self._candidates(result, inp, candidates, cost, terms, scale, elapsed, budget, retry) or not retry:
                break
            candidates = retry
        if not result.tried and not result.reasons:
            result.reasons.append(Reason("compute_budget", "no candidate checked"))
        result.compute_time = wall()
        _release_error_envelopes()
        return result

    def _candidates(
        self,
        result: PlanningResult,
        inp: PlanningInput,
        candidates: list[int],
        cost,
        terms,
        return_scale: float,
        elapsed,
        budget: float,
        retry: list[int],
    ) -> bool:
        """One pass of Algorithm 1's loop over ``candidates`` (database indices in eq. 41
        order) with phase 2 lasting ``return_scale`` x each motion's own return. Fills
        ``result``; True when the search is over (a motion certified, or the budget spent);
        ``retry`` gets the motions whose every failure lay after the hit (*Slower returns*)."""
        th, scale = float(inp.t_hit), float(return_scale)

        def unchecked(j: int) -> CandidateVerdict:
            return CandidateVerdict(
                self.motions[j].name,
                int(j),
                float(cost[j]),
                tuple(float(v) for v in terms[j]),
                (math.nan, math.nan),
                "not checked",
                return_scale=scale,
            )

        for rank, i in enumerate(candidates):
            m = self.motions[i]
            verdict = unchecked(i)
            if elapsed() >= budget:
                left = [self.motions[j].name for j in candidates[rank:]]
                result.reasons.append(
                    Reason(
                        "compute_budget",
                        f"compute budget of {budget * 1e3:.3f} ms spent after {elapsed() * 1e3:.3f} ms; "
                        f"not checked: {', '.join(left)}",
                        value=elapsed(),
                        limit=budget,
                    )
                )
                result.tried.extend(unchecked(j) for j in candidates[rank:])
                return True
            t_cand = self.clock()
            outcome = self._try(m, inp, verdict, elapsed, budget, return_scale)
            verdict.compute_time = self.clock() - t_cand
            result.tried.append(verdict)
            if outcome is not None:
                if elapsed() > budget:
                    verdict.verdict = "late"
                    result.reasons.append(
                        Reason(
                            "compute_budget",
                            f"{m.name} was certified after {elapsed() * 1e3:.3f} ms, beyond the "
                            f"compute budget of {budget * 1e3:.3f} ms: not executed",
                            motion_id=m.name,
                            value=elapsed(),
                            limit=budget,
                        )
                    )
                    return True
                verdict.verdict = "feasible"
                self._fill(result, m, outcome)
                result.return_scale = scale
                return True
            result.reasons.extend(verdict.reasons)
            if verdict.verdict == "not checked":  # budget spent inside the candidate
                result.tried.extend(unchecked(j) for j in candidates[rank + 1 :])
                return True
            if verdict.verdict == "infeasible" and _only_after(verdict.reasons, th):
                retry.append(i)
        return False

    # ------------------------------------------------------------------ pieces
    def _timing_problem(self, inp: PlanningInput) -> str | None:
        t0, ts, th = inp.t_start, inp.t_motion_start, float(inp.t_hit)
        if not all(np.isfinite([inp.current_time, t0, ts, th])):
            return "times must be finite"
        if t0 < inp.current_time:
            return f"start time {t0} is before the request time {inp.current_time}"
        if ts > t0:
            return f"motion start time {ts} is after the start time {t0}"
        if th <= t0:
            return f"hit time {th} is not after the start time {t0}"
        tf = inp.return_to_rest.t_final
        if tf is not None and not tf > th:
            return f"final time {tf} is not after the hit time {th}"
        if not inp.compute_budget >= 0:
            return "compute budget must be >= 0"
        return None

    def _retime(
        self, m: _Motion, inp: PlanningInput, return_scale: float = 1.0
    ) -> tuple[PiecewisePolynomial, OriginalBounds, tuple]:
        """x_o re-timed onto [motion_start, t_hit] and [t_hit, t_final] (module docstring);
        without a given t_final, phase 2 lasts ``return_scale`` x the motion's own return."""
        ts, th = inp.t_motion_start, float(inp.t_hit)
        tf = (
            th + return_scale * (m.t_final - m.t_hit)
            if inp.return_to_rest.t_final is None
            else float(inp.return_to_rest.t_final)
        )
        g, k = m.grid, m.hit_index
        b1 = ts + (g[: k + 1] / m.t_hit) * (th - ts)
        b2 = th + ((g[k:] - m.t_hit) / (m.t_final - m.t_hit)) * (tf - th)
        b1[0], b1[-1], b2[0], b2[-1] = ts, th, th, tf
        bp = np.concatenate((b1, b2[1:]))
        if np.any(np.diff(bp) <= 0):
            raise ValueError("re-timed grid is not increasing")
        ratio = np.diff(g) / np.diff(bp)  # s per piece
        pp = PiecewisePolynomial(bp, m.trajectory.coeffs)
        r = ratio[:, None]
        b = m.bounds
        # exact scaling of eq. 19 (xd by s, xdd by s^2), widened by the rounding of s
        xd = (b.xd * r).widen(relative=4 * EPS)
        xdd = (b.xdd * (r * r)).widen(relative=8 * EPS)
        scale = ((m.t_hit / (th - ts)), ((m.t_final - m.t_hit) / (tf - th)))
        return pp, OriginalBounds(pp, TaskBounds(b.x, xd, xdd), m.subdivisions), scale

    def _deform(self, m: _Motion, inp: PlanningInput, pp: PiecewisePolynomial, scale) -> tuple[DeformedMotion, tuple]:
        """Cubic deformation (n = 2) per phase; x_s carries the per-phase translation."""
        t0, th, tf = inp.t_start, float(inp.t_hit), float(pp.breakpoints[-1])
        rest = self.rest if inp.return_to_rest.pose is None else inp.return_to_rest.pose
        k = m.hit_index

        # x_o and its derivatives at t0, t_hit (one-sided: pieces k - 1 and k) and t_final
        pieces = np.array([pp.piece_index(t0), k - 1, k, pp.piece_index(tf)])
        o = np.stack(pp.derivatives([t0, th, th, tf], range(ORDER), piece=pieces), axis=1)  # (4, ORDER, 3)
        o0, oh_minus, oh_plus, of = o
        s0 = np.stack([inp.start_state.x, inp.start_state.xd])
        sh = np.stack([inp.hit_state.x, inp.hit_state.xd])
        sf = np.stack([rest, np.zeros(3)])
        d1 = deform_trajectory(BoundaryConditions([t0, th], np.stack([s0, sh])), np.stack([o0, oh_minus]), ORDER)
        d2 = deform_trajectory(BoundaryConditions([th, tf], np.stack([sh, sf])), np.stack([oh_plus, of]), ORDER)
        coeffs = np.concatenate((d1.coeffs, d2.coeffs)).copy()
        coeffs[0, 0] += d1.offset
        coeffs[1, 0] += d2.offset
        xs = PiecewisePolynomial(np.array([t0, th, tf]), coeffs)
        diffs = np.stack([s0 - o0, sh - oh_minus, sh - oh_plus, sf - of])
        size = (float(np.abs(diffs[:, 0]).max()), float(np.abs(diffs[:, 1]).max()))
        return DeformedMotion(pp, xs, np.array([t0, th, tf]), scale), size

    def sample_times(self, t0: float, th: float, tf: float) -> np.ndarray:
        """t0, t0 + dt, ... up to tf (appended if not on the grid); samples within 1e-9 s of
        t_hit or t_final are put exactly there."""
        n = int(math.floor((tf - t0) / self.dt + 1e-9))
        t = t0 + np.arange(n + 1) * self.dt
        for b in (th, tf):
            j = np.flatnonzero(np.abs(t - b) < 1e-9)
            t[j] = b
        if tf - t[-1] > 1e-9:
            t = np.r_[t, tf]
        return t

    def _samples(self, motion: DeformedMotion) -> tuple[TaskTrajectorySamples, JointTrajectorySamples]:
        t0, th, tf = motion.times
        t = self.sample_times(t0, th, tf)
        x, xd, xdd = motion.derivatives(t, range(3))
        q = om.inverse_kinematics(self.params, x)
        cols = lambda a: (a[:, 0], a[:, 1], a[:, 2])  # noqa: E731
        with np.errstate(all="ignore"):
            qd, qdd = om.task_to_joint(self.params.link_lengths, cols(q), cols(xd), cols(xdd))
            qd, qdd = _stack(qd, -1), _stack(qdd, -1)
            tau = self.dyn.inverse_dynamics(q, qd, qdd)
        return TaskTrajectorySamples(t, x, xd, xdd), JointTrajectorySamples(t, q, qd, qdd, tau, self.dt)

    def _try(
        self, m: _Motion, inp: PlanningInput, verdict: CandidateVerdict, elapsed, budget, return_scale: float = 1.0
    ):
        """Deform and check one motion; returns the certified pieces or None (verdict filled)."""
        pp, ob, scale = self._retime(m, inp, return_scale)
        verdict.time_scale = scale
        lo, hi = self.time_scale_range
        th, tf = float(inp.t_hit), float(pp.breakpoints[-1])
        for phase, s, (t0, t1) in zip((1, 2), scale, ((inp.t_motion_start, th), (th, tf))):
            if not lo <= s <= hi:
                verdict.verdict = "infeasible"
                verdict.reasons.append(
                    Reason(
                        "timing",
                        f"phase {phase} would be re-timed by s = {s:.3f} (stored / requested duration), "
                        f"outside [{lo}, {hi}]",
                        motion_id=m.name,
                        t_start=t0,
                        t_end=t1,
                        value=s,
                        limit=hi if s > hi else lo,
                    )
                )
                return None
        motion, size = self._deform(m, inp, pp, scale)
        verdict.deformation_size = size
        extra = []
        if inp.hit_contact is not None:
            c = inp.hit_contact
            extra.append(np.clip([th - c.before, th + c.after], motion.times[0], motion.times[-1]))
        if self.initial_intervals > 0:
            extra.append(equitemporal_grid(motion.times[0], motion.times[-1], self.initial_intervals))
        grid0 = superimposed_grid(pp.breakpoints, motion.times, *extra)
        # necessary check on the 1 ms samples (and the samples of the result)
        task, joints = self._samples(motion)
        sampled = self._sample_violations(m.name, joints, grid0)
        if sampled:
            verdict.verdict = "infeasible"
            verdict.n_intervals = grid0.n_intervals
            verdict.reasons.extend(sampled)
            return None
        # certificate with adaptive refinement, from the warm-start grid re-timed
        u = m.grid_hint
        t0, th, tf = motion.times
        ts = inp.t_motion_start
        hint = np.where(u <= 1.0, ts + u * (th - ts), th + (u - 1.0) * (tf - th))
        hint = hint[(hint > t0) & (hint < tf)]
        loop_error = self._loop_error(joints, th, inp.loop_state)
        ok, kin, tb = self._certify(m, inp, motion, ob, extra, hint, verdict, elapsed, budget, loop_error=loop_error)
        return (motion, task, joints, kin, tb, loop_error) if ok else None

    def _certify(
        self,
        m,
        inp,
        motion,
        ob,
        extra,
        refine,
        verdict,
        elapsed,
        budget,
        tau_limit=None,
        max_intervals=None,
        loop_error: LoopError | None = None,
    ):
        """Kinematic and torque bounds, splitting failing intervals (module docstring), the
        torque bounds against ``tau_limit`` (default tau_nom). Returns (certified, last
        KinematicBounds, last TorqueBounds); fills the verdict."""
        kin = tb = None
        max_intervals = self.max_intervals if max_intervals is None else max_intervals
        for level in range(self.max_refinements + 1):
            if elapsed() >= budget:
                verdict.verdict = "not checked"
                verdict.reasons.append(
                    Reason(
                        "compute_budget",
                        f"compute budget of {budget * 1e3:.3f} ms spent while certifying "
                        f"(refinement level {level}, {verdict.n_intervals} intervals)",
                        motion_id=m.name,
                        value=elapsed(),
                        limit=budget,
                    )
                )
                return False, kin, tb
            # the precomputed eq. 19 bounds hold for whole original intervals; on a finer grid
            # the original pieces are restricted to the sub-intervals
            mode = "precomputed" if level == 0 and refine.size == 0 else "restrict"
            kin = kinematic_bounds(self.arm, ob, motion.spline, extra_grids=(*extra, refine), original_mode=mode)
            tb = self._torque_bounds(kin, inp, loop_error)
            bad, reasons = self._bound_violations(m.name, kin, tb, tau_limit)
            verdict.n_intervals, verdict.refinements = kin.grid.n_intervals, level
            if not bad.any():
                return True, kin, tb
            t = kin.grid.times
            idx = np.flatnonzero(bad)
            hopeless = not tb.certified and level >= 1  # finer intervals did not rescue the certificate
            if level == self.max_refinements or hopeless or t.size - 1 + idx.size * (self.split - 1) > max_intervals:
                why = (
                    f"after {level} refinement(s)"
                    if level == self.max_refinements or hopeless
                    else f"refining further would exceed {max_intervals} intervals"
                )
                for r in reasons:
                    r.message += f" (bound, {why}; the 1 ms samples are within the limits)"
                verdict.verdict = "infeasible"
                verdict.reasons.extend(reasons)
                return False, kin, tb
            pts = t[idx, None] + (t[idx + 1] - t[idx])[:, None] * (np.arange(1, self.split) / self.split)[None, :]
            refine = np.union1d(refine, pts.ravel())
        return False, kin, tb  # pragma: no cover

    def _loop_error(self, joints: JointTrajectorySamples, t_hit: float, initial=None) -> LoopError | None:
        """The sampled loop's own error along the 1 ms samples (None: not modelled)."""
        if self.sampled_loop is None:
            return None
        e0, ed0, qdd_before = (None, None, None) if initial is None else initial
        return sampled_loop_error(
            joints.t,
            joints.q,
            joints.qd,
            joints.qdd,
            self.gains,
            self.dyn,
            self.sampled_loop,
            t_hit=t_hit,
            initial=None if initial is None else (e0, ed0),
            qdd_before=qdd_before,
        )

    def _torque_bounds(
        self, kin: KinematicBounds, inp: PlanningInput, loop_error: LoopError | None = None
    ) -> TorqueBounds:
        dist = inp.disturbance
        c = inp.hit_contact
        if c is not None:
            if dist.contact is not None:
                raise ValueError("give the contact either as disturbance.contact or as hit_contact, not both")
            center, radius = contact_torque_from_force(kin, self.arm.l, c.force_lo, c.force_hi, c.angle_margin)
            th = float(inp.t_hit)
            dist = Disturbance(
                dist.tau_dist,
                ContactDisturbance(th - c.before, th + c.after, center, radius),
                dist.delta_m,
                dist.initial_error,
            )
        loop = None if loop_error is None else loop_error.on_grid(kin.grid.times)
        return TORQUE_BOUND_METHODS[inp.bound_method](kin, self.dyn, self.gains, dist, loop=loop)

    # ------------------------------------------------------------------ violations
    def _sample_violations(self, name: str, js: JointTrajectorySamples, grid) -> list[Reason]:
        out = []
        t = js.t

        def add(bound, excess_tj, value_tj, limit_tj, unit, what):
            """One reason per joint with excess > 0: at the sample of the largest excess."""
            for j in range(3):
                ii = np.flatnonzero(excess_tj[:, j] > 0)
                if not ii.size:
                    continue
                w = ii[np.argmax(excess_tj[ii, j])]
                k = int(grid.interval_of(t[w]))
                out.append(
                    Reason(
                        bound,
                        f"{what} of joint {j + 1} = {value_tj[w, j]:.3f} {unit} beyond "
                        f"{limit_tj[w, j]:.3f} at t = {t[w]:.3f} s (sampled; violated on "
                        f"[{t[ii[0]]:.3f}, {t[ii[-1]]:.3f}] s, interval {k})",
                        motion_id=name,
                        interval=k,
                        t_start=float(grid.times[k]),
                        t_end=float(grid.times[k + 1]),
                        joint=j + 1,
                        value=float(value_tj[w, j]),
                        limit=float(limit_tj[w, j]),
                        sampled=True,
                    )
                )

        bad_reach = ~np.all(np.isfinite(js.q), axis=1) | ~np.all(np.isfinite(js.tau), axis=1)
        if bad_reach.any():
            ii = np.flatnonzero(bad_reach)
            k = int(grid.interval_of(t[ii[0]]))
            out.append(
                Reason(
                    "reach",
                    f"the deformed motion leaves the workspace of the elbow branch (or is "
                    f"singular) on [{t[ii[0]]:.3f}, {t[ii[-1]]:.3f}] s (sampled; first in interval {k})",
                    motion_id=name,
                    interval=k,
                    t_start=float(grid.times[k]),
                    t_end=float(grid.times[k + 1]),
                    sampled=True,
                )
            )
            return out
        pos = self.limits.position
        q = js.q
        up, down = q - pos[:, 1], pos[:, 0] - q
        add("joint_position", np.maximum(up, down), q, np.where(up >= down, pos[:, 1], pos[:, 0]), "rad", "angle")
        for bound, v, lim, unit in (
            ("joint_velocity", js.qd, self.limits.velocity, "rad/s"),
            ("joint_acceleration", js.qdd, self.limits.acceleration, "rad/s^2"),
        ):
            if lim is not None:
                a = np.abs(v)
                add(bound, a - lim, a, np.broadcast_to(lim, a.shape), unit, "|" + bound.split("_")[1] + "|")
        a = np.abs(js.tau)
        add("torque", a - self.tau_nom, a, np.full(a.shape, self.tau_nom), "Nm", "|tau|")
        return out

    def _bound_violations(
        self, name: str, kin: KinematicBounds, tb: TorqueBounds, tau_limit: float | None = None
    ) -> tuple[np.ndarray, list]:
        """Per interval: does any bound exceed its limit (torque: ``tau_limit``, default
        tau_nom); reasons: the worst interval per bound and joint."""
        tau_lim = self.tau_nom if tau_limit is None else float(tau_limit)
        k = kin.grid.n_intervals
        times = kin.grid.times
        reasons = []
        valid = kin.valid
        bad = ~valid

        def worst(bound, mask_kj, excess_kj, value_kj, limit, unit, what):
            limit_kj = np.broadcast_to(limit, mask_kj.shape)
            for j in range(3):
                mk = mask_kj[:, j]
                if not mk.any():
                    continue
                ii = np.flatnonzero(mk)
                w = int(ii[np.argmax(excess_kj[ii, j])])
                reasons.append(
                    Reason(
                        bound,
                        f"{what} bound of joint {j + 1} = {value_kj[w, j]:.3f} {unit} > "
                        f"{limit_kj[w, j]:.3f} on interval {w} [{times[w]:.4f}, {times[w + 1]:.4f}] s "
                        f"({ii.size} of {k} intervals)",
                        motion_id=name,
                        interval=w,
                        t_start=float(times[w]),
                        t_end=float(times[w + 1]),
                        joint=j + 1,
                        value=float(value_kj[w, j]),
                        limit=float(limit_kj[w, j]),
                    )
                )

        if not valid.all():
            ii = np.flatnonzero(~valid)
            reasons.append(
                Reason(
                    "reach",
                    f"interval inverse kinematics / J^-1 undefined (out of reach or "
                    f"singular) on {ii.size} of {k} intervals, first {ii[0]} "
                    f"[{times[ii[0]]:.4f}, {times[ii[0] + 1]:.4f}] s",
                    motion_id=name,
                    interval=int(ii[0]),
                    t_start=float(times[ii[0]]),
                    t_end=float(times[ii[0] + 1]),
                )
            )
        with np.errstate(invalid="ignore"):
            pos = self.limits.position
            q = kin.q
            up, down = q.hi - pos[:, 1], pos[:, 0] - q.lo
            m = ((up > 0) | (down > 0)) & valid[:, None]
            worst(
                "joint_position",
                m,
                np.maximum(up, down),
                np.where(up >= down, q.hi, q.lo),
                np.where(up >= down, pos[:, 1], pos[:, 0]),
                "rad",
                "angle",
            )
            bad |= m.any(axis=1)
            for bound, iv, lim, unit in (
                ("joint_velocity", kin.qd, self.limits.velocity, "rad/s"),
                ("joint_acceleration", kin.qdd, self.limits.acceleration, "rad/s^2"),
            ):
                if lim is None:
                    continue
                mag = iv.mag
                m = (mag > lim) & valid[:, None]
                worst(bound, m, mag - lim, mag, lim, unit, "|" + bound.split("_")[1] + "|")
                bad |= m.any(axis=1)
            if not tb.certified:
                reasons.append(
                    Reason(
                        "tracking_certificate",
                        "the tracking-error bounds could not be certified "
                        "(disturbance too large for the gains / mass-matrix enclosure)",
                        motion_id=name,
                    )
                )
                bad |= True
            else:
                mag = tb.tau_abs_max
                lim = np.full(3, tau_lim)
                m = ~tb.feasible(tau_lim) & valid[:, None]
                worst("torque", m, mag - lim, mag, lim, "Nm", f"|tau| ({tb.method})")
                bad |= m.any(axis=1)
        return bad, reasons

    def _fill(self, result: PlanningResult, m: _Motion, outcome) -> None:
        motion, task, joints, kin, tb, result.loop_error = outcome
        result.feasible, result.verdict = True, EXECUTE
        result.motion_id, result.motion_index = m.name, m.index
        result.trajectory, result.task, result.motion = joints, task, motion
        result.kinematics, result.bounds = kin, tb
        result.margins = tb.margin(self.tau_nom)
        result.min_margin = result.margins.min(axis=0)
        result.reasons = []


__all__ = [
    "Algorithm1",
    "CandidateVerdict",
    "ContactDisturbance",
    "DeformedMotion",
    "Disturbance",
    "HitContact",
    "JointLimits",
    "JointTrajectorySamples",
    "PDGains",
    "PlanningInput",
    "PlanningResult",
    "Reason",
    "ReturnToRest",
    "SelectionWeights",
    "TaskState",
    "TaskTrajectorySamples",
]

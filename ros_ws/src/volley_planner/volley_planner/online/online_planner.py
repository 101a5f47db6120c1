"""The online layer of the deformation planner (issue #6): Algorithm 1 driven by hit requests.

Pure python/numpy (no rclpy); ``deformation_planner_node`` only turns messages and
parameters into calls of :class:`OnlinePlanner`:

    online = OnlinePlanner(Algorithm1(MotionDatabase.load(), load_cell()), "left", OnlineConfig())
    decision = online.decide(request, now=sim_time)          # Algorithm 1 (or stop / ignored)
    if decision.verdict == EXECUTE:
        msg = build_message(decision.trajectory)              # the node's part
        decision = online.commit(decision, latest_sim_time)   # late check, then the plan is active
    publish(decision.feasibility_values())                    # /<robot>/feasibility

What it does per request (Fig. 4 and Algorithm 1 of the paper, Sec. II-B / IV-B / V-B):

- *Time*: the request is planned at sim time ``now``; the new motion takes over at
  ``t_start >= now + compute_budget`` (Δt_comp, Fig. 4: the robot keeps following its current
  plan while Algorithm 1 runs). ``t_start`` is put on the 1 ms sample grid that ends exactly at
  ``t_hit`` (t_start = t_hit - k dt), so the certified samples contain the hit instant. Algorithm
  1's budget is measured on the clock that matters, the sim's: given a ``sim_clock`` (the node's
  latest /clock, also while it computes) and ``budget_clock='sim'``, it may compute until
  ``compute_budget - min_start_lead - publish_reserve`` sim seconds have passed since ``now``
  (in lockstep on a loaded machine sim time runs at 0.2-0.4x of the wall clock, and the arm
  moves only as fast as sim time; a stalled sim is covered by counting at least
  ``min_real_time_factor`` sim s per wall s). Without a sim clock (or ``budget_clock='wall'``)
  it gets the wall-clock budget ``compute_budget / max_real_time_factor - publish_reserve``:
  sim time runs at most ``max_real_time_factor`` times as fast as the wall clock, and the
  message still has to be built and sent. A motion that starts later than ``now +
  compute_budget`` (a swing from rest waits at rest until ``max_swing_duration`` before the
  hit) may use the time until its start, up to ``max_compute_budget`` (Fig. 4: what counts
  is that the plan is out before its start). Either way :meth:`OnlinePlanner.commit` checks
  the start against the latest sim time before anything is published ('late').
- *Start state*: the desired state of the current plan at ``t_start``
  (:meth:`DeformedMotion.state`), or rest when idle; re-deformation mid-motion keeps the
  current swing's ``motion_start_time`` while the hit is still ahead, so the same part of
  the same original motion is deformed again (algorithm1's module docstring).
- *Inherited tracking error*: the certificate (torque_bounds) assumes the motion starts with
  zero tracking error unless it is given a bound of it. A swing from rest does, but a
  re-deformation takes over from an arm that is following the current plan with some error:
  the 1 kHz zero-order-hold loop is outside the continuous-time error dynamics of Sec. IV-C,
  and in a 30 s ``rally`` the arm was 0.2-2 mrad and 2-30 mrad/s off its reference at the
  start of most re-deformations. The controller's PD answer to that error (its
  ``M (-K_p e - K_v ė)``) was up to 0.47 Nm at a plan's first command, beyond the bound of a
  plan certified with 0.006 Nm of margin (a CI run: 0.36 Nm outside). Given the measured error
  (:class:`TrackingError`, the controller's ``tracking_error`` at time t), the plan is
  certified from ``(|e(t_start)|, |ė(t_start)|) <=`` :func:`initial_error_bound` (the free
  response of the critically damped error dynamics from t on, its maximum over all later
  times: the bound does not rely on how far ahead t_start is). Measurements older than
  ``tracking_error_max_age`` (or none) are not used: then, as before, zero is assumed.
- *Selection, deformation, certificate*: :meth:`Algorithm1.plan` (eq. 41, Sec. III, Sec. IV).
- *Stop*: stale requests (hit time not beyond now + Δt_comp), infeasible plans and plans
  whose start time passed while computing ("late") are never published; the current plan
  (certified earlier) goes on; the verdict says why.
- *Next hit* (juggling: two pucks, one robot): a request for another puck (``HitRequest.puck``,
  from the topic it came on) whose hit is after the active plan's, or one for the same puck
  more than ``same_hit_window`` after it, while that hit is still ahead, is a different hit. It must not re-deform the running swing away from the first puck: it is
  queued (verdict 'queued', the newest one kept) and planned by :meth:`pending_due` once the
  active hit is ``hit_done_after`` past -- from rest after the active motion ends if that
  leaves a swing of ``min_swing_from_rest``, else re-deformed from the returning arm, once
  the hit is at most ``max_swing_duration`` + Δt_comp ahead (it waits queued until then).
  Another puck's request whose hit comes *before* the active one takes the swing over (its
  hit is first); the displaced request is queued and planned after it in the same way.
- *The controller's answer* (:meth:`OnlinePlanner.controller_answered`, from
  ``/<robot>/trajectory_status``): the controller may still refuse a published trajectory (it
  arrived after its start, or it does not continue the reference it follows). It then keeps
  its motion, so the plan before the refused one is the active plan again, and the next
  request is deformed from the state the arm is really in.
- *Waiting for that answer*: a request that would be planned while the active plan has no
  answer yet is held (verdict 'queued', kind 'held', the newest one kept) until the answer
  comes or ``answer_timeout`` of sim time has passed since the plan was published; then
  :meth:`pending_due` gives it back. Deformed from an unanswered plan, a plan is a bet on its
  acceptance: in a loaded CI run the controller refused a plan that reached it 46 ms after its
  start, and then three more the planner had deformed from it before the refusal came back
  (jumps of 0.0129 rad, 0.33 and 0.69 rad/s from the reference the arm followed). The answer
  normally comes 1-2 ms of sim time after publication (a 15 s ``juggle`` bag, 127 plans), so
  the hold is short and rare: in a 30 s ``juggle`` test 2 of 224 requests were held, until
  the controller's answer 2-12 ms of wall time later (the node takes the answers already
  waiting in its queue before it plans). It applies only once the
  controller has answered a plan: a controller that never answers (or a replay with a probe
  instead of one) is not waited for.
- *No replanning storm*: a request that differs from the active plan's request (or from the
  last request stopped for a reason that time cannot cure) by less than the
  :class:`ReplanThresholds` is ignored.

The trajectory message carries a point every ``point_period`` of the certified 1 ms samples
plus the sample before the hit, the hit and the final sample; the controller interpolates
quintic Hermite segments through q, q̇, q̈ (exact at the points). The interpolation error
against the certified 1 ms samples is measured by the unit tests and
``bench/planner_latency.py``.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from volley_common.feasibility import CertifiedBounds, FeasibilityRecord, StopKind, Verdict, encode
from volley_common.hit_request import HitRequest
from volley_description.kinematics import wrap_angle

from volley_planner.algorithm1.algorithm1 import (
    DT,
    EXECUTE,
    STOP,
    Algorithm1,
    Disturbance,
    HitContact,
    PlanningInput,
    PlanningResult,
    ReturnToRest,
    TaskState,
)
from volley_planner.bounds.sampled_loop import point_indices
from volley_planner.bounds.torque_bounds import TORQUE_BOUND_METHODS

IGNORED = "ignored"
QUEUED = "queued"
HELD = "held"  # kind of a 'queued' verdict: waits for the controller's answer
FEASIBILITY_KEYS = (
    "plan_id",
    "verdict",
    "motion_id",
    "return_scale",
    "bound_method",
    "compute_time_ms",
    "t_request",
    "t_start",
    "t_hit",
    "t_final",
    "min_margin",
    "reasons",
    "stop_kind",
    "initial_error",
    "bounds",
)


@dataclass(frozen=True)
class TrackingError:
    """The controller's tracking error ``e = q - q_d``, ``ed = q̇ - q̇_d`` (rad, rad/s, joint
    order) at sim time ``t`` (s): its ``tracking_error`` topic."""

    t: float
    e: np.ndarray
    ed: np.ndarray


def initial_error_bound(e, ed, omega) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of ``|e|`` and ``|ė|`` at any time after a measured error ``(e, ed)`` under the
    error dynamics ``ë + 2 ω ė + ω² e = 0`` (CT + PD with an exact model, K_v = 2 sqrt(K_p),
    Sec. IV-C; ``omega`` = sqrt(K_p) per joint). The free response is
    ``e(t) = e^{-ωt} (e_0 (1 + ωt) + ė_0 t)``, ``ė(t) = e^{-ωt} (ė_0 (1 - ωt) - ω² e_0 t)``, and
    with ``(1 + ωt) e^{-ωt} <= 1``, ``t e^{-ωt} <= 1 / (e ω)``, ``|1 - ωt| e^{-ωt} <= 1``:
    ``|e(t)| <= |e_0| + |ė_0| / (e ω)``, ``|ė(t)| <= |ė_0| + ω |e_0| / e``."""
    e, ed, w = np.abs(np.asarray(e, float)), np.abs(np.asarray(ed, float)), np.asarray(omega, float)
    return e + ed / (math.e * w), ed + w * e / math.e


@dataclass(frozen=True)
class ReplanThresholds:
    """A request closer than all of these to the active plan's request is ignored:
    ``position`` (m, |Δ(x, y)|), ``angle`` (rad, |Δφ|), ``velocity`` (m/s, |Δ(ẋ, ẏ)|),
    ``angular_velocity`` (rad/s, |Δω|), ``time`` (s, |Δt_h|)."""

    position: float = 0.002
    angle: float = 0.01
    velocity: float = 0.02
    angular_velocity: float = 0.1
    time: float = 0.002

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
    ``point_period``: spacing of the trajectory points (s, a multiple of 1 ms);
    ``bound_method``, ``disturbance``, ``max_candidates``: passed to Algorithm 1;
    ``same_hit_window``, ``hit_done_after``, ``min_swing_from_rest``: chaining hits (module
    docstring, *Next hit*); ``return_duration_scales``: the returns Algorithm 1 tries in turn,
    as factors of each motion's own (``ReturnToRest.duration_scales``; (1,): the paper's)."""

    compute_budget: float = 0.02
    bound_method: str = "mixed"
    disturbance: Disturbance = Disturbance()
    max_candidates: int | None = None
    point_period: float = 0.005
    max_real_time_factor: float = 1.0
    publish_reserve: float = 0.002
    budget_clock: str = "sim"
    min_real_time_factor: float = 0.05
    max_compute_budget: float = 0.0  # sim s: a later start leaves this much compute time at most
    min_start_lead: float = 0.0005
    thresholds: ReplanThresholds = ReplanThresholds()
    max_swing_duration: float = 0.45
    contact_force: float = 0.0  # N: peak puck force on the paddle (0: no contact term)
    contact_friction: float = 0.3  # friction coefficient of the paddle face
    contact_offset: float = 0.03  # m: contact point off the paddle centre along its axis
    contact_before: float = 0.005  # s of the contact window before t_hit
    contact_after: float = 0.02  # s after t_hit (the soft contact lasts ~15 ms)
    same_hit_window: float = 0.15  # s: a request this close to the active hit time updates that hit
    hit_done_after: float = 0.03  # s after the active hit before a queued next hit is planned
    min_swing_from_rest: float = 0.3  # s: shortest swing from rest after the active motion ends
    inherit_tracking_error: bool = True  # certify from the measured tracking error (module docstring)
    tracking_error_max_age: float = 0.05  # s of sim time: an older measurement is not used
    answer_timeout: float = 0.1  # s of sim time a request waits for the controller's answer (0: off)
    return_duration_scales: tuple = (1.0,)  # phase 2 / the motion's own return, tried in turn

    def __post_init__(self):
        if self.bound_method not in TORQUE_BOUND_METHODS:
            raise ValueError(f"bound_method must be one of {sorted(TORQUE_BOUND_METHODS)}, got {self.bound_method!r}")
        if not self.compute_budget > 0:
            raise ValueError(f"compute_budget must be > 0, got {self.compute_budget}")
        if not self.max_real_time_factor > 0:
            raise ValueError(f"max_real_time_factor must be > 0, got {self.max_real_time_factor}")
        if not 0 <= self.publish_reserve < self.compute_budget / self.max_real_time_factor:
            raise ValueError(
                f"publish_reserve must be in [0, compute_budget / max_real_time_factor), got {self.publish_reserve}"
            )
        if self.budget_clock not in ("sim", "wall"):
            raise ValueError(f"budget_clock must be 'sim' or 'wall', got {self.budget_clock!r}")
        if not self.max_compute_budget >= 0:
            raise ValueError(f"max_compute_budget must be >= 0, got {self.max_compute_budget}")
        if not self.min_real_time_factor > 0:
            raise ValueError(f"min_real_time_factor must be > 0, got {self.min_real_time_factor}")
        if not self.sim_budget > 0:
            raise ValueError(f"compute_budget - min_start_lead - publish_reserve must be > 0, got {self.sim_budget}")
        if not self.max_swing_duration > 0:
            raise ValueError(f"max_swing_duration must be > 0, got {self.max_swing_duration}")
        if not 0 <= self.hit_done_after < self.same_hit_window:
            raise ValueError(
                f"need 0 <= hit_done_after < same_hit_window, got {self.hit_done_after} and {self.same_hit_window}"
            )
        if not self.answer_timeout >= 0:
            raise ValueError(f"answer_timeout must be >= 0, got {self.answer_timeout}")
        # validated (and made a tuple of floats) by the ReturnToRest it becomes
        object.__setattr__(
            self, "return_duration_scales", ReturnToRest(duration_scales=self.return_duration_scales).duration_scales
        )
        if not self.point_period >= DT - 1e-12:
            raise ValueError(f"point_period must be >= {DT} s, got {self.point_period}")
        if not self.tracking_error_max_age > 0:
            raise ValueError(f"tracking_error_max_age must be > 0, got {self.tracking_error_max_age}")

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


@dataclass
class TrajectoryArrays:
    """The points of a ``trajectory_msgs/JointTrajectory``: ``start_ns`` (header.stamp, sim
    time), ``times_from_start_ns (N,)``, ``positions, velocities, accelerations (N, 3)``;
    ``indices``: which certified 1 ms samples they are."""

    start_ns: int
    times_from_start_ns: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    indices: np.ndarray

    @property
    def times(self) -> np.ndarray:
        """Absolute sim times of the points (s)."""
        return (self.start_ns + self.times_from_start_ns) * 1e-9


def trajectory_arrays(result: PlanningResult, t_hit: float, period: float) -> TrajectoryArrays:
    """The message points of a feasible result (see :func:`point_indices`)."""
    tr = result.trajectory
    idx = point_indices(tr.t, t_hit, period, tr.dt)
    ns = np.round(tr.t[idx] * 1e9).astype(np.int64)
    return TrajectoryArrays(int(ns[0]), ns - ns[0], tr.q[idx], tr.qd[idx], tr.qdd[idx], idx)


@dataclass
class ActivePlan:
    """A published plan: what the controller executes until ``t_final``."""

    plan_id: int
    request: HitRequest
    result: PlanningResult
    t_start: float
    t_hit: float
    t_final: float
    motion_start_time: float
    rest_from: float = -math.inf  # the arm rests from here until the swing (chained plans)


@dataclass
class Decision:
    """The outcome of one hit request. ``verdict``: 'execute' (after :meth:`OnlinePlanner.commit`;
    before it: to be published), 'stop' or 'ignored'. ``reasons``: strings (empty on execute);
    ``result``: Algorithm 1's result (None if it did not run); ``trajectory``: the points to
    publish (execute only); ``compute_time``: wall seconds from receipt to the verdict;
    ``kind``: for counters ('execute', 'infeasible', 'stale', 'late', 'compute_budget', 'ignored')."""

    verdict: str
    kind: str
    request: HitRequest
    plan_id: int | None = None
    bound_method: str = ""
    result: PlanningResult | None = None
    reasons: list = field(default_factory=list)
    t_now: float = math.nan
    t_start: float = math.nan
    t_final: float = math.nan
    motion_start_time: float = math.nan
    rest_from: float = -math.inf
    trajectory: TrajectoryArrays | None = None
    compute_time: float = 0.0
    wall_received: float = 0.0
    committed: bool = False
    displaced: HitRequest | None = None  # another puck's hit this plan takes the swing from
    initial_error: tuple | None = None  # (|e|, |ė|) bounds at t_start the plan was certified from

    @property
    def message(self) -> str:
        """PlanningResult.summary(), prefixed for stops that Algorithm 1 did not decide."""
        if self.result is None:
            return f"stop ({self.kind}): " + "; ".join(self.reasons)
        s = self.result.summary()
        return (
            s
            if self.kind in (EXECUTE, StopKind.INFEASIBLE, StopKind.COMPUTE_BUDGET)
            else f"stop ({self.kind}): {self.reasons[0]}; {s}"
        )

    def feasibility_record(self) -> FeasibilityRecord:
        """This decision as the /<robot>/feasibility contract's record (``bounds`` only on
        execute: the certified commanded-torque enclosure and the |e|, |ė| bounds per interval,
        eq. 30, with the sampled loop's own error where Algorithm 1 models it)."""
        r, ok = self.result, self.verdict == EXECUTE
        rec = FeasibilityRecord(
            str(self.plan_id),
            Verdict(self.verdict),
            None if ok else StopKind(self.kind),
            bound_method=self.bound_method,
            compute_time_ms=self.compute_time * 1e3,
            t_request=self.request.t_request,
            t_start=self.t_start,
            t_hit=self.request.t_hit,
            t_final=self.t_final,
            reasons=[] if ok else list(self.reasons),
            initial_error=None
            if self.initial_error is None
            else {"e": [float(v) for v in self.initial_error[0]], "ed": [float(v) for v in self.initial_error[1]]},
        )
        if ok:
            b = r.bounds
            rec.motion_id, rec.return_scale = r.motion_id or "", r.return_scale
            rec.min_margin = [float(v) for v in r.min_margin]
            rec.bounds = CertifiedBounds(
                b.grid_times, b.tau.lo, b.tau.hi, np.asarray(b.e_total), np.asarray(b.ed_total)
            )
        return rec

    def feasibility_values(self) -> list[tuple[str, str]]:
        """The KeyValues of /<robot>/feasibility (volley_common.feasibility.encode)."""
        return encode(self.feasibility_record())


def hit_contact(phi: float, cfg: OnlineConfig) -> HitContact | None:
    """The puck's push on the paddle around t_hit as an eq. 27 contact (base frame): force
    -f n + g t with 0 <= f <= contact_force along the face normal n = (-sin φ, cos φ) of the
    hitting (+y) face, |g| <= μ f, applied ``contact_offset`` off the centre at most, so
    |M_z| <= offset · f. The box is the bounding box of that friction cone."""
    if cfg.contact_force <= 0:
        return None
    f = cfg.contact_force
    n = np.array([-math.sin(phi), math.cos(phi)])
    t = np.array([-n[1], n[0]])
    corners = np.array([[0.0, 0.0], -f * n + cfg.contact_friction * f * t, -f * n - cfg.contact_friction * f * t])
    m = cfg.contact_offset * f * math.hypot(1.0, cfg.contact_friction)
    return HitContact(
        force_lo=np.array([*corners.min(axis=0), -m]),
        force_hi=np.array([*corners.max(axis=0), m]),
        before=cfg.contact_before,
        after=cfg.contact_after,
    )


class OnlinePlanner:
    """Holds the current plan of one robot and answers hit requests (module docstring).

    ``planner``: an :class:`Algorithm1`; ``robot``: 'left' | 'right' (task space = its base
    frame); ``wall_clock``: seconds (compute time, default ``time.perf_counter``; Algorithm 1
    measures its budget with its own clock)."""

    def __init__(
        self,
        planner: Algorithm1,
        robot: str,
        config: OnlineConfig = OnlineConfig(),
        wall_clock: Callable[[], float] = time.perf_counter,
    ):
        self.planner = planner
        self.robot = robot
        self.config = config
        self.wall = wall_clock
        loop = planner.sampled_loop
        if loop is not None and (loop.point_period is None or abs(loop.point_period - config.point_period) > 1e-12):
            # the loop's error is predicted for the reference the controller interpolates
            raise ValueError(
                f"Algorithm 1's sampled loop assumes points every {loop.point_period} s, the "
                f"trajectories carry one every {config.point_period} s"
            )
        self.rest = TaskState(planner.rest)
        self.active: ActivePlan | None = None
        self.last_stopped: HitRequest | None = None
        self.pending: HitRequest | None = None  # the next hit, while the active one is ahead
        self.held: HitRequest | None = None  # waits for the controller's answer to the active plan
        self.plan_counter = 0
        self.counts = {k: 0 for k in ("requests", EXECUTE, *StopKind, IGNORED, QUEUED, HELD, "refused")}
        # published plans awaiting the controller's answer, in publication order:
        # (start_ns, points, plan, sim time of publication)
        self._unanswered: deque = deque(maxlen=64)
        self._controller_answers = False  # it has answered a plan: the hold applies
        self._replaced: dict[int, ActivePlan | None] = {}  # plan id -> the active plan it replaced
        self._refused: set[int] = set()

    # ------------------------------------------------------------------ state
    def plan_at(self, t: float) -> ActivePlan | None:
        """The published plan that governs sim time ``t`` (None: at rest)."""
        a = self.active
        return a if a is not None and a.t_start <= t <= a.t_final else None

    def desired_state(self, t: float) -> TaskState:
        """The desired task state at ``t``: the active plan's x_d (and derivatives), or rest."""
        a = self.active
        if a is None or t > a.t_final:
            return self.rest
        return a.result.motion.state(max(t, a.t_start))

    def is_next_hit(self, req: HitRequest, now: float) -> bool:
        """``req`` is a later, different hit (another puck, juggling) while the active plan's hit
        is still ahead or in contact: it must not replace that swing. For the same puck a
        request more than ``same_hit_window`` after the active hit; for another puck (the
        request's topic says which) any request after it."""
        a = self._hit_ahead(now)
        if a is None:
            return False
        if req.puck != a.request.puck:
            return req.t_hit > a.t_hit
        return req.t_hit > a.t_hit + self.config.same_hit_window

    def _takes_over(self, req: HitRequest, now: float) -> HitRequest | None:
        """The active hit that ``req``, another puck's earlier hit, takes the swing from (it is
        queued again once ``req``'s plan runs), else None."""
        a = self._hit_ahead(now)
        return a.request if a is not None and req.puck != a.request.puck and req.t_hit <= a.t_hit else None

    def _waits_in_return(self, req: HitRequest, now: float) -> bool:
        """A next hit that comes too soon after the active motion's end for a swing from rest
        (``min_swing_from_rest``) is re-deformed from the returning arm -- but not before
        ``max_swing_duration`` ahead of it: the arm goes on returning meanwhile and is slower
        and nearer rest then, so the deformation at the start is smaller. (Started at once,
        right after the active hit, juggling swings needed 60-77 Nm at their start.)"""
        a, cfg = self.active, self.config
        return (
            a is not None
            and now >= a.t_hit + cfg.hit_done_after
            and now < a.t_final
            and req.t_hit - a.t_final < cfg.min_swing_from_rest
            and now + cfg.compute_budget < req.t_hit - cfg.max_swing_duration
        )

    def _hit_ahead(self, now: float) -> ActivePlan | None:
        """The active plan while its hit is ahead or in contact (until ``hit_done_after`` past it)."""
        a = self.active
        return a if a is not None and now < a.t_hit + self.config.hit_done_after else None

    def awaiting_answer(self, now: float) -> ActivePlan | None:
        """The active plan while the controller has not answered it, for at most
        ``answer_timeout`` of sim time after its publication (module docstring, *Waiting for
        that answer*), else None."""
        a = self.active
        if a is None or not self._controller_answers or not self.config.answer_timeout > 0:
            return None
        for _, _, plan, t_published in self._unanswered:
            if plan is a:
                return a if now - t_published < self.config.answer_timeout else None
        return None

    def pending_due(self, now: float) -> HitRequest | None:
        """The held request once the controller answered (or the wait timed out), else the
        queued next-hit request once the active hit is over and it need not wait for the
        returning arm (:meth:`_waits_in_return`); then no longer held or queued."""
        if self.held is not None and self.awaiting_answer(now) is None:
            req, self.held = self.held, None
            return req
        if self.pending is None or self.is_next_hit(self.pending, now) or self._waits_in_return(self.pending, now):
            return None
        req, self.pending = self.pending, None
        return req

    # ------------------------------------------------------------------ one request
    def decide(
        self,
        req: HitRequest,
        now: float,
        wall_received: float | None = None,
        sim_clock: Callable[[], float] | None = None,
        tracking_error: TrackingError | None = None,
    ) -> Decision:
        """Algorithm 1 for ``req`` at sim time ``now``. An 'execute' decision is not active
        until :meth:`commit`. ``sim_clock``: ``() -> latest sim time`` (s), read while
        Algorithm 1 runs to measure its budget in sim seconds (module docstring, *Time*).
        ``tracking_error``: the controller's latest measured error (module docstring,
        *Inherited tracking error*)."""
        w0 = self.wall() if wall_received is None else wall_received
        cfg = self.config
        self.counts["requests"] += 1
        if self.is_next_hit(req, now):
            # Juggling: two pucks, one robot. The swing to the active hit goes on; the newest
            # request for the next hit waits and is planned when the active hit is over
            # (pending_due), from wherever the arm then is.
            self.pending = req
            return self._count(
                Decision(
                    QUEUED,
                    QUEUED,
                    req,
                    reasons=[f"next hit at {req.t_hit:.3f} s waits for the active hit at {self.active.t_hit:.3f} s"],
                    t_now=now,
                    wall_received=w0,
                )
            )
        if self._waits_in_return(req, now):
            self.pending = req
            return self._count(
                Decision(
                    QUEUED,
                    QUEUED,
                    req,
                    reasons=[
                        f"next hit at {req.t_hit:.3f} s waits for the returning arm until {cfg.max_swing_duration:.2f} s "
                        "before it"
                    ],
                    t_now=now,
                    wall_received=w0,
                )
            )
        a = self.active if self.active is not None and now <= self.active.t_final else None
        if a is not None and cfg.thresholds.same(req, a.request):
            return self._count(
                Decision(
                    IGNORED,
                    IGNORED,
                    req,
                    reasons=[f"request within the replan thresholds of active plan {a.plan_id}"],
                    t_now=now,
                    wall_received=w0,
                )
            )
        if self.last_stopped is not None and cfg.thresholds.same(req, self.last_stopped):
            return self._count(
                Decision(
                    IGNORED,
                    IGNORED,
                    req,
                    reasons=["request within the replan thresholds of the last stopped request"],
                    t_now=now,
                    wall_received=w0,
                )
            )
        waiting = self.awaiting_answer(now)
        if waiting is not None:
            self.held = req
            return self._count(
                Decision(
                    QUEUED,
                    HELD,
                    req,
                    reasons=[f"waits for the controller's answer to plan {waiting.plan_id}"],
                    t_now=now,
                    wall_received=w0,
                )
            )
        if self.held is not None and self.held.puck == req.puck:
            self.held = None  # this newer request for the same puck replaces it
        self.plan_counter += 1
        d = Decision(
            STOP,
            StopKind.STALE,
            req,
            plan_id=self.plan_counter,
            bound_method=cfg.bound_method,
            t_now=now,
            wall_received=w0,
            displaced=self._takes_over(req, now),
        )
        earliest = now + cfg.compute_budget
        if not req.t_hit > earliest:
            d.reasons.append(
                f"stale: hit time {req.t_hit:.4f} s is not after now {now:.4f} s + compute budget "
                f"{cfg.compute_budget * 1e3:.1f} ms"
            )
            return self._finish(d)
        dt = self.planner.dt
        k = math.floor((req.t_hit - earliest) / dt + 1e-9)  # t_start >= earliest
        at_rest_until, rest_from = math.inf, -math.inf
        if a is not None and req.t_hit - math.ceil((req.t_hit - a.motion_start_time) / dt - 1e-9) * dt >= earliest:
            # The current swing has not started by the earliest start on the grid: the arm
            # rests until its start, so the new motion may replace it from rest -- starting
            # no later than that start, and no earlier than the arm is at rest (a plan
            # chained after another starts when that one has ended).
            at_rest_until, rest_from, a = a.motion_start_time, a.rest_from, None
        elif a is not None and a.t_hit < earliest and req.t_hit - a.t_final >= cfg.min_swing_from_rest:
            # The active hit is over and the arm is back at rest early enough for a swing of
            # at least min_swing_from_rest: a motion from rest after the active one ends
            # (chaining hits, juggling). Otherwise it re-deforms from the returning arm.
            rest_from, a = a.t_final, None
        from_rest = a is None
        if from_rest:
            # From rest the swing need not start at once: a hit far ahead is served by waiting
            # at rest and swinging for at most max_swing_duration (the stored motions' phase 1
            # lasts 0.375-0.44 s; re-timing it onto a much longer phase is outside Algorithm 1's
            # time_scale_range).
            k = min(k, int(round(cfg.max_swing_duration / dt)))
            if math.isfinite(rest_from):
                k = min(k, math.floor((req.t_hit - rest_from) / dt + 1e-9))
            if math.isfinite(at_rest_until):
                k = max(k, math.ceil((req.t_hit - at_rest_until) / dt - 1e-9))
            d.rest_from = rest_from
        t_start = req.t_hit - k * dt  # on the 1 ms grid that ends at t_hit
        motion_start = a.motion_start_time if a is not None and t_start < a.t_hit else t_start
        d.t_start, d.motion_start_time = t_start, motion_start
        sim_budget, wall_budget = cfg.budgets(t_start - now)
        disturbance = cfg.disturbance
        d.initial_error = self._inherited_error(tracking_error, now)
        if d.initial_error is not None:
            disturbance = replace(disturbance, initial_error=d.initial_error)
        # the sampled loop's error at the start as the plans in force predict it (sampled_loop)
        loop_state = self.predicted_loop_state(t_start) if self.planner.sampled_loop is not None else None
        inp = PlanningInput(
            current_time=now,
            start_time=t_start,
            motion_start_time=motion_start,
            start_state=self.rest if from_rest else self.desired_state(t_start),
            hit_state=TaskState(req.x, req.xd),
            t_hit=req.t_hit,
            return_to_rest=ReturnToRest(duration_scales=cfg.return_duration_scales),
            compute_budget=wall_budget,
            bound_method=cfg.bound_method,
            disturbance=disturbance,
            hit_contact=hit_contact(req.x[2], cfg),
            max_candidates=cfg.max_candidates,
            loop_state=loop_state,
        )
        if sim_clock is not None and cfg.budget_clock == "sim":
            wall, floor = self.wall, cfg.min_real_time_factor
            inp = replace(
                inp, compute_budget=sim_budget, budget_spent=lambda: max(sim_clock() - now, (wall() - w0) * floor)
            )
        res = self.planner.plan(inp)
        d.result = res
        if not res.feasible:
            d.kind = (
                StopKind.COMPUTE_BUDGET
                if any(r.bound == "compute_budget" for r in res.reasons)
                else StopKind.INFEASIBLE
            )
            d.reasons = [str(r) for r in res.reasons] or ["Algorithm 1 found no feasible motion"]
            return self._finish(d)
        d.verdict, d.kind = EXECUTE, EXECUTE
        d.t_final = float(res.motion.times[-1])
        d.trajectory = trajectory_arrays(res, req.t_hit, cfg.point_period)
        return d

    def commit(self, d: Decision, latest_sim_time: float | None = None, controller_listening: bool = True) -> Decision:
        """Just before publishing an 'execute' decision: if its start time is no longer
        ``min_start_lead`` ahead of the latest sim time seen (``latest_sim_time``; without one,
        the bound ``now + wall time since receipt * max_real_time_factor``), it turns into a
        'late' stop; otherwise the plan becomes the active one."""
        if d.verdict != EXECUTE or d.committed:
            return d
        cfg = self.config
        if not controller_listening:
            # Published into the void the motion would not run, yet the planner would deform
            # the next request from it: not a plan then (DDS discovery not done, controller down).
            d.verdict, d.kind, d.trajectory = STOP, StopKind.NO_CONTROLLER, None
            d.reasons = ["no controller subscribed to joint_trajectory: the motion would not be executed"]
            return self._finish(d)
        elapsed = self.wall() - d.wall_received
        sim = d.t_now + elapsed * cfg.max_real_time_factor if latest_sim_time is None else latest_sim_time
        if d.t_start - sim < cfg.min_start_lead:
            d.verdict, d.kind, d.trajectory = STOP, StopKind.LATE, None
            d.reasons = [
                f"late: start time {d.t_start:.4f} s is not {cfg.min_start_lead * 1e3:.1f} ms ahead of the "
                f"sim time {sim:.4f} s after {elapsed * 1e3:.2f} ms of computing (compute budget "
                f"{cfg.compute_budget * 1e3:.1f} ms)"
            ]
            return self._finish(d)
        previous = self.active
        self.active = ActivePlan(
            d.plan_id, d.request, d.result, d.t_start, d.request.t_hit, d.t_final, d.motion_start_time, d.rest_from
        )
        self._unanswered.append(
            (int(d.trajectory.start_ns), int(len(d.trajectory.times_from_start_ns)), self.active, sim)
        )
        self._replaced[d.plan_id] = previous
        if d.displaced is not None:
            # the other puck's hit comes first; the displaced one waits (a queued request was
            # either this puck's, now served, or the displaced one's older one)
            self.pending = d.displaced
        while len(self._replaced) > 64:
            oldest = next(iter(self._replaced))
            del self._replaced[oldest]
            self._refused.discard(oldest)
        self.last_stopped = None
        return self._finish(d)

    def controller_answered(self, start_ns: int, points: int, accepted: bool) -> ActivePlan | None:
        """The controller's answer to a published trajectory (``start_ns``: its stamp, ``points``:
        how many), in publication order. A refused plan that is still the active one gives way
        to the plan it replaced -- the controller kept that motion -- or, if that one was refused
        too, to the one before. Returns the refused plan if it was active (else None); answers
        that match no published plan are ignored (e.g. another planner's)."""
        for i, (s_ns, n, plan, _) in enumerate(self._unanswered):
            if s_ns == int(start_ns) and n == int(points):
                break
        else:
            return None
        self._controller_answers = True
        for _ in range(i + 1):  # answered, or older ones whose answer was lost
            self._unanswered.popleft()
        if accepted:
            return None
        self.counts["refused"] += 1
        self._refused.add(plan.plan_id)
        if self.active is not plan:
            return None
        back = self._replaced.get(plan.plan_id)
        while back is not None and back.plan_id in self._refused:
            back = self._replaced.get(back.plan_id)
        self.active = back
        return plan

    def handle(
        self,
        req: HitRequest,
        now: float,
        latest_sim_time: Callable[[], float] | None = None,
        tracking_error: TrackingError | None = None,
    ) -> Decision:
        """:meth:`decide` then :meth:`commit` (for callers without a message to build)."""
        d = self.decide(req, now, tracking_error=tracking_error)
        return self.commit(d, latest_sim_time() if latest_sim_time else None)

    def _inherited_error(self, m: TrackingError | None, now: float) -> tuple | None:
        """The (|e|, |ė|) bounds a plan starting after ``now`` is certified from: from a
        measurement at most ``tracking_error_max_age`` old (:func:`initial_error_bound`), or
        None (zero assumed) without one, when switched off, or for a negligible error (below
        1 µrad and 10 µrad/s: the certificate's zero-error path is faster)."""
        cfg = self.config
        if m is None or not cfg.inherit_tracking_error or not abs(now - m.t) <= cfg.tracking_error_max_age:
            return None
        e, ed = np.asarray(m.e, float), np.asarray(m.ed, float)
        if e.shape != (3,) or ed.shape != (3,) or not (np.all(np.isfinite(e)) and np.all(np.isfinite(ed))):
            return None
        if self.planner.sampled_loop is not None:
            # what the sampled loop explains is carried by the plan's loop_state; the rest
            # (contacts, model errors) decays freely from the measurement
            predicted = self.predicted_loop_state(m.t)
            e, ed = e - predicted[0], ed - predicted[1]
        if np.abs(e).max() < 1e-6 and np.abs(ed).max() < 1e-5:
            return None
        return initial_error_bound(e, ed, self.planner.gains.omega)

    def _plan_in_force(self, t: float) -> ActivePlan | None:
        """The committed plan the controller follows at sim time ``t`` (a plan replaces the
        one before it from its start), or None."""
        p = self.active
        while p is not None and t < p.t_start - 1e-9:
            p = self._replaced.get(p.plan_id)
        return p

    def predicted_loop_state(self, t: float) -> tuple:
        """``(e, ė, qdd_ref)`` of the sampled loop at ``t`` as the plan in force predicts it
        (:meth:`sampled_loop.LoopError.state_at`: after its end, the free response of the
        hold) and the reference acceleration the controller commands there; at rest
        (no plan in force with a prediction) zero."""
        p = self._plan_in_force(t)
        err = None if p is None or p.result is None else p.result.loop_error
        if err is None:
            return np.zeros(3), np.zeros(3), np.zeros(3)
        return (*err.state_at(t), err.reference_acceleration_at(t))

    # ------------------------------------------------------------------ bookkeeping
    def _count(self, d: Decision) -> Decision:
        d.compute_time = self.wall() - d.wall_received
        d.committed = True
        self.counts[d.kind] += 1
        return d

    def _finish(self, d: Decision) -> Decision:
        if d.verdict == STOP and d.kind in (StopKind.INFEASIBLE, StopKind.STALE):
            self.last_stopped = d.request  # time cannot cure these: do not plan them again
        return self._count(d)


def interpolation_error(samples, arrays: TrajectoryArrays, interpolate) -> dict:
    """Max |error| of the controller's interpolation through ``arrays`` against the certified
    1 ms ``samples`` (JointTrajectorySamples), per joint: q (rad), qd (rad/s), qdd (rad/s^2).
    ``interpolate(times_ns, q, qd, qdd) -> f(t_ns) -> (q, qd, qdd)`` is the controller's."""
    f = interpolate(
        arrays.start_ns + arrays.times_from_start_ns, arrays.positions, arrays.velocities, arrays.accelerations
    )
    ts = np.round(samples.t * 1e9).astype(np.int64)
    got = np.array([np.concatenate(f(int(t))) for t in ts]).reshape(len(ts), 3, 3)
    ref = np.stack([samples.q, samples.qd, samples.qdd], axis=1)
    err = np.abs(got - ref).max(axis=0)
    return {"q": err[0], "qd": err[1], "qdd": err[2], "values": got}


__all__ = [
    "Decision",
    "FEASIBILITY_KEYS",
    "HELD",
    "IGNORED",
    "QUEUED",
    "OnlineConfig",
    "OnlinePlanner",
    "ReplanThresholds",
    "TrackingError",
    "initial_error_bound",
    "TrajectoryArrays",
    "interpolation_error",
    "point_indices",
    "trajectory_arrays",
]

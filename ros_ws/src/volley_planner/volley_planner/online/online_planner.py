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
from dataclasses import replace
from typing import Any, Callable

import numpy as np

from volley_common.feasibility import StopKind
from volley_common.hit_request import HitRequest

from volley_planner.algorithm1.algorithm1 import (
    EXECUTE,
    STOP,
    Algorithm1,
    HitContact,
    PlanningInput,
    ReturnToRest,
    TaskState,
)
from volley_planner.online.config import OnlineConfig
from volley_planner.online.decision import (
    HELD,
    IGNORED,
    QUEUED,
    ActivePlan,
    Decision,
    TrackingError,
    TrajectoryArrays,
    initial_error_bound,
    trajectory_arrays,
)


def contact_box(phi: float, cfg: OnlineConfig) -> HitContact:
    """The contact model of a hit with the paddle at angle ``phi`` (base frame), eq. 27's
    [F_ext]: the puck's push -f n + g t with 0 <= f <= contact_force along the face normal
    n = (-sin φ, cos φ) of the hitting (+y) face, |g| <= μ f (``contact_friction``), applied
    ``contact_offset`` off the centre at most, so |M_z| <= offset · f · sqrt(1 + μ²); the box
    is the bounding box of that friction cone, over the window ``contact_before`` before to
    ``contact_after`` after t_hit."""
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


def hit_contact(phi: float, cfg: OnlineConfig) -> HitContact | None:
    """:func:`contact_box` when the contact goes into the certificate (``certify_contact``
    and a contact_force > 0), else None."""
    if not cfg.certify_contact or cfg.contact_force <= 0:
        return None
    return contact_box(phi, cfg)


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
        if loop is not None and (
            loop.point_period is None or abs(loop.point_period - config.trajectory_point_period) > 1e-12
        ):
            # the loop's error is predicted for the reference the controller interpolates
            raise ValueError(
                f"Algorithm 1's sampled loop assumes points every {loop.point_period} s, the "
                f"trajectories carry one every {config.trajectory_point_period} s"
            )
        # phase 2 is re-timed by s = 1 / scale, which Algorithm 1 allows within time_scale_range
        lo, hi = planner.time_scale_range
        if not all(1.0 / hi <= v <= 1.0 / lo for v in config.return_duration_scales):
            raise ValueError(
                f"return_duration_scales must be factors in [{1.0 / hi:g}, {1.0 / lo:g}] (Algorithm 1's "
                f"time_scale_range), got {list(config.return_duration_scales)}"
            )
        self.rest = TaskState(planner.rest)
        self.active: ActivePlan | None = None
        self.at_rest_from = -math.inf  # the controller's own return to rest ends then
        self.last_stopped: HitRequest | None = None
        self.pending: HitRequest | None = None  # the next hit, while the active one is ahead
        self.held: HitRequest | None = None  # waits for the controller's answer to the active plan
        self.plan_counter = 0
        self.counts = {
            k: 0 for k in ("requests", EXECUTE, *StopKind, IGNORED, QUEUED, HELD, "refused", "dropped_by_controller")
        }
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
        if a is None or not self._controller_answers or not self.config.controller_answer_timeout > 0:
            return None
        for _, _, plan, t_published in self._unanswered:
            if plan is a:
                return a if now - t_published < self.config.controller_answer_timeout else None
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
    def handle(
        self,
        req: HitRequest,
        now: float,
        *,
        wall_received: float | None = None,
        sim_clock: Callable[[], float] | None = None,
        tracking_error: TrackingError | None = None,
        controller_listening: Callable[[], bool] = lambda: True,
        encode: Callable[[TrajectoryArrays], Any] | None = None,
    ) -> Decision:
        """One hit request from receipt to verdict: :meth:`decide`; for an 'execute' decision
        the caller's message is built (``encode(trajectory)``, kept as ``Decision.encoded``)
        before :meth:`commit` checks the start against ``sim_clock()``, so that building it
        counts against the budget. Publish ``encoded`` only while the verdict is 'execute'."""
        d = self.decide(req, now, wall_received, sim_clock, tracking_error)
        if d.verdict == EXECUTE:
            d.encoded = encode(d.trajectory) if encode is not None else None
            d = self.commit(d, sim_clock() if sim_clock is not None else None, controller_listening())
        return d

    def handle_due(self, now: float, **kwargs) -> Decision | None:
        """:meth:`handle` of the held or queued request once it is due (:meth:`pending_due`)."""
        req = self.pending_due(now)
        return None if req is None else self.handle(req, now, **kwargs)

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
        waits = self._queued_or_ignored(req, now, w0)
        if waits is not None:
            return self._count(waits)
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
        if not req.t_hit > now + cfg.compute_budget:
            d.reasons.append(
                f"stale: hit time {req.t_hit:.4f} s is not after now {now:.4f} s + compute budget "
                f"{cfg.compute_budget * 1e3:.1f} ms"
            )
            return self._finish(d)
        deformed = self._start_time(d, now)
        inp = self._planning_input(d, deformed, tracking_error, sim_clock)
        return self._verdict(d, self.planner.plan(inp))

    def _queued_or_ignored(self, req: HitRequest, now: float, w0: float) -> Decision | None:
        """The decision for a request that is not planned now -- a next hit (queued), one
        within the replan thresholds (ignored), one held for the controller's answer -- or
        None when it is to be planned."""
        cfg, a = self.config, self.active

        def decision(verdict: str, kind: str, reason: str) -> Decision:
            return Decision(verdict, kind, req, reasons=[reason], t_now=now, wall_received=w0)

        if self.is_next_hit(req, now):
            # Juggling: the swing to the active hit goes on; the newest request for the next
            # hit waits and is planned when the active hit is over (pending_due).
            self.pending = req
            return decision(
                QUEUED, QUEUED, f"next hit at {req.t_hit:.3f} s waits for the active hit at {a.t_hit:.3f} s"
            )
        if self._waits_in_return(req, now):
            self.pending = req
            return decision(
                QUEUED,
                QUEUED,
                f"next hit at {req.t_hit:.3f} s waits for the returning arm until {cfg.max_swing_duration:.2f} s before it",
            )
        if a is not None and now <= a.t_final and cfg.thresholds.same(req, a.request):
            return decision(IGNORED, IGNORED, f"request within the replan thresholds of active plan {a.plan_id}")
        if self.last_stopped is not None and cfg.thresholds.same(req, self.last_stopped):
            return decision(IGNORED, IGNORED, "request within the replan thresholds of the last stopped request")
        waiting = self.awaiting_answer(now)
        if waiting is not None:
            self.held = req
            return decision(QUEUED, HELD, f"waits for the controller's answer to plan {waiting.plan_id}")
        return None

    def _start_time(self, d: Decision, now: float) -> ActivePlan | None:
        """Sets ``d.t_start`` (on the 1 ms grid that ends at t_hit, at least Δt_comp ahead),
        ``d.motion_start_time`` and ``d.rest_from``; returns the plan the new motion is
        deformed from, None for a motion from rest (module docstring, *Time*, *Next hit*)."""
        cfg, req, dt = self.config, d.request, self.planner.dt
        a = self.active if self.active is not None and now <= self.active.t_final else None
        earliest = now + cfg.compute_budget
        k = math.floor((req.t_hit - earliest) / dt + 1e-9)  # t_start >= earliest
        at_rest_until, rest_from = math.inf, self.at_rest_from
        if a is not None and req.t_hit - math.ceil((req.t_hit - a.motion_start_time) / dt - 1e-9) * dt >= earliest:
            # The current swing has not started by the earliest start on the grid: the arm
            # rests until its start, so the new motion may replace it from rest -- starting
            # no later than that start, and no earlier than the arm is at rest.
            at_rest_until, rest_from, a = a.motion_start_time, a.rest_from, None
        elif a is not None and a.t_hit < earliest and req.t_hit - a.t_final >= cfg.min_swing_from_rest:
            # The active hit is over and the arm is back at rest early enough for a swing of
            # at least min_swing_from_rest: a motion from rest after the active one ends.
            rest_from, a = a.t_final, None
        if a is None:
            # From rest a hit far ahead is served by waiting at rest and swinging for at most
            # max_swing_duration (longer re-timing is outside Algorithm 1's time_scale_range).
            k = min(k, int(round(cfg.max_swing_duration / dt)))
            if math.isfinite(rest_from):
                k = min(k, math.floor((req.t_hit - rest_from) / dt + 1e-9))
            if math.isfinite(at_rest_until):
                k = max(k, math.ceil((req.t_hit - at_rest_until) / dt - 1e-9))
            d.rest_from = rest_from
        d.t_start = req.t_hit - k * dt
        d.motion_start_time = a.motion_start_time if a is not None and d.t_start < a.t_hit else d.t_start
        return a

    def _planning_input(
        self,
        d: Decision,
        deformed: ActivePlan | None,
        tracking_error: TrackingError | None,
        sim_clock: Callable[[], float] | None,
    ) -> PlanningInput:
        """Algorithm 1's input for ``d``: start state, budget on the sim or wall clock, the
        disturbance with the inherited tracking error, the hit contact and the loop state."""
        cfg, req, now, w0 = self.config, d.request, d.t_now, d.wall_received
        sim_budget, wall_budget = cfg.budgets(d.t_start - now)
        disturbance = cfg.disturbance
        d.initial_error = self._inherited_error(tracking_error, now)
        if d.initial_error is not None:
            disturbance = replace(disturbance, initial_error=d.initial_error)
        # the sampled loop's error at the start as the plans in force predict it (sampled_loop)
        loop_state = self.predicted_loop_state(d.t_start) if self.planner.sampled_loop is not None else None
        inp = PlanningInput(
            current_time=now,
            start_time=d.t_start,
            motion_start_time=d.motion_start_time,
            start_state=self.rest if deformed is None else self.desired_state(d.t_start),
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
        return inp

    def _verdict(self, d: Decision, res) -> Decision:
        """``d`` with Algorithm 1's result: a stop (infeasible or over budget) or 'execute'."""
        d.result = res
        if not res.feasible:
            over = any(r.bound == "compute_budget" for r in res.reasons)
            d.kind = StopKind.COMPUTE_BUDGET if over else StopKind.INFEASIBLE
            d.reasons = [str(r) for r in res.reasons] or ["Algorithm 1 found no feasible motion"]
            return self._finish(d)
        d.verdict, d.kind = EXECUTE, EXECUTE
        d.t_final = float(res.motion.times[-1])
        d.trajectory = trajectory_arrays(res, d.request.t_hit, self.config.trajectory_point_period)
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

    def controller_synchronised(self, t_ns: int, until_ns: int | None = None) -> ActivePlan | None:
        """The controller dropped every trajectory at ``t_ns`` (it restarted, or its time went
        back) and takes the arm to rest, there by ``until_ns``: the active plan is gone, and
        the next motion starts from rest, not before ``until_ns``. Returns the plan dropped
        (None: none was running then)."""
        if until_ns is not None:
            self.at_rest_from = max(self.at_rest_from, until_ns * 1e-9)
        a, self.active = self.active, None
        self._unanswered.clear()
        if a is None or int(t_ns) > round(a.t_final * 1e9):
            return None
        self.counts["dropped_by_controller"] += 1
        return a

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

    def _inherited_error(self, m: TrackingError | None, now: float) -> tuple | None:
        """The (|e|, |ė|) bounds a plan starting after ``now`` is certified from: from a
        measurement at most ``tracking_error_max_age`` old (:func:`initial_error_bound`), or
        None (zero assumed) without one, when switched off, or for a negligible error (below
        1 µrad and 10 µrad/s: the certificate's zero-error path is faster)."""
        cfg = self.config
        if m is None or not cfg.initial_error_from_tracking or not abs(now - m.t) <= cfg.tracking_error_max_age:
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

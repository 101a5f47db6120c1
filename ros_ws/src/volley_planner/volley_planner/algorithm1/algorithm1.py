"""Algorithm 1 of the paper: motion selection (eq. 41), spline deformation, feasibility check.

    planner = Algorithm1(MotionDatabase.load(), load_cell())
    result = planner.plan(PlanningInput(current_time=0.0, start_state=TaskState(rest),
                                        hit_state=TaskState(x_h, xd_h), t_hit=0.375))
    if result.feasible: execute result.trajectory (1 ms samples of q, qd, qdd)
    else:               stop; result.reasons says which bound, interval, joint

Explicit input and result types in the spirit of Ruckig's ``InputParameter`` / ``Trajectory``:
:class:`PlanningInput` in, :class:`PlanningResult` out (:mod:`.types`). Pure numpy, no rclpy.
This module is the driver; one candidate is re-timed, deformed and sampled in :mod:`.motions`,
checked in :mod:`.violations`, certified in :mod:`.certify` on the grid of :mod:`.grid`.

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
the arm from the hit state back to rest more time. The cost: a request that nothing certifies
takes longer to stop (``bench/juggle_database.py --return-scales`` measures both). The arm is
back at rest later, which a next hit (juggling) sees through the plan's t_final.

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
(``PlanningInput.budget_spent``, e.g. the sim seconds that passed: online_planner). Before
each candidate and each refinement level, a spent budget stops the search; a motion certified
only after the budget is not returned (Algorithm 1: ``t >= Δt_comp`` counts as failure) -- its
start time would already have passed.
"""

from __future__ import annotations

import math
import time
from typing import Callable

import numpy as np

from volley_common import kernels

from volley_planner.algorithm1 import certify, motions
from volley_planner.algorithm1.grid import Refinement, extra_grids, hint_times, phase_normalised
from volley_planner.algorithm1.motions import DatabaseMotion

# also re-exported (__all__): callers import the types together with Algorithm1
from volley_planner.algorithm1.types import (
    DT,
    EXECUTE,
    ORDER,
    STOP,
    CandidateVerdict,
    DeformedMotion,
    HitContact,
    JointLimits,
    JointTrajectorySamples,
    PlanningInput,
    PlanningResult,
    Reason,
    ReturnToRest,
    SelectionWeights,
    TaskState,
    TaskTrajectorySamples,
    task_vector,
)
from volley_planner.algorithm1.violations import bound_violations, sample_violations
from volley_planner.algorithm1.warm_up import warm_up_kernels
from volley_planner.bounds.arm_dynamics import ArmDynamics
from volley_planner.bounds.kinematic_bounds import kinematic_bounds, superimposed_grid
from volley_planner.bounds.sampled_loop import LoopError, SampledLoop
from volley_planner.bounds.torque_bounds import (
    TORQUE_BOUND_METHODS,
    ContactDisturbance,
    Disturbance,
    PDGains,
    TorqueBounds,
)
from volley_planner.database import arm_model


def _only_after(reasons: list, t_hit: float) -> bool:
    """Every reason lies after the hit: an interval or sample of phase 2, or phase 2's re-timing
    (its reason spans [t_hit, t_final]; the grid has a breakpoint at t_hit, so no interval
    straddles it). Phase 1 does not depend on the return, so a motion with any other reason
    (or one without a time) fails again with a slower one."""
    return bool(reasons) and all(r.t_start is not None and r.t_start >= t_hit for r in reasons)


def _joint_limits(limits: JointLimits) -> JointLimits:
    """``limits`` as arrays: position (3, 2), velocity and acceleration (3,) or None."""
    return JointLimits(
        np.asarray(limits.position, float).reshape(3, 2),
        None if limits.velocity is None else np.broadcast_to(np.asarray(limits.velocity, float), (3,)),
        None if limits.acceleration is None else np.broadcast_to(np.asarray(limits.acceleration, float), (3,)),
    )


def _unchecked(m: DatabaseMotion, cost: float, terms, return_scale: float) -> CandidateVerdict:
    """The verdict of a candidate before (or without) its check."""
    return CandidateVerdict(
        m.name,
        int(m.index),
        float(cost),
        tuple(float(v) for v in terms),
        (math.nan, math.nan),
        "not checked",
        return_scale=return_scale,
    )


def _timing_problem(inp: PlanningInput) -> str | None:
    """What makes the request's times inconsistent, or None."""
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


def _retiming_reason(m: DatabaseMotion, inp: PlanningInput, tf: float, scale, allowed) -> Reason | None:
    """The first phase whose re-timing s = stored / requested duration is outside ``allowed``."""
    lo, hi = allowed
    th = float(inp.t_hit)
    for phase, s, (t0, t1) in zip((1, 2), scale, ((inp.t_motion_start, th), (th, tf))):
        if not lo <= s <= hi:
            return Reason(
                "timing",
                f"phase {phase} would be re-timed by s = {s:.3f} (stored / requested duration), outside [{lo}, {hi}]",
                motion_id=m.name,
                t_start=t0,
                t_end=t1,
                value=s,
                limit=hi if s > hi else lo,
            )
    return None


def _budget_reason(message: str, elapsed, budget: float, motion_id: str | None = None) -> Reason:
    return Reason("compute_budget", message, motion_id=motion_id, value=elapsed(), limit=budget)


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
        self.params = arm_model.ArmParameters.from_cell(cell, "left")
        database.check_arm(self.params)
        self.dyn = ArmDynamics.from_cell(cell)
        self.gains = gains
        self.tau_nom = float(cell.tau_nom)
        a = cell.params["arm"]
        self.rest = task_vector(a["rest_task"], "rest_task")
        self.limits = _joint_limits(JointLimits(np.asarray(a["joint_range"], float)) if limits is None else limits)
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
        self.motions = motions.database_motions(database)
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
        if kernels.compiled():
            warm_up_kernels()  # compiled or loaded once per process, never on a request
        if warm_start:
            for m in self.motions:
                m.grid_hint = self._learn_grid(m)

    def _learn_grid(self, m: DatabaseMotion) -> np.ndarray:
        """Warm start of the refinement: certify the stored motion itself (its own timing, mixed
        bounds, no disturbance) and keep the refinement points it needed, as phase-normalised
        times u (:func:`grid.phase_normalised`). A request then starts from that grid,
        re-timed; deterministic (no learning online).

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
        pp, ob, _ = motions.retime(m, inp)
        motion, _ = motions.deform(m, inp, pp, (1.0, 1.0), self._rest_pose(inp))
        loop_error = None if self.sampled_loop is None else self._loop_error(self._samples(motion)[1], m.t_hit)

        def certify_stored(refine, **kw):
            v = CandidateVerdict(m.name, m.index, 0.0, (0.0, 0.0, 0.0), (1.0, 1.0), "")
            return self._certify(m, inp, motion, ob, [], refine, v, lambda: 0.0, math.inf, loop_error=loop_error, **kw)

        ok, kin, _ = certify_stored(np.zeros(0))
        cap = self.max_intervals // 2
        if self.warm_start_torque_fraction < 1.0 and kin.grid.n_intervals < cap:
            _, kin, _ = certify_stored(
                np.setdiff1d(kin.grid.times, pp.breakpoints),
                max_intervals=cap,
                tau_limit=self.warm_start_torque_fraction * self.tau_nom,
            )
        self.warm_start_report.append((m.name, kin.grid.n_intervals, ok))
        return phase_normalised(np.setdiff1d(kin.grid.times, pp.breakpoints), m.t_hit, m.t_final)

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
        """Algorithm 1 for one request (module docstring): the first candidate in eq. 41 order
        that is certified within the compute budget, or a stop with its reasons."""
        t_begin = self.clock()
        wall = lambda: self.clock() - t_begin  # noqa: E731
        elapsed = wall if inp.budget_spent is None else inp.budget_spent
        if inp.bound_method not in TORQUE_BOUND_METHODS:
            raise ValueError(f"bound_method must be one of {sorted(TORQUE_BOUND_METHODS)}, got {inp.bound_method!r}")
        cost, terms = self.selection_costs(inp)
        order = np.argsort(cost, kind="stable")
        ranking = [(int(i), float(cost[i])) for i in order]
        result = PlanningResult(False, STOP, ranking=ranking)

        problem = _timing_problem(inp)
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
        certify.release_error_envelopes()
        return result

    def _candidates(
        self,
        result: PlanningResult,
        inp: PlanningInput,
        candidates: list[int],
        cost: np.ndarray,
        terms: np.ndarray,
        return_scale: float,
        elapsed: Callable[[], float],
        budget: float,
        retry: list[int],
    ) -> bool:
        """One pass of Algorithm 1's loop over ``candidates`` (database indices in eq. 41
        order) with phase 2 lasting ``return_scale`` x each motion's own return. Fills
        ``result``; True when the search is over (a motion certified, or the budget spent);
        ``retry`` gets the motions whose every failure lay after the hit (*Slower returns*)."""
        th, scale = float(inp.t_hit), float(return_scale)
        unchecked = lambda j: _unchecked(self.motions[j], cost[j], terms[j], scale)  # noqa: E731
        for rank, i in enumerate(candidates):
            m = self.motions[i]
            verdict = unchecked(i)
            if elapsed() >= budget:
                left = ", ".join(self.motions[j].name for j in candidates[rank:])
                result.reasons.append(
                    _budget_reason(
                        f"compute budget of {budget * 1e3:.3f} ms spent after {elapsed() * 1e3:.3f} ms; "
                        f"not checked: {left}",
                        elapsed,
                        budget,
                    )
                )
                result.tried.extend(unchecked(j) for j in candidates[rank:])
                return True
            t_cand = self.clock()
            outcome = self._try(m, inp, verdict, elapsed, budget, return_scale)
            verdict.compute_time = self.clock() - t_cand
            result.tried.append(verdict)
            if outcome is not None:
                self._accept(result, m, verdict, outcome, elapsed, budget, scale)
                return True
            result.reasons.extend(verdict.reasons)
            if verdict.verdict == "not checked":  # budget spent inside the candidate
                result.tried.extend(unchecked(j) for j in candidates[rank + 1 :])
                return True
            if verdict.verdict == "infeasible" and _only_after(verdict.reasons, th):
                retry.append(i)
        return False

    def _accept(self, result, m: DatabaseMotion, verdict, outcome, elapsed, budget: float, scale: float) -> None:
        """A certified candidate: the plan, unless the budget was spent by then ('late')."""
        if elapsed() > budget:
            verdict.verdict = "late"
            result.reasons.append(
                _budget_reason(
                    f"{m.name} was certified after {elapsed() * 1e3:.3f} ms, beyond the "
                    f"compute budget of {budget * 1e3:.3f} ms: not executed",
                    elapsed,
                    budget,
                    motion_id=m.name,
                )
            )
            return
        verdict.verdict = "feasible"
        self._fill(result, m, outcome)
        result.return_scale = scale

    # ------------------------------------------------------------------ one candidate
    def _rest_pose(self, inp: PlanningInput) -> np.ndarray:
        return self.rest if inp.return_to_rest.pose is None else inp.return_to_rest.pose

    def sample_times(self, t0: float, th: float, tf: float) -> np.ndarray:
        """:func:`motions.sample_times` at this planner's ``dt``."""
        return motions.sample_times(t0, th, tf, self.dt)

    def _samples(self, motion: DeformedMotion) -> tuple[TaskTrajectorySamples, JointTrajectorySamples]:
        return motions.sample(motion, self.params, self.dyn, self.dt)

    def _try(self, m: DatabaseMotion, inp: PlanningInput, verdict: CandidateVerdict, elapsed, budget, return_scale=1.0):
        """Deform and check one motion; returns the certified pieces or None (verdict filled)."""
        pp, ob, scale = motions.retime(m, inp, return_scale)
        verdict.time_scale = scale
        bad_timing = _retiming_reason(m, inp, float(pp.breakpoints[-1]), scale, self.time_scale_range)
        if bad_timing is not None:
            verdict.verdict = "infeasible"
            verdict.reasons.append(bad_timing)
            return None
        motion, size = motions.deform(m, inp, pp, scale, self._rest_pose(inp))
        verdict.deformation_size = size
        extra = extra_grids(inp, motion, self.initial_intervals)
        grid0 = superimposed_grid(pp.breakpoints, motion.times, *extra)
        # necessary check on the 1 ms samples (and the samples of the result)
        task, joints = self._samples(motion)
        sampled = sample_violations(m.name, joints, grid0, self.limits, self.tau_nom)
        if sampled:
            verdict.verdict = "infeasible"
            verdict.n_intervals = grid0.n_intervals
            verdict.reasons.extend(sampled)
            return None
        # certificate with adaptive refinement, from the warm-start grid re-timed
        hint = hint_times(m.grid_hint, motion, inp.t_motion_start)
        loop_error = self._loop_error(joints, motion.times[1], inp.loop_state)
        ok, kin, tb = self._certify(m, inp, motion, ob, extra, hint, verdict, elapsed, budget, loop_error=loop_error)
        hold = self._hold(m, inp, kin, tb, joints, verdict) if ok else None
        return (motion, task, joints, kin, tb, loop_error, hold) if hold is not None else None

    def _hold(self, m, inp, kin, tb, joints, verdict) -> TorqueBounds | None:
        """The hold after the plan certified (:func:`certify.hold_bounds`), else None with the
        verdict 'infeasible' and its 'hold' reason."""
        hold = certify.hold_bounds(kin, tb, joints, inp, self.dyn, self.gains, self.dt)
        why = certify.hold_reason(m.name, hold, self.tau_nom)
        if why is None:
            return hold
        verdict.verdict = "infeasible"
        verdict.reasons.append(why)
        return None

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
        loop_error=None,
    ):
        """:func:`certify.certify` of the deformed ``motion`` with this planner's refinement,
        the torque bounds against ``tau_limit`` (default tau_nom)."""
        tau_lim = self.tau_nom if tau_limit is None else float(tau_limit)
        max_intervals = self.max_intervals if max_intervals is None else max_intervals

        def bounds_on(points, mode):
            kin = kinematic_bounds(self.arm, ob, motion.spline, extra_grids=(*extra, points), original_mode=mode)
            return kin, certify.candidate_torque_bounds(kin, inp, self.arm.l, self.dyn, self.gains, loop_error)

        def violations(kin, tb):
            return bound_violations(m.name, kin, tb, self.limits, tau_lim)

        refinement = Refinement(self.max_refinements, self.split, max_intervals)
        return certify.certify(m.name, bounds_on, violations, refine, refinement, verdict, elapsed, budget)

    def _loop_error(self, joints: JointTrajectorySamples, t_hit: float, initial=None) -> LoopError | None:
        """The sampled loop's own error along the 1 ms samples (None: not modelled)."""
        return certify.loop_error_along(joints, t_hit, self.gains, self.dyn, self.sampled_loop, initial)

    def _fill(self, result: PlanningResult, m: DatabaseMotion, outcome) -> None:
        motion, task, joints, kin, tb, result.loop_error, result.hold = outcome
        result.feasible, result.verdict = True, EXECUTE
        result.motion_id, result.motion_index = m.name, m.index
        result.trajectory, result.task, result.motion = joints, task, motion
        result.kinematics, result.bounds = kin, tb
        result.margins = tb.margin(self.tau_nom)
        result.min_margin = result.margins.min(axis=0)
        result.reasons = []


#: the driver and, re-exported for its callers, the types of :mod:`.types` and the
#: torque-bound inputs of ``bounds.torque_bounds``
__all__ = [
    "DT",
    "EXECUTE",
    "ORDER",
    "STOP",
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

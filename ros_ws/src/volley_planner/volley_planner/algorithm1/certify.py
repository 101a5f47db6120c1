"""The certificate of one deformed candidate (Sec. IV): kinematic bounds (eqs. 22-26) and
torque bounds (eqs. 27-39) on its grid, with the failing intervals split and re-bounded until
every interval is certified, the refinement is spent, or the compute budget is.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from volley_planner.algorithm1.grid import Refinement
from volley_planner.algorithm1.types import CandidateVerdict, JointTrajectorySamples, PlanningInput, Reason
from volley_planner.bounds.arm_dynamics import ArmDynamics
from volley_planner.bounds.intervals import Interval
from volley_planner.bounds.kinematic_bounds import KinematicBounds, SuperimposedGrid
from volley_planner.bounds.sampled_loop import LoopError, SampledLoop, sampled_loop_error
from volley_planner.bounds.torque_bounds import (
    TORQUE_BOUND_METHODS,
    ContactDisturbance,
    Disturbance,
    PDGains,
    TorqueBounds,
)
from volley_planner.bounds.contact_torque import contact_torque_from_force


def _budget_spent(name: str, level: int, verdict: CandidateVerdict, elapsed, budget: float) -> Reason:
    return Reason(
        "compute_budget",
        f"compute budget of {budget * 1e3:.3f} ms spent while certifying "
        f"(refinement level {level}, {verdict.n_intervals} intervals)",
        motion_id=name,
        value=elapsed(),
        limit=budget,
    )


def certify(
    name: str,
    bounds_on: Callable[[np.ndarray, str], tuple[KinematicBounds, TorqueBounds]],
    violations: Callable[[KinematicBounds, TorqueBounds], tuple[np.ndarray, list]],
    refine: np.ndarray,
    refinement: Refinement,
    verdict: CandidateVerdict,
    elapsed: Callable[[], float],
    budget: float,
) -> tuple[bool, KinematicBounds | None, TorqueBounds | None]:
    """Bound the candidate on its grid plus the points ``refine``, splitting the failing
    intervals (adaptive refinement). ``bounds_on(refine, original_mode)``: the kinematic and
    torque bounds on that grid; ``violations(kin, tb)``: ``(failing intervals, reasons)``.
    Returns (certified, last KinematicBounds, last TorqueBounds); fills the verdict."""
    kin = tb = None
    for level in range(refinement.levels + 1):
        if elapsed() >= budget:
            verdict.verdict = "not checked"
            verdict.reasons.append(_budget_spent(name, level, verdict, elapsed, budget))
            return False, kin, tb
        # the precomputed eq. 19 bounds hold for whole original intervals; on a finer grid
        # the original pieces are restricted to the sub-intervals
        mode = "precomputed" if level == 0 and refine.size == 0 else "restrict"
        kin, tb = bounds_on(refine, mode)
        bad, reasons = violations(kin, tb)
        verdict.n_intervals, verdict.refinements = kin.grid.n_intervals, level
        if not bad.any():
            return True, kin, tb
        t = kin.grid.times
        idx = np.flatnonzero(bad)
        last = level == refinement.levels
        hopeless = not tb.certified and level >= 1  # finer intervals did not rescue the certificate
        if last or hopeless or refinement.too_many(t.size - 1, idx.size):
            why = (
                f"after {level} refinement(s)"
                if last or hopeless
                else f"refining further would exceed {refinement.max_intervals} intervals"
            )
            for r in reasons:
                r.message += f" (bound, {why}; the 1 ms samples are within the limits)"
            verdict.verdict = "infeasible"
            verdict.reasons.extend(reasons)
            return False, kin, tb
        refine = np.union1d(refine, refinement.points(t, idx).ravel())
    return False, kin, tb  # pragma: no cover


def candidate_torque_bounds(
    kin: KinematicBounds,
    inp: PlanningInput,
    link_lengths,
    dyn,
    gains: PDGains,
    loop_error: LoopError | None = None,
) -> TorqueBounds:
    """The torque bounds of ``inp.bound_method`` on ``kin``'s grid, with the request's
    disturbance (eq. 29), its hit contact (eq. 27) and the sampled loop's error on the grid."""
    dist = inp.disturbance
    c = inp.hit_contact
    if c is not None:
        if dist.contact is not None:
            raise ValueError("give the contact either as disturbance.contact or as hit_contact, not both")
        center, radius = contact_torque_from_force(kin, link_lengths, c.force_lo, c.force_hi, c.angle_margin)
        th = float(inp.t_hit)
        dist = Disturbance(
            dist.tau_dist,
            ContactDisturbance(th - c.before, th + c.after, center, radius),
            dist.delta_m,
            dist.initial_error,
        )
    loop = None if loop_error is None else loop_error.on_grid(kin.grid.times)
    return TORQUE_BOUND_METHODS[inp.bound_method](kin, dyn, gains, dist, loop=loop)


def loop_error_along(
    joints: JointTrajectorySamples,
    t_hit: float,
    gains: PDGains,
    dyn,
    sampled_loop: SampledLoop | None,
    initial=None,
) -> LoopError | None:
    """The sampled loop's own error (eqs. 27-31 for the 1 kHz loop) along the 1 ms samples;
    ``initial``: ``(e, ė, qdd_before)`` at the start (None: zero error). None: not modelled."""
    if sampled_loop is None:
        return None
    e0, ed0, qdd_before = (None, None, None) if initial is None else initial
    return sampled_loop_error(
        joints.t,
        joints.q,
        joints.qd,
        joints.qdd,
        gains,
        dyn,
        sampled_loop,
        t_hit=t_hit,
        initial=None if initial is None else (e0, ed0),
        qdd_before=qdd_before,
    )


#: s after t_final: the edges of the hold's intervals (finer first, where the error decays)
HOLD_EDGES = np.array([0.0, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5])


def hold_bounds(
    kin: KinematicBounds,
    tb: TorqueBounds,
    joints: JointTrajectorySamples,
    inp: PlanningInput,
    dyn,
    gains: PDGains,
    dt: float,
) -> TorqueBounds:
    """The torque bounds of the hold after the plan (``HOLD_EDGES`` after t_final): the
    controller then holds the last sample q_f (zero velocity and acceleration, the
    controller's ``JointTrajectory.sample`` past its end), so its command is eq. 32 on
    ``[q] = q_f + [e]``, ``[qd] = [ed]``, ``u = -K_p e - K_v ed`` with the free response of the
    error (eq. 30 with ``initial_error``) from its bound at t_final: the last interval's
    ``e_total``, ``ed_total``, plus what the last command before the switch adds. That command
    was computed at the last whole millisecond before t_final and is held up to ``dt`` past
    it, still with the plan's last acceleration qdd_f (the stored motions stop at rest with
    it free: hundreds of rad/s^2 at the wrist), so the arm overshoots rest by up to
    ``|qdd_f| dt`` in velocity and ``|qdd_f| dt^2 / 2`` in position. The request's persistent
    disturbance and mass uncertainty act on as in the plan; the contact does not."""
    qf = joints.q[-1]
    qdd_f = np.abs(joints.qdd[-2:]).max(axis=0)  # what the last command before t_final had
    e0 = tb.e_total[-1] + 0.5 * qdd_f * dt * dt
    ed0 = tb.ed_total[-1] + qdd_f * dt
    times = float(kin.grid.times[-1]) + HOLD_EDGES
    k = times.size - 1
    point = lambda v: Interval(np.broadcast_to(v, (k, 3)).copy())  # noqa: E731
    q, zero = point(qf), point(np.zeros(3))
    last = lambda iv: Interval(np.repeat(iv.lo[-1:], k, 0), np.repeat(iv.hi[-1:], k, 0))  # noqa: E731
    idx = np.zeros(k, dtype=np.int64)
    hold = KinematicBounds(
        SuperimposedGrid(times, idx, idx),
        last(kin.x),
        zero,
        zero,
        q,
        zero,
        zero,
        ArmDynamics.absolute_angles_interval(q),
        zero,
    )
    d = inp.disturbance
    dist = Disturbance(d.tau_dist, None, d.delta_m, (e0, ed0))
    return TORQUE_BOUND_METHODS[inp.bound_method](hold, dyn, gains, dist)


def hold_reason(name: str, hold: TorqueBounds, tau_nom: float) -> Reason | None:
    """None if the hold is certified within ``tau_nom``, else why not (bound 'hold')."""
    ok = hold.feasible(tau_nom) if hold.certified else np.zeros(hold.tau.lo.shape, bool)
    if ok.all():
        return None
    k, j = (int(v) for v in np.argwhere(~ok)[0])
    value = float(hold.tau_abs_max[k, j]) if hold.certified else float("inf")
    t0, t1 = float(hold.grid_times[k]), float(hold.grid_times[k + 1])
    return Reason(
        "hold",
        f"the hold after t_final: |tau| bound of joint {j + 1} = {value:.3f} Nm > {tau_nom:.3f} on [{t0:.4f}, {t1:.4f}] s",
        motion_id=name,
        t_start=t0,
        t_end=t1,
        joint=j + 1,
        value=value,
        limit=tau_nom,
    )


def release_error_envelopes() -> None:
    """error_envelopes caches its (3, K, K) envelope matrices per grid (lru_cache, 64
    entries). Online every request has a new grid, so the cache never hits across requests
    and would hold up to 64 matrices of a few MB to tens of MB each (K up to
    ``max_intervals``); release them after each plan. (Only used with a non-zero
    disturbance.)"""
    from volley_planner.bounds import error_envelopes

    error_envelopes._envelope_matrices.cache_clear()

"""One database motion as a candidate of Algorithm 1: re-timed onto the request, deformed
(Sec. III, eqs. 13-18: cubic, n = 2, per phase) and sampled every ``dt`` in task and joint
space. The timing and the per-phase deformation are explained in :mod:`algorithm1`'s module
docstring (*Timing*).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from volley_common import kernels
from volley_planner.algorithm1 import sample_kernels
from volley_planner.algorithm1.types import (
    ORDER,
    DeformedMotion,
    JointTrajectorySamples,
    PlanningInput,
    TaskTrajectorySamples,
)
from volley_planner.bounds.bernstein import PiecewisePolynomial
from volley_planner.bounds.intervals import EPS, _stack
from volley_planner.bounds.kinematic_bounds import OriginalBounds, TaskBounds
from volley_planner.database import arm_model
from volley_planner.deformation import kernels as deformation_kernels
from volley_planner.deformation.deformation import BoundaryConditions, deform_trajectory


@dataclass
class DatabaseMotion:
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


def database_motions(database) -> list[DatabaseMotion]:
    """Every motion of a :class:`motion_database.MotionDatabase`, in database order."""
    motions = []
    for i, m in enumerate(database):
        ob = m.original_bounds()
        motions.append(
            DatabaseMotion(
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
    return motions


def retime(
    m: DatabaseMotion, inp: PlanningInput, return_scale: float = 1.0
) -> tuple[PiecewisePolynomial, OriginalBounds, tuple]:
    """x_o re-timed onto [motion_start, t_hit] and [t_hit, t_final] (algorithm1, *Timing*);
    without a given t_final, phase 2 lasts ``return_scale`` x the motion's own return.
    Returns the re-timed x_o, its eq. 19 bounds scaled exactly, and (s1, s2)."""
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


def deform(
    m: DatabaseMotion, inp: PlanningInput, pp: PiecewisePolynomial, scale, rest: np.ndarray
) -> tuple[DeformedMotion, tuple]:
    """Cubic deformation (eqs. 13-18, n = 2) per phase; x_s carries the per-phase translation
    (eq. 13). ``rest``: the pose at t_final. Returns the motion and max |D| of the boundary
    positions and velocities."""
    if kernels.compiled():
        return _deform_compiled(m, inp, pp, scale, rest)
    t0, th, tf = inp.t_start, float(inp.t_hit), float(pp.breakpoints[-1])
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


def _f64(a) -> np.ndarray:
    """``a`` as the C-contiguous float64 array the kernels take (no copy if it is one)."""
    return np.ascontiguousarray(a, dtype=np.float64)


def _deform_compiled(m: DatabaseMotion, inp: PlanningInput, pp: PiecewisePolynomial, scale, rest: np.ndarray):
    """:func:`deform` by ``deformation.kernels``: the states of x_o at t0, t_hit (pieces k - 1
    and k) and t_final, then both phases' Hermite coefficients in one call."""
    t0, th, tf = inp.t_start, float(inp.t_hit), float(pp.breakpoints[-1])
    k = m.hit_index
    times = np.array([t0, th, tf])
    bp, c = _f64(pp.breakpoints), _f64(pp.coeffs)
    pieces = np.array([-1, k - 1, k, -1], dtype=np.int64)
    o = deformation_kernels.piecewise_derivatives(bp, c, np.array([t0, th, th, tf]), pieces, ORDER)
    desired = np.empty((4, ORDER, 3))
    desired[0] = (inp.start_state.x, inp.start_state.xd)
    desired[1] = desired[2] = (inp.hit_state.x, inp.hit_state.xd)
    desired[3, 0], desired[3, 1] = rest, 0.0
    coeffs, size = deformation_kernels.phase_coefficients(
        times, np.ascontiguousarray(o.transpose(1, 0, 2)), desired, _HERMITE
    )
    xs = PiecewisePolynomial(times, coeffs)
    return DeformedMotion(pp, xs, times.copy(), scale), (float(size[0]), float(size[1]))


_HERMITE = deformation_kernels.hermite(ORDER)


def sample_times(t0: float, th: float, tf: float, dt: float) -> np.ndarray:
    """t0, t0 + dt, ... up to tf (appended if not on the grid); samples within 1e-9 s of
    t_hit or t_final are put exactly there."""
    n = int(math.floor((tf - t0) / dt + 1e-9))
    t = t0 + np.arange(n + 1) * dt
    for b in (th, tf):
        j = np.flatnonzero(np.abs(t - b) < 1e-9)
        t[j] = b
    if tf - t[-1] > 1e-9:
        t = np.r_[t, tf]
    return t


def sample(
    motion: DeformedMotion, params: arm_model.ArmParameters, dyn, dt: float
) -> tuple[TaskTrajectorySamples, JointTrajectorySamples]:
    """x_d every ``dt`` and its joint motion: q = IK(x_d), qd = J^-1 xd_d, qdd = J^-1 (xdd_d -
    Jdot qd), with the nominal torques of ``dyn`` (NaN where out of reach)."""
    t0, th, tf = motion.times
    t = sample_times(t0, th, tf, dt)
    if kernels.compiled():
        return _sample_compiled(motion, params, dyn, t, dt)
    x, xd, xdd = motion.derivatives(t, range(3))
    q = arm_model.inverse_kinematics(params, x)
    cols = lambda a: (a[:, 0], a[:, 1], a[:, 2])  # noqa: E731
    with np.errstate(all="ignore"):
        qd, qdd = arm_model.task_to_joint(params.link_lengths, cols(q), cols(xd), cols(xdd))
        qd, qdd = _stack(qd, -1), _stack(qdd, -1)
        tau = dyn.inverse_dynamics(q, qd, qdd)
    return TaskTrajectorySamples(t, x, xd, xdd), JointTrajectorySamples(t, q, qd, qdd, tau, dt)


def _sample_compiled(motion: DeformedMotion, params: arm_model.ArmParameters, dyn, t: np.ndarray, dt: float):
    """:func:`sample` by ``sample_kernels.sample_motion`` (one loop over the samples)."""
    o, sp = motion.original, motion.spline
    x, xd, xdd, q, qd, qdd, tau = sample_kernels.sample_motion(
        _f64(t),
        _f64(o.breakpoints),
        _f64(o.coeffs),
        _f64(sp.breakpoints),
        _f64(sp.coeffs),
        _f64(params.link_lengths),
        float(params.elbow_sign),
        sample_kernels.dynamics_table(dyn),
    )
    return TaskTrajectorySamples(t, x, xd, xdd), JointTrajectorySamples(t, q, qd, qdd, tau, dt)

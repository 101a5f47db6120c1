"""Per-interval kinematic bounds of a deformed motion (Sec. IV-B, IV-C1 of the paper).

Pipeline, per interval ``[t_k, t_{k+1}]`` of the superimposed grid (Fig. 4):

1. the grid: the original motion's grid (eq. 20) united with the deformation grid (the
   breakpoints of the spline part x_s, plus any equitemporal grid, eq. 2);
2. ``[x_o], [xd_o], [xdd_o]`` (eq. 19) and ``[x_s], [xd_s], [xdd_s]`` (eq. 25, Bernstein
   control points of each polynomial piece restricted to the interval);
3. their sums ``[x_d] = [x_o] + delta_x_i + [x_s]`` etc. (eq. 24);
4. interval inverse kinematics of the 3R arm ``[q_d]`` (closed-form IK in interval arithmetic,
   tightened by its mean-value form), ``[qd_d] = [J^-1][xd_d]`` and
   ``[qdd_d] = [J^-1]([xdd_d] - [Jdot qd_d])`` (eq. 26; the arm is square, J^+ = J^-1, and the
   paper's ``+ [Jdot][qd_d]`` is the usual ``qdd = J^-1 (xdd - Jdot qd)``).

Original-motion bounds (eq. 19). The original motion x_o is taken in its own piecewise
polynomial form (the same normalised power representation as x_s, see
:mod:`volley_planner.bounds.bernstein`), not as samples. Reason: a bound from samples needs a margin
that depends on a bound of the next higher derivative (for xdd_o: of the 4th derivative),
which the samples do not provide, so it is sound only under an assumption; the Bernstein hull
of the polynomial pieces is an enclosure by construction (Appendix B) and costs the same. An
original motion that exists only as samples is made piecewise polynomial first (e.g. a
quintic Hermite or a scipy spline through the samples, ``PiecewisePolynomial.from_ppoly``);
that polynomial is then, by definition, the x_o that is deformed and executed.
``OriginalBounds.precompute`` computes eq. 19 once per original interval (offline, optionally
with de Casteljau subdivision); the online path either looks those up for each superimposed
interval (the paper's method, a hull over the whole original interval) or restricts the
original pieces to the superimposed intervals (``original="restrict"``, tighter, a few
microseconds more).

The joint-space enclosures are sound as long as the task box stays inside the workspace on
the configured elbow branch with ``sin q2`` bounded away from 0; otherwise the bounds become
NaN/inf and ``KinematicBounds.valid`` is False for that interval.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from volley_common import kernels
from volley_planner.bounds import intervals as ia
from volley_planner.bounds import kinematic_kernels
from volley_planner.bounds.bernstein import PiecewisePolynomial, bernstein_bounds
from volley_planner.bounds.intervals import EPS, Interval


# ---------------------------------------------------------------------- grid
@dataclass
class SuperimposedGrid:
    """Superimposed grid (Fig. 4): times ``(K+1,)``, and for every interval the index of the
    original-motion piece and of the deformation piece that contain it."""

    times: np.ndarray
    original_index: np.ndarray
    deformation_index: np.ndarray

    @property
    def n_intervals(self) -> int:
        return self.times.size - 1

    @property
    def durations(self) -> np.ndarray:
        return np.diff(self.times)

    def interval_of(self, t) -> np.ndarray:
        """Index of the interval containing ``t`` (the last interval for the end point)."""
        return ia._clip(np.searchsorted(self.times, t, side="right") - 1, 0, self.n_intervals - 1)


def superimposed_grid(original_breakpoints, deformation_breakpoints, *extra_grids) -> SuperimposedGrid:
    """Union of the original grid (eq. 20), the deformation grid and any further grids
    (e.g. the equitemporal grid of eq. 2, or a finer subdivision), restricted to the common
    span of the original and deformation grids. Only exact duplicates are merged: a very short
    interval is harmless, whereas merging close times would let one interval straddle a
    breakpoint."""
    ob = np.asarray(original_breakpoints, float)
    db = np.asarray(deformation_breakpoints, float)
    t0, t1 = max(ob[0], db[0]), min(ob[-1], db[-1])
    if not t1 > t0:
        raise ValueError("original and deformation grids do not overlap")
    times = np.unique(np.concatenate([ob, db, *(np.asarray(g, float).ravel() for g in extra_grids)]))
    times = times[(times >= t0) & (times <= t1)]
    mid = 0.5 * (times[:-1] + times[1:])
    oi = ia._clip(np.searchsorted(ob, mid, side="right") - 1, 0, ob.size - 2)
    di = ia._clip(np.searchsorted(db, mid, side="right") - 1, 0, db.size - 2)
    return SuperimposedGrid(times, oi, di)


def equitemporal_grid(t0: float, t1: float, n_intervals: int) -> np.ndarray:
    """``n_intervals`` equal intervals of ``[t0, t1]`` (the deformation grid of eq. 2)."""
    return np.linspace(t0, t1, int(n_intervals) + 1)


def _local_window(breakpoints, index, times) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Normalised sub-interval ``[s0, s1]`` of piece ``index`` covering ``[t_k, t_{k+1}]``,
    widened by a few ulps so that rounding of the affine map cannot lose a sliver."""
    bp = np.asarray(breakpoints, float)
    h = bp[index + 1] - bp[index]
    s0 = np.maximum((times[:-1] - bp[index]) / h - 4 * EPS, 0.0)
    s1 = np.minimum((times[1:] - bp[index]) / h + 4 * EPS, 1.0)
    return s0, s1, h


# ---------------------------------------------------------------------- task space
@dataclass
class TaskBounds:
    """Per-interval bounds of a task-space trajectory and its first two derivatives."""

    x: Interval
    xd: Interval
    xdd: Interval

    def __getitem__(self, idx) -> "TaskBounds":
        return TaskBounds(self.x[idx], self.xd[idx], self.xdd[idx])


@dataclass
class OriginalBounds:
    """Eq. 19: bounds of x_o, xd_o, xdd_o on each interval of the original grid, computed once
    (offline) from the polynomial pieces of the original motion."""

    trajectory: PiecewisePolynomial
    bounds: TaskBounds
    subdivisions: int = 0

    @classmethod
    def precompute(cls, trajectory: PiecewisePolynomial, subdivisions: int = 2) -> "OriginalBounds":
        x, xd, xdd = trajectory.bounds((0, 1, 2), subdivisions)
        return cls(trajectory, TaskBounds(x, xd, xdd), subdivisions)


def piecewise_bounds_on_grid(pp: PiecewisePolynomial, grid_times, piece_index, subdivisions: int = 0) -> TaskBounds:
    """Bounds (eq. 25) of ``pp`` and its first two derivatives on each grid interval,
    restricting the containing piece to the interval."""
    times = np.asarray(grid_times, float)
    s0, s1, h = _local_window(pp.breakpoints, piece_index, times)
    x, xd, xdd = bernstein_bounds(pp.coeffs[piece_index], h, (0, 1, 2), subdivisions, s0, s1)
    return TaskBounds(x, xd, xdd)


def task_space_bounds(
    grid: SuperimposedGrid,
    original,
    x_s: PiecewisePolynomial,
    offset=None,
    original_mode: str = "precomputed",
    subdivisions: int = 0,
) -> TaskBounds:
    """Eq. 24: ``[x_d] = [x_o] + delta_x_i + [x_s]`` (and derivatives) per superimposed
    interval.

    ``original``: :class:`OriginalBounds` (or a :class:`PiecewisePolynomial`, which is then
    bounded on the fly); ``x_s``: the spline part of the deformation; ``offset``: the constant
    translation delta_x_i (eq. 13), if x_s does not already contain it.
    ``original_mode``: ``"precomputed"`` uses the eq. 19 bounds of the enclosing original
    interval; ``"restrict"`` bounds the original pieces on the superimposed intervals.
    """
    if kernels.compiled() and kinematic_kernels.supports_task_space(original, x_s, offset, original_mode, subdivisions):
        return TaskBounds(*kinematic_kernels.task_space_bounds(grid, original, x_s, offset, original_mode))
    if isinstance(original, PiecewisePolynomial):
        original = (
            OriginalBounds.precompute(original, subdivisions)
            if original_mode == "precomputed"
            else OriginalBounds(original, None)
        )
    if original_mode == "precomputed":
        bo = original.bounds[grid.original_index]
    elif original_mode == "restrict":
        bo = piecewise_bounds_on_grid(original.trajectory, grid.times, grid.original_index, subdivisions)
    else:
        raise ValueError("original_mode must be 'precomputed' or 'restrict'")
    bs = piecewise_bounds_on_grid(x_s, grid.times, grid.deformation_index, subdivisions)
    x = bo.x + bs.x
    if offset is not None:
        x = x + np.asarray(offset, float)
    return TaskBounds(x, bo.xd + bs.xd, bo.xdd + bs.xdd)


# ---------------------------------------------------------------------- 3R arm, intervals
def _shoulder_offset_angle(l1: float, l2: float, q2: Interval) -> Interval:
    """Range of ``beta(q2) = atan2(l2 sin q2, l1 + l2 cos q2)`` over ``[q2]`` (q2 in (-pi, pi)):
    end points plus the stationary point ``cos q2 = -l2 / l1`` where it lies inside."""

    def beta(a):
        return np.arctan2(l2 * np.sin(a), l1 + l2 * np.cos(a))

    vals = [beta(q2.lo), beta(q2.hi)]
    if l2 < l1:
        qs = np.arccos(-l2 / l1)
        for c in (qs, -qs):
            inside = (q2.lo <= c) & (c <= q2.hi)
            v = beta(c)
            vals.append(np.where(inside, v, vals[0]))
    v = ia._stack(vals, 0)
    m = 32 * EPS
    return Interval(v.min(axis=0) - m, v.max(axis=0) + m)


@lru_cache(maxsize=16)
def _link_squares(l1: float, l2: float) -> tuple[Interval, Interval]:
    """``[l1]^2, [l2]^2`` (outward rounded), computed once per arm."""
    out = Interval(l1).sqr(), Interval(l2).sqr()
    for iv in out:
        iv.lo.setflags(write=False)
        iv.hi.setflags(write=False)
    return out


def inverse_kinematics_interval(link_lengths, elbow_sign: int, x: Interval) -> Interval:
    """Enclosure of the closed-form IK (``PlanarArm.inverse``) over the task box ``[x]``
    ``(..., 3)`` = (x, y, phi): wrist point, ``q2 = +-arccos(c2)``,
    ``q1 = atan2(w_y, w_x) - atan2(l2 s2, l1 + l2 c2)``, ``q3 = phi - q1 - q2``."""
    l1, l2, l3 = (float(v) for v in link_lengths)
    phi = x[..., 2]
    cphi, sphi = ia.cos_sin(phi)
    wx = x[..., 0] - cphi * l3
    wy = x[..., 1] - sphi * l3
    l1_sq, l2_sq = _link_squares(l1, l2)
    num = wx.sqr() + wy.sqr() - l1_sq - l2_sq
    c2 = num / l1 / l2 * 0.5  # every constant operation rounded outwards
    unreachable = (c2.lo > 1.0) | (c2.hi < -1.0)
    q2p = ia.arccos(c2)
    q2 = q2p if elbow_sign > 0 else -q2p
    q1 = ia.atan2(wy, wx) - _shoulder_offset_angle(l1, l2, q2)
    q3 = phi - q1 - q2
    q = ia.stack([q1, q2, q3], axis=-1)
    bad = unreachable[..., None] | np.zeros(q.shape, bool)
    return Interval(np.where(bad, np.nan, q.lo), np.where(bad, np.nan, q.hi))


@dataclass
class JacobianInverse:
    """Interval J^-1 of the 3R arm over a box of configurations, with the row for the
    absolute velocity of link 2 (w2 = qd1 + qd2) that the dynamics uses."""

    jinv: Interval  # (..., 3, 3)
    row_w2: Interval  # (..., 3)


@lru_cache(maxsize=16)
def _jinv_numerator_map(l1: float, l2: float, l3: float) -> ia.LinearMap:
    # v = (c1, s1, c12, s12, s3, s23) -> numerators of the rows of J^-1 (row-major 3x3)
    return ia.LinearMap(
        [
            [0, 0, 1, 0, 0, 0],
            [0, 0, 0, 1, 0, 0],
            [0, 0, 0, 0, l3, 0],
            [l1, 0, l2, 0, 0, 0],
            [0, l1, 0, l2, 0, 0],
            [0, 0, 0, 0, l3 * l2, l3 * l1],
            [1, 0, 0, 0, 0, 0],
            [0, 1, 0, 0, 0, 0],
            [0, 0, 0, 0, 0, l3],
        ]
    )


def jacobian_inverse_interval(link_lengths, q: Interval, phi: Interval | None = None) -> JacobianInverse:
    """Closed-form ``J(q)^-1`` of the 3R arm (task (x, y, phi), phi = q1 + q2 + q3):

        row 1 = [c12, s12, l3 s3] / (l1 s2)
        row 2 = -[l1 c1 + l2 c12, l1 s1 + l2 s12, l3 (l1 s23 + l2 s3)] / (l1 l2 s2)
        row 3 = [c1 / (l2 s2), s1 / (l2 s2), 1 + l3 s23 / (l2 s2)]
        row 1 + row 2 = -[c1, s1, l3 s23] / (l2 s2)

    evaluated over ``[q]``. Where ``[s2]`` contains 0 (singular), entries are infinite.
    ``phi``: optional tighter enclosure of q1 + q2 + q3 (used for q2 + q3 = phi - q1)."""
    l1, l2, l3 = (float(v) for v in link_lengths)
    q1, q2, q3 = q[..., 0], q[..., 1], q[..., 2]
    a12 = q1 + q2
    q23 = q2 + q3
    if phi is not None:
        q23 = q23.intersect(phi - q1)
        a12 = a12.intersect(phi - q3)
    half = 0.5 * np.pi
    # cos(q1), cos(a12), sin = cos(. - pi/2) of q1, a12, q2, q3, q23
    lo = ia._stack([q1.lo, a12.lo, q1.lo - half, a12.lo - half, q2.lo - half, q3.lo - half, q23.lo - half], -1)
    hi = ia._stack([q1.hi, a12.hi, q1.hi - half, a12.hi - half, q2.hi - half, q3.hi - half, q23.hi - half], -1)
    t = ia.cos(ia._new(lo, hi))
    v = t[..., [0, 2, 1, 3, 5, 6]]  # c1, s1, c12, s12, s3, s23
    num = _jinv_numerator_map(l1, l2, l3)(v)  # (..., 9)
    s2 = t[..., 4:5]
    # 1 / (s2 * (l1, l1 l2, l2)); the constant product l1 l2 is widened by its rounding
    den = (s2 * np.array([l1, l1 * l2, l2])).widen(relative=4 * EPS)
    rec = den.reciprocal() * np.array([1.0, -1.0, 1.0])
    rec9 = ia._new(np.repeat(rec.lo, 3, axis=-1), np.repeat(rec.hi, 3, axis=-1))
    ent = num * rec9
    r12 = -ent[..., 6:9]
    e33 = np.zeros(9)
    e33[8] = 1.0
    ent = ent + e33
    shp = ent.shape[:-1] + (3, 3)
    return JacobianInverse(ia._new(ent.lo.reshape(shp), ent.hi.reshape(shp)), r12)


def jdot_qdot_interval(link_lengths, theta: Interval, omega: Interval) -> Interval:
    """``[Jdot qd]`` of the 3R arm as one expression in the absolute angles ``theta`` and
    angular velocities ``omega`` of the links (tighter than ``[Jdot][qd]``):
    ``(-sum l_i cos(theta_i) w_i^2, -sum l_i sin(theta_i) w_i^2, 0)``."""
    lv = np.asarray(link_lengths, float)
    c, s = ia.cos_sin(theta)
    w2 = omega.sqr() * lv
    ax = -((c * w2).sum(axis=-1))
    ay = -((s * w2).sum(axis=-1))
    z = np.zeros(ax.shape)
    return ia.stack([ax, ay, Interval(z)], axis=-1)


@dataclass
class KinematicBounds:
    """Per-interval bounds of a deformed motion, task space (eq. 24) and joint space (eq. 26).

    All fields are :class:`Interval` of shape ``(K, 3)`` over the intervals of ``grid``:
    task ``x, xd, xdd``; joints ``q, qd, qdd``; absolute link angles ``theta`` (q1, q1 + q2,
    phi) and angular velocities ``omega`` (qd1, qd1 + qd2, phidot), which the dynamics uses
    for tighter enclosures."""

    grid: SuperimposedGrid
    x: Interval
    xd: Interval
    xdd: Interval
    q: Interval
    qd: Interval
    qdd: Interval
    theta: Interval
    omega: Interval

    @property
    def valid(self) -> np.ndarray:
        """Per interval: every bound finite (box reachable, away from the singularity)."""
        ok = np.ones(self.grid.n_intervals, bool)
        for v in (self.q, self.qd, self.qdd):
            ok &= np.all(np.isfinite(v.lo) & np.isfinite(v.hi), axis=-1)
        return ok


def joint_space_bounds(link_lengths, elbow_sign: int, task: TaskBounds):
    """Eq. 26 for the 3R arm: ``([q], [qd], [qdd], [theta], [omega])`` from task bounds."""
    x, xd, xdd = task.x, task.xd, task.xdd
    if kernels.compiled() and kinematic_kernels.supports_joint_space(link_lengths, x, xd, xdd):
        return kinematic_kernels.joint_space_bounds(link_lengths, elbow_sign, x, xd, xdd)
    xc = x.mid
    k = x.shape[0]
    # the box and its centre (a degenerate box) in one call
    both = inverse_kinematics_interval(link_lengths, elbow_sign, ia.concatenate([x, Interval(xc)]))
    q_naive, qc = both[:k], both[k:]
    phi = x[..., 2]
    jn = jacobian_inverse_interval(link_lengths, q_naive, phi)
    # mean-value form: q(x) in q(x_c) + [J^-1]([q]) ([x] - x_c)
    q_mv = qc + ia.matvec(jn.jinv, x - xc)
    q = q_naive.intersect(q_mv)
    q = Interval(np.where(np.isnan(q_naive.lo), np.nan, q.lo), np.where(np.isnan(q_naive.hi), np.nan, q.hi))
    j = jacobian_inverse_interval(link_lengths, q, phi)
    qd = ia.matvec(j.jinv, xd)
    w2 = (j.row_w2 * xd).sum(axis=-1)
    omega = ia.stack([qd[..., 0], w2.intersect(qd[..., 0] + qd[..., 1]), xd[..., 2]], axis=-1)
    theta = ia.stack([q[..., 0], (q[..., 0] + q[..., 1]).intersect(phi - q[..., 2]), phi], axis=-1)
    a = xdd - jdot_qdot_interval(link_lengths, theta, omega)
    qdd = ia.matvec(j.jinv, a)
    return q, qd, qdd, theta, omega


def as_piecewise_polynomial(x) -> PiecewisePolynomial:
    """Any object with ``breakpoints`` and ``coeffs`` in the shared normalised power form
    (e.g. ``deformation.Deformation``) as a :class:`PiecewisePolynomial`."""
    return x if isinstance(x, PiecewisePolynomial) else PiecewisePolynomial(x.breakpoints, x.coeffs)


def kinematic_bounds(
    arm, original, x_s, offset=None, extra_grids=(), original_mode: str = "precomputed", subdivisions: int = 0
) -> KinematicBounds:
    """Everything of Sec. IV-C1 for one deformed motion ``x_d = x_o + delta_x_i + x_s``.

    ``arm``: a ``PlanarArm`` (``cell.kinematics()``: link lengths ``l``, ``elbow_sign``);
    ``original``: :class:`OriginalBounds` (precomputed, eq. 19) or the original
    :class:`PiecewisePolynomial`; ``x_s``: the spline part, anything with ``breakpoints`` and
    ``coeffs`` (a :class:`PiecewisePolynomial` or a ``deformation.Deformation``);
    ``offset``: delta_x_i; default: ``x_s.offset`` if it has one, else none;
    ``extra_grids``: further grids to superimpose (e.g. ``equitemporal_grid(...)``).
    """
    if offset is None:
        offset = getattr(x_s, "offset", None)
    x_s = as_piecewise_polynomial(x_s)
    traj = original.trajectory if isinstance(original, OriginalBounds) else original
    grid = superimposed_grid(traj.breakpoints, x_s.breakpoints, *extra_grids)
    task = task_space_bounds(grid, original, x_s, offset, original_mode, subdivisions)
    q, qd, qdd, theta, omega = joint_space_bounds(arm.l, arm.elbow_sign, task)
    return KinematicBounds(grid, task.x, task.xd, task.xdd, q, qd, qdd, theta, omega)

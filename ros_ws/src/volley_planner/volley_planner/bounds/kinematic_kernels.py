"""Compiled per-interval kinematic bounds (eqs. 19, 22-26): the loops behind
:func:`volley_planner.bounds.kinematic_bounds.task_space_bounds` and
:func:`~volley_planner.bounds.kinematic_bounds.joint_space_bounds` when
``volley_common.kernels.compiled()``.

What is compiled, per interval ``k`` of the superimposed grid (Fig. 4):

- :func:`restricted_kernel`: eq. 25 for the restricted pieces (``bernstein_bounds`` with
  ``s0, s1``, no subdivision): the window ``[s0, s1]`` of the containing piece, its
  restriction matrix ``T``, the control points of ``P_{l-r} T a^(r)`` (eq. 22) of orders
  ``r = 0, 1, 2`` with the a-priori error bound of ``_restricted_bounds``, and their hull;
  for ``x_s`` and, with ``original_mode="restrict"``, for the original pieces;
- :func:`task_sum_kernel`: eq. 24, ``[x_o] + [x_s] (+ delta_x_i)`` with the eq. 19 bounds of
  the original intervals looked up (``"precomputed"``) or restricted (``"restrict"``);
- :func:`joint_kernel`: eq. 26, the interval IK of the 3R arm tightened by its mean-value
  form, the interval ``J^-1``, ``[qd] = [J^-1][xd]``, ``[Jdot qd]`` in the absolute angles and
  ``[qdd] = [J^-1]([xdd] - [Jdot qd])``, with ``theta`` and ``omega``.

Why numba: the numpy reference spends its time in the per-call overhead of thousands of
small array operations on ~100-350 intervals; one compiled loop over the intervals does
the same arithmetic in scalar registers. ``@njit(cache=True)`` needs no compiler on the
target and keeps the numpy semantics of IEEE double arithmetic (``fastmath=False``,
``error_model="numpy"``: 1/0 is inf, not an exception).

Soundness: every operation is the scalar form of the one in
:mod:`volley_planner.bounds.intervals` and :mod:`volley_planner.bounds.bernstein`, in the
same order: end points moved outwards by ``|x| eps + 5e-324`` (``_down``/``_up``), partial
sums of 3-term sums rounded outwards, constant matrix products with their
``gamma_{n+2} |A| mag(x)`` bound, elementary functions widened by the same margins;
``min``/``max`` propagate NaN as ``np.minimum``/``np.maximum`` do, so unreachable or
singular boxes come out NaN/inf exactly where the numpy code's do. What the numpy code
evaluates twice on the same arguments is evaluated once here, with the same value: cos and
sin of ``theta`` (those of q1, q1 + q2 and phi in the last ``J^-1`` and the IK), the
arm's stationary points of ``beta``, both end points of a degenerate interval (the IK's
centre); the exact zero terms of the sparse ``J^-1`` numerator map are skipped (a NaN
entry still makes every numerator NaN, as numpy's dense product does), and so are the
zero-padded terms of the Bernstein products, whose summation order may differ from numpy's
matmul (covered by the same a-priori gamma bound, valid for any order). The tests
(``test_kernels_kinematic.py``) check containment of sampled true values and that the
compiled bounds are never looser than numpy's.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from numba import njit

from volley_planner.bounds.bernstein import PiecewisePolynomial, _stacked_orders
from volley_planner.bounds.intervals import EPS, Interval, _new

ORDERS = (0, 1, 2)
_ETA = 5e-324
_TINY = float(np.finfo(float).tiny)
_PI = math.pi
_HALF = 0.5 * math.pi
_TWO_PI = 2.0 * math.pi
_NAN = math.nan
_INF = math.inf
_JIT = dict(cache=True, fastmath=False, error_model="numpy")


# ---------------------------------------------------------------------- scalar intervals
@njit(**_JIT)
def _mn(a, b):
    """``np.minimum``: NaN if either is NaN."""
    if a < b:
        return a
    if b <= a:
        return b
    return a + b


@njit(**_JIT)
def _mx(a, b):
    """``np.maximum``: NaN if either is NaN."""
    if a > b:
        return a
    if b >= a:
        return b
    return a + b


@njit(**_JIT)
def _down(x):
    d = abs(x) * EPS
    d += _ETA
    return x - d


@njit(**_JIT)
def _up(x):
    d = abs(x) * EPS
    d += _ETA
    d += x
    return d


@njit(**_JIT)
def _add(al, ah, bl, bh):
    return _down(al + bl), _up(ah + bh)


@njit(**_JIT)
def _sub(al, ah, bl, bh):
    return _down(al - bh), _up(ah - bl)


@njit(**_JIT)
def _mul(al, ah, bl, bh):
    p1, p2, p3, p4 = al * bl, al * bh, ah * bl, ah * bh
    return _down(_mn(_mn(p1, p2), _mn(p3, p4))), _up(_mx(_mx(p1, p2), _mx(p3, p4)))


@njit(**_JIT)
def _mul_array(lo, hi, o):
    """``Interval * ndarray`` (any sign of ``o``)."""
    a, b = lo * o, hi * o
    return _down(_mn(a, b)), _up(_mx(a, b))


@njit(**_JIT)
def _sqr(lo, hi):
    a, b = lo * lo, hi * hi
    low = 0.0 if (lo <= 0 and hi >= 0) else _down(_mn(a, b))
    return low, _up(_mx(a, b))


@njit(**_JIT)
def _reciprocal(lo, hi):
    if lo <= 0 and hi >= 0:
        return -_INF, _INF
    return _down(1.0 / hi), _up(1.0 / lo)


@njit(**_JIT)
def _cos(a, b):
    """``intervals.cos``: end points, +-1 at the multiples of pi inside, widened."""
    ca = math.cos(a)
    cb = ca if b == a else math.cos(b)  # a degenerate interval (the IK's centre)
    lo, hi = _mn(ca, cb), _mx(ca, cb)
    has_max = np.ceil(a / _TWO_PI) * _TWO_PI <= b
    has_min = np.ceil((a - _PI) / _TWO_PI) * _TWO_PI + _PI <= b
    full = (b - a) >= _TWO_PI
    if has_max or full:
        hi = 1.0
    if has_min or full:
        lo = -1.0
    m = 8.0 * EPS * (1.0 + _mx(abs(a), abs(b)))
    return _mx(lo - m, -1.0), _mn(hi + m, 1.0)


@njit(**_JIT)
def _arccos(lo, hi):
    bad = lo > 1.0 or hi < -1.0
    cl, ch = _mn(_mx(lo, -1.0), 1.0), _mn(_mx(hi, -1.0), 1.0)
    m = 16.0 * EPS
    if bad:
        return _NAN, _NAN
    return _mx(math.acos(ch) - m, 0.0), _mn(math.acos(cl) + m, _PI)


@njit(**_JIT)
def _atan2(yl, yh, xl, xh):
    if xl <= 0 and yl <= 0 and yh >= 0:  # origin inside or the cut crossed
        return -_PI, _PI
    m = 16.0 * EPS
    if yl == yh and xl == xh:  # a point (the IK's centre)
        c1 = math.atan2(yl, xl)
        return _mn(c1, c1) - m, _mx(c1, c1) + m
    c1, c2, c3, c4 = math.atan2(yl, xl), math.atan2(yl, xh), math.atan2(yh, xl), math.atan2(yh, xh)
    return _mn(_mn(c1, c2), _mn(c3, c4)) - m, _mx(_mx(c1, c2), _mx(c3, c4)) + m


@njit(**_JIT)
def _matvec(al, ah, vl, vh, ol, oh):
    """``intervals.matvec`` of a row-major 3x3 ``[A]`` (9,) and ``[v]`` (3,) into ``[o]``:
    products rounded outwards, then ``Interval.sum`` (partial sums rounded outwards)."""
    for i in range(3):
        lo, hi = _mul(al[3 * i], ah[3 * i], vl[0], vh[0])
        for j in range(1, 3):
            pl, ph = _mul(al[3 * i + j], ah[3 * i + j], vl[j], vh[j])
            lo, hi = _down(lo + pl), _up(hi + ph)
        ol[i], oh[i] = lo, hi


# ---------------------------------------------------------------------- eq. 25
@lru_cache(maxsize=None)
def _bernstein_constants(degree: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Writable contiguous copies of ``bernstein._stacked_orders(degree, ORDERS)``:
    ``P_{l-r}`` padded ``(R, l+1, l+1)``, the factors of ``power_derivative`` ``(R, l+1)``,
    the error factors ``(R,)``, and ``C(n, m)`` as ``[m, n]``."""
    pad, coef, _, deriv = _stacked_orders(int(degree), ORDERS)
    n = degree + 1
    fac = np.zeros((len(ORDERS), n))
    for i, r in enumerate(ORDERS):
        for m in range(n - r):
            fac[i, m] = deriv[i, m, m + r]
    binom = np.array([[math.comb(c, r) for c in range(n)] for r in range(n)], float)
    return np.array(pad), fac, np.array(coef).reshape(-1), binom


@njit(**_JIT)
def restricted_kernel(coeffs, breakpoints, times, index, pad, fac, coef, binom, out):
    """Eq. 25 on the restricted pieces, for every interval ``k`` of ``times (K+1,)``: piece
    ``index[k]`` of ``coeffs (P, l+1, d)`` restricted to ``[times[k], times[k+1]]``; orders
    0, 1, 2 into ``out (3, 2, K, d)`` (lo, hi). The port of ``kinematic_bounds._local_window``
    and ``bernstein._restricted_bounds`` (one loop; splitting it would pass T and the
    products between functions)."""
    n_c, dim = coeffs.shape[1], coeffs.shape[2]
    t = np.zeros((n_c, n_c))
    pt = np.zeros((n_c, n_c))
    ar = np.zeros((n_c, dim))
    s0p = np.ones(n_c)
    hp = np.ones(n_c)
    for k in range(index.size):
        i = index[k]
        h = breakpoints[i + 1] - breakpoints[i]
        s0 = _mx((times[k] - breakpoints[i]) / h - 4 * EPS, 0.0)
        s1 = _mn((times[k + 1] - breakpoints[i]) / h + 4 * EPS, 1.0)
        inv_h = 1.0 / h
        hh = s1 - s0
        for m in range(1, n_c):  # the power tables s0**pw, H**pw (x**0, x**1 exact)
            s0p[m] = s0 if m == 1 else s0 ** float(m)
            hp[m] = hh if m == 1 else hh ** float(m)
        for m in range(n_c):  # T[m, n] = C(n, m) s0^(n-m) H^m, n >= m
            for n in range(m, n_c):
                t[m, n] = (binom[m, n] * s0p[n - m]) * hp[m]
        for ri in range(3):
            r = ri
            nr = n_c - r
            scale = 1.0 if r == 0 else (inv_h if r == 1 else inv_h * inv_h)
            for m in range(nr):
                for d in range(dim):
                    ar[m, d] = (fac[ri, m] * coeffs[i, m + r, d]) * scale
            for j in range(nr):  # pt = P_{l-r} T (P lower, T upper triangular)
                for m in range(nr):
                    s = 0.0
                    for q in range(min(j, m) + 1):
                        s += pad[ri, j, q] * t[q, m]
                    pt[j, m] = s
            for d in range(dim):
                lo, hi = _INF, -_INF
                for j in range(nr):
                    c = 0.0
                    a = 0.0
                    for m in range(nr):
                        c += pt[j, m] * ar[m, d]
                        a += pt[j, m] * abs(ar[m, d])
                    e = _up(coef[ri] * a)
                    lo, hi = _mn(lo, c - e), _mx(hi, c + e)
                out[ri, 0, k, d] = _down(lo)
                out[ri, 1, k, d] = _up(hi)


def _f64(a) -> np.ndarray:
    """``a`` as a writable C-contiguous float64 array (the kernels' one signature)."""
    if isinstance(a, np.ndarray) and a.dtype == np.float64 and a.flags.c_contiguous and a.flags.writeable:
        return a
    return np.array(a, dtype=np.float64, order="C")


def _i64(a) -> np.ndarray:
    if isinstance(a, np.ndarray) and a.dtype == np.int64 and a.flags.c_contiguous and a.flags.writeable:
        return a
    return np.array(a, dtype=np.int64, order="C")


def restricted_bounds(pp, times, index) -> np.ndarray:
    """``(3, 2, K, d)``: ``bernstein_bounds`` of orders 0, 1, 2 of the pieces ``index (K,)``
    of ``pp`` (``breakpoints``, ``coeffs``) restricted to the intervals of ``times (K+1,)``."""
    coeffs = _f64(pp.coeffs)
    out = np.empty((3, 2, len(index), coeffs.shape[2]))
    restricted_kernel(
        coeffs, _f64(pp.breakpoints), _f64(times), _i64(index), *_bernstein_constants(coeffs.shape[1] - 1), out
    )
    return out


# ---------------------------------------------------------------------- eq. 24
@njit(**_JIT)
def task_sum_kernel(oxl, oxh, ovl, ovh, oal, oah, oindex, bs, offset, has_offset, out):
    """Eq. 24: ``[x_o]`` (row ``oindex[k]`` of the original bounds) ``+ [x_s]`` (``bs``,
    ``(3, 2, K, d)``), plus ``offset`` on the position if ``has_offset``; into ``out``."""
    for k in range(oindex.size):
        i = oindex[k]
        for d in range(bs.shape[3]):
            lo, hi = _add(oxl[i, d], oxh[i, d], bs[0, 0, k, d], bs[0, 1, k, d])
            if has_offset:
                lo, hi = _down(lo + offset[d]), _up(hi + offset[d])
            out[0, 0, k, d], out[0, 1, k, d] = lo, hi
            out[1, 0, k, d], out[1, 1, k, d] = _add(ovl[i, d], ovh[i, d], bs[1, 0, k, d], bs[1, 1, k, d])
            out[2, 0, k, d], out[2, 1, k, d] = _add(oal[i, d], oah[i, d], bs[2, 0, k, d], bs[2, 1, k, d])


def supports_task_space(original, x_s, offset, original_mode: str, subdivisions: int) -> bool:
    """Whether :func:`task_space_bounds` covers these arguments (else: the numpy path)."""
    if subdivisions or original_mode not in ("precomputed", "restrict"):
        return False
    traj = original if isinstance(original, PiecewisePolynomial) else original.trajectory
    pieces = [x_s.coeffs] + ([traj.coeffs] if original_mode == "restrict" else [])
    if any(np.ndim(c) != 3 or np.shape(c)[1] < 3 for c in pieces):  # orders 0..2 <= degree
        return False
    return offset is None or np.ndim(offset) <= 1


def task_space_bounds(grid, original, x_s, offset, original_mode: str) -> tuple[Interval, Interval, Interval]:
    """Compiled :func:`~volley_planner.bounds.kinematic_bounds.task_space_bounds` (eq. 24,
    ``subdivisions=0``): ``([x_d], [xd_d], [xdd_d])``, each ``Interval (K, d)``."""
    times = grid.times
    bs = restricted_bounds(x_s, times, grid.deformation_index)
    k, dim = bs.shape[2], bs.shape[3]
    pp = isinstance(original, PiecewisePolynomial)
    if original_mode == "restrict":
        bo = restricted_bounds(original if pp else original.trajectory, times, grid.original_index)
        parts = (bo[0, 0], bo[0, 1], bo[1, 0], bo[1, 1], bo[2, 0], bo[2, 1])
        oindex = np.arange(k, dtype=np.int64)
    else:  # eq. 19 of the whole original intervals (precomputed, or here for a bare x_o)
        ivs = original.bounds(ORDERS, 0) if pp else (original.bounds.x, original.bounds.xd, original.bounds.xdd)
        parts = tuple(_f64(a) for iv in ivs for a in (iv.lo, iv.hi))
        oindex = _i64(grid.original_index)
    off = np.zeros(dim) if offset is None else _f64(np.broadcast_to(np.asarray(offset, float), (dim,)))
    out = np.empty((3, 2, k, dim))
    task_sum_kernel(*parts, oindex, bs, off, offset is not None, out)
    return _new(out[0, 0], out[0, 1]), _new(out[1, 0], out[1, 1]), _new(out[2, 0], out[2, 1])


# ---------------------------------------------------------------------- eq. 26
@njit(**_JIT)
def _beta(l1, l2, a):
    return math.atan2(l2 * math.sin(a), l1 + l2 * math.cos(a))


@njit(**_JIT)
def _stationary_points(l1, l2):
    """``(q_s, beta(q_s), beta(-q_s))``, ``cos q_s = -l2 / l1``, of
    :func:`_shoulder_offset_angle` (the same per arm; NaN if ``l2 >= l1``: none)."""
    if not l2 < l1:
        return _NAN, _NAN, _NAN
    qs = math.acos(-l2 / l1)
    return qs, _beta(l1, l2, qs), _beta(l1, l2, -qs)


@njit(**_JIT)
def _shoulder_offset_angle(l1, l2, q2l, q2h, stat):
    """``kinematic_bounds._shoulder_offset_angle``: range of ``beta(q2)`` over ``[q2]``;
    ``stat``: :func:`_stationary_points`."""
    v0 = _beta(l1, l2, q2l)
    v1 = v0 if q2h == q2l else _beta(l1, l2, q2h)
    lo, hi = _mn(v0, v1), _mx(v0, v1)
    qs = stat[0]
    if l2 < l1:
        for c, vc in ((qs, stat[1]), (-qs, stat[2])):
            v = vc if (q2l <= c and c <= q2h) else v0
            lo, hi = _mn(lo, v), _mx(hi, v)
    m = 32 * EPS
    return lo - m, hi + m


@njit(**_JIT)
def _inverse_kinematics(l, elbow_sign, xl, xh, ql, qh, stat, cs):
    """``kinematic_bounds.inverse_kinematics_interval`` of the box ``[xl, xh]`` (3,) into
    ``[ql, qh]`` (3,): wrist point, ``q2 = +-arccos(c2)``, ``q1``, ``q3``; NaN if unreachable.
    ``stat``: :func:`_stationary_points` of the arm; ``cs (4,)``: out, ``[cos phi], [sin phi]``."""
    l1, l2, l3 = l[0], l[1], l[2]
    cl, ch = _cos(xl[2], xh[2])
    sl, sh = _cos(xl[2] - _HALF, xh[2] - _HALF)
    cs[0], cs[1], cs[2], cs[3] = cl, ch, sl, sh
    wxl, wxh = _sub(xl[0], xh[0], _down(cl * l3), _up(ch * l3))
    wyl, wyh = _sub(xl[1], xh[1], _down(sl * l3), _up(sh * l3))
    l1s, l2s = l1 * l1, l2 * l2
    ax, bx = _sqr(wxl, wxh)
    ay, by = _sqr(wyl, wyh)
    nl, nh = _add(ax, bx, ay, by)
    nl, nh = _sub(nl, nh, _down(l1s), _up(l1s))
    nl, nh = _sub(nl, nh, _down(l2s), _up(l2s))
    nl, nh = _down(nl / l1), _up(nh / l1)
    nl, nh = _down(nl / l2), _up(nh / l2)
    c2l, c2h = _down(nl * 0.5), _up(nh * 0.5)
    q2l, q2h = _arccos(c2l, c2h)
    if elbow_sign <= 0:
        q2l, q2h = -q2h, -q2l
    al, ah = _atan2(wyl, wyh, wxl, wxh)
    bl, bh = _shoulder_offset_angle(l1, l2, q2l, q2h, stat)
    q1l, q1h = _sub(al, ah, bl, bh)
    q3l, q3h = _sub(xl[2], xh[2], q1l, q1h)
    q3l, q3h = _sub(q3l, q3h, q2l, q2h)
    if c2l > 1.0 or c2h < -1.0:
        q1l = q1h = q2l = q2h = q3l = q3h = _NAN
    ql[0], ql[1], ql[2] = q1l, q2l, q3l
    qh[0], qh[1], qh[2] = q1h, q2h, q3h


@njit(**_JIT)
def _jacobian_inverse(l, ql, qh, pl, ph, ap, an, aabs, g, vl, vh, jl, jh, rl, rh):
    """``kinematic_bounds.jacobian_inverse_interval`` over ``[q]`` with ``phi = [pl, ph]``:
    ``[J^-1]`` row-major into ``jl, jh`` (9,) and the ``w2`` row into ``rl, rh`` (3,);
    ``ap, an, aabs (6, 9), g``: its ``LinearMap`` of the numerators; ``vl, vh (6,)`` scratch."""
    l1, l2 = l[0], l[1]
    a12l, a12h = _add(ql[0], qh[0], ql[1], qh[1])
    q23l, q23h = _add(ql[1], qh[1], ql[2], qh[2])
    bl, bh = _sub(pl, ph, ql[0], qh[0])
    q23l, q23h = _mx(q23l, bl), _mn(q23h, bh)
    bl, bh = _sub(pl, ph, ql[2], qh[2])
    a12l, a12h = _mx(a12l, bl), _mn(a12h, bh)
    vl[0], vh[0] = _cos(ql[0], qh[0])  # c1, s1, c12, s12, s3, s23
    vl[1], vh[1] = _cos(ql[0] - _HALF, qh[0] - _HALF)
    vl[2], vh[2] = _cos(a12l, a12h)
    vl[3], vh[3] = _cos(a12l - _HALF, a12h - _HALF)
    vl[4], vh[4] = _cos(ql[2] - _HALF, qh[2] - _HALF)
    vl[5], vh[5] = _cos(q23l - _HALF, q23h - _HALF)
    s2l, s2h = _cos(ql[1] - _HALF, qh[1] - _HALF)
    nan_in = False  # numpy's dense product: a NaN entry makes every numerator NaN
    for j in range(6):
        nan_in |= math.isnan(vl[j]) or math.isnan(vh[j])
    for row in range(3):
        o = l1 if row == 0 else (l1 * l2 if row == 1 else l2)
        dl, dh = _mul_array(s2l, s2h, o)
        m = 4 * EPS * _mx(abs(dl), abs(dh))  # widen(relative=4 eps)
        dl, dh = _reciprocal(_down(dl - m), _up(dh + m))
        dl, dh = _mul_array(dl, dh, -1.0 if row == 1 else 1.0)
        for col in range(3):
            e = 3 * row + col
            lo, lo2, hi, hi2, err = 0.0, 0.0, 0.0, 0.0, 0.0
            for j in range(6):  # LinearMap: lo = x.lo @ ap + x.hi @ an, ... (the zero
                if aabs[j, e] != 0.0:  # terms of the sparse map are exact zeros)
                    lo += vl[j] * ap[j, e]
                    lo2 += vh[j] * an[j, e]
                    hi += vh[j] * ap[j, e]
                    hi2 += vl[j] * an[j, e]
                    err += _mx(abs(vl[j]), abs(vh[j])) * aabs[j, e]
            err = g * err + 4 * _TINY
            if nan_in:
                lo = hi = _NAN
            jl[e], jh[e] = _mul(_down((lo + lo2) - err), _up((hi + hi2) + err), dl, dh)
    for col in range(3):
        rl[col], rh[col] = -jh[6 + col], -jl[6 + col]
    for e in range(9):  # + e33
        one = 1.0 if e == 8 else 0.0
        jl[e], jh[e] = _down(jl[e] + one), _up(jh[e] + one)


@njit(**_JIT)
def _jdot_qdot(l, cl, ch, sl, sh, wl, wh):
    """``kinematic_bounds.jdot_qdot_interval`` from ``[cos theta_i], [sin theta_i]`` (3,) and
    ``[omega]``: ``(-sum l_i cos(theta_i) w_i^2, -sum l_i sin(theta_i) w_i^2)`` as
    ``(axl, axh, ayl, ayh)``."""
    axl = axh = ayl = ayh = 0.0
    for i in range(3):
        w2l, w2h = _sqr(wl[i], wh[i])
        w2l, w2h = _mul_array(w2l, w2h, l[i])
        pcl, pch = _mul(cl[i], ch[i], w2l, w2h)
        psl, psh = _mul(sl[i], sh[i], w2l, w2h)
        if i == 0:
            axl, axh, ayl, ayh = pcl, pch, psl, psh
        else:
            axl, axh = _down(axl + pcl), _up(axh + pch)
            ayl, ayh = _down(ayl + psl), _up(ayh + psh)
    return -axh, -axl, -ayh, -ayl


@njit(**_JIT)
def joint_kernel(l, elbow_sign, xl_, xh_, vl_, vh_, al_, ah_, ap, an, aabs, g, out):
    """Eq. 26 per interval ``k``: from the task bounds ``[x], [xd], [xdd]`` (each lo, hi
    ``(K, 3)``) into ``out (5, 2, K, 3)`` = ``[q], [qd], [qdd], [theta], [omega]`` (lo, hi), as
    ``kinematic_bounds.joint_space_bounds`` (one loop over the steps of eq. 26 in order; the
    steps are the functions above)."""
    s = np.empty((22, 9))  # scratch rows
    xl, xh, xcl, xch, dl, dh, qnl, qnh, qcl, qch = s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8], s[9]
    jl, jh, rl, rh, ql, qh, tl, th, wl, wh = s[10], s[11], s[12], s[13], s[14], s[15], s[16], s[17], s[18], s[19]
    cs, cs_c = s[20], s[21]
    cv = np.empty((2, 6))
    cth = np.empty((4, 3))  # [cos theta], [sin theta]
    stat = _stationary_points(l[0], l[1])
    for k in range(xl_.shape[0]):
        for i in range(3):
            xl[i], xh[i] = xl_[k, i], xh_[k, i]
            xcl[i] = xch[i] = 0.5 * (xl[i] + xh[i])
            dl[i], dh[i] = _down(xl[i] - xcl[i]), _up(xh[i] - xcl[i])
        pl, ph = xl[2], xh[2]
        _inverse_kinematics(l, elbow_sign, xl, xh, qnl, qnh, stat, cs)
        _inverse_kinematics(l, elbow_sign, xcl, xch, qcl, qch, stat, cs_c)
        _jacobian_inverse(l, qnl, qnh, pl, ph, ap, an, aabs, g, cv[0], cv[1], jl, jh, rl, rh)
        _matvec(jl, jh, dl, dh, ql, qh)  # mean-value form: q(x_c) + [J^-1]([x] - x_c)
        for i in range(3):
            lo, hi = _add(qcl[i], qch[i], ql[i], qh[i])
            ql[i] = _NAN if math.isnan(qnl[i]) else _mx(qnl[i], lo)
            qh[i] = _NAN if math.isnan(qnh[i]) else _mn(qnh[i], hi)
        _jacobian_inverse(l, ql, qh, pl, ph, ap, an, aabs, g, cv[0], cv[1], jl, jh, rl, rh)
        for i in range(3):
            xl[i], xh[i] = vl_[k, i], vh_[k, i]
        _matvec(jl, jh, xl, xh, wl, wh)  # [qd]
        for i in range(3):
            out[0, 0, k, i], out[0, 1, k, i], out[1, 0, k, i], out[1, 1, k, i] = ql[i], qh[i], wl[i], wh[i]
        w2l, w2h = _mul(rl[0], rh[0], xl[0], xh[0])
        for i in range(1, 3):
            pl2, ph2 = _mul(rl[i], rh[i], xl[i], xh[i])
            w2l, w2h = _down(w2l + pl2), _up(w2h + ph2)
        lo, hi = _add(wl[0], wh[0], wl[1], wh[1])
        wl[1], wh[1] = _mx(w2l, lo), _mn(w2h, hi)
        wl[2], wh[2] = xl[2], xh[2]
        lo, hi = _add(ql[0], qh[0], ql[1], qh[1])
        bl, bh = _sub(pl, ph, ql[2], qh[2])
        tl[0], th[0], tl[1], th[1], tl[2], th[2] = ql[0], qh[0], _mx(lo, bl), _mn(hi, bh), pl, ph
        # cos/sin of theta: the same intervals as c1, s1, c12, s12 of the last J^-1 and
        # cos/sin phi of the IK, so the same values (no new evaluation)
        cth[0, 0], cth[1, 0], cth[2, 0], cth[3, 0] = cv[0, 0], cv[1, 0], cv[0, 1], cv[1, 1]
        cth[0, 1], cth[1, 1], cth[2, 1], cth[3, 1] = cv[0, 2], cv[1, 2], cv[0, 3], cv[1, 3]
        cth[0, 2], cth[1, 2], cth[2, 2], cth[3, 2] = cs[0], cs[1], cs[2], cs[3]
        axl, axh, ayl, ayh = _jdot_qdot(l, cth[0], cth[1], cth[2], cth[3], wl, wh)
        xl[0], xh[0] = _sub(al_[k, 0], ah_[k, 0], axl, axh)
        xl[1], xh[1] = _sub(al_[k, 1], ah_[k, 1], ayl, ayh)
        xl[2], xh[2] = _sub(al_[k, 2], ah_[k, 2], 0.0, 0.0)
        _matvec(jl, jh, xl, xh, dl, dh)  # [qdd]
        for i in range(3):
            out[2, 0, k, i], out[2, 1, k, i] = dl[i], dh[i]
            out[3, 0, k, i], out[3, 1, k, i] = tl[i], th[i]
            out[4, 0, k, i], out[4, 1, k, i] = wl[i], wh[i]


def supports_joint_space(link_lengths, x: Interval, xd: Interval, xdd: Interval) -> bool:
    """Whether :func:`joint_space_bounds` covers the task bounds (else: the numpy path)."""
    return np.shape(link_lengths) == (3,) and all(v.lo.ndim == 2 and v.lo.shape[1] == 3 for v in (x, xd, xdd))


def joint_space_bounds(link_lengths, elbow_sign: int, x: Interval, xd: Interval, xdd: Interval) -> tuple:
    """Compiled :func:`~volley_planner.bounds.kinematic_bounds.joint_space_bounds` (eq. 26):
    ``([q], [qd], [qdd], [theta], [omega])``, each ``Interval (K, 3)``."""
    from volley_planner.bounds import kinematic_bounds as kb  # the arm's cached constant map

    lv = _f64(link_lengths)
    lin = kb._jinv_numerator_map(float(lv[0]), float(lv[1]), float(lv[2]))
    out = np.empty((5, 2, x.lo.shape[0], 3))
    args = (_f64(v) for iv in (x, xd, xdd) for v in (iv.lo, iv.hi))
    joint_kernel(lv, int(elbow_sign), *args, lin.ap, lin.an, lin.aabs, float(lin.g), out)
    return tuple(_new(out[i, 0], out[i, 1]) for i in range(5))


# ---------------------------------------------------------------------- start-up
def warm_up() -> int:
    """Run every kernel of this module once on tiny inputs (compiles them, or loads numba's
    on-disk cache) with the argument types of the planner's calls; returns how many ran."""
    from types import SimpleNamespace

    pp = PiecewisePolynomial([0.0, 0.5, 1.0], np.tile(np.linspace(0.1, 0.4, 4)[None, :, None], (2, 1, 3)))
    grid = SimpleNamespace(times=np.array([0.0, 0.25, 0.5, 1.0]), original_index=np.array([0, 0, 1]))
    grid.deformation_index = grid.original_index
    x, xd, xdd = task_space_bounds(grid, pp, pp, None, "restrict")  # restricted_kernel, task_sum_kernel
    c = np.array([[1.0, 0.5, 0.3]])
    joint_space_bounds(np.array([0.6, 0.5, 0.2]), 1, Interval(c - 0.01, c + 0.01), xd[:1], xdd[:1])
    return 3

"""Compiled interval dynamics of the 3R arm (eq. 21) and the eigenvalue/inverse enclosures of
[M] (eqs. 31, 38-39): loops over the K intervals of a grid, compiled with numba.

What: ``[M]([q])`` (``ArmDynamics.mass_matrix_interval``), ``[N]([q], [qd])`` with the
absolute angles/velocities given (``ArmDynamics.nonlinear_interval``: Coriolis, gravity,
friction), the Rohn enclosure of the eigenvalues of [M] (eq. 39,
``intervals.rohn_eigenvalue_bounds`` with its diagonally scaled form) and
``adj([M]) / det([M])`` (eq. 31, ``torque_bounds.inverse_mass_matrix_adj_det``).

Why numba: the numpy versions cost a few dozen numpy calls each on arrays of ~100-350
intervals of 3 or 9 entries, i.e. per-call overhead; one compiled loop over the intervals does
the same arithmetic in scalars (``@njit(cache=True)``: machine code cached on disk, no
compiler needed at run time).

Rounding is the numpy code's (:mod:`intervals`): every inexact end point is moved outwards by
``|x| eps + eta``; the point-matrix products (``LinearMap``) add the same a-priori bound
``gamma_{n+2} |A| mag(x)``; ``cos`` is widened by ``8 eps (1 + max|x|)``. The expressions are
the numpy ones, term by term, so the enclosures agree up to a few ulps. NaN propagates as in
numpy (``mn``/``mx`` below), so invalid boxes stay invalid.

Dynamics parameters are passed as one float64 vector (``ArmDynamics.kernel_parameters``):
alpha (0:3), beta (3:6), gamma (6:9), armature (9:12), viscous (12:15), Coulomb (15:18),
gravity (18:20), has-Coulomb flag (20), the constants of M's entries (21:27).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numba.extending import register_jitable

EPS = float(np.finfo(float).eps)
ETA = 5e-324
TINY = float(np.finfo(float).tiny)
HALF_PI = 0.5 * np.pi
TWO_PI = 2.0 * np.pi


def gamma(n: int) -> float:
    """Higham's gamma_n = n u / (1 - n u), u = eps / 2 (as ``intervals._gamma``)."""
    u = EPS / 2
    return n * u / (1 - n * u)


G5 = gamma(5)  # LinearMap with 3 columns
G8 = gamma(8)  # LinearMap with 6 columns

_JIT = dict(cache=True, fastmath=False, nogil=True, error_model="numpy")
#: the row and scalar helpers: compiled into the kernels that call them (no dispatcher of
#: their own, so every dispatcher here is an entry kernel with one signature)
inner = register_jitable(fastmath=False, error_model="numpy")


# ---------------------------------------------------------------------- scalar intervals
@inner
def dn(x):
    return x - (abs(x) * EPS + ETA)


@inner
def up(x):
    return x + (abs(x) * EPS + ETA)


@inner
def mn(a, b):
    """``np.minimum`` (NaN propagates)."""
    return a if (a < b or a != a) else b


@inner
def mx(a, b):
    """``np.maximum`` (NaN propagates)."""
    return a if (a > b or a != a) else b


@inner
def mag(lo, hi):
    return mx(abs(lo), abs(hi))


@inner
def iadd(al, ah, bl, bh):
    return dn(al + bl), up(ah + bh)


@inner
def isub(al, ah, bl, bh):
    return dn(al - bh), up(ah - bl)


@inner
def imul(al, ah, bl, bh):
    p1, p2, p3, p4 = al * bl, al * bh, ah * bl, ah * bh
    return dn(mn(mn(p1, p2), mn(p3, p4))), up(mx(mx(p1, p2), mx(p3, p4)))


@inner
def imul_s(lo, hi, c):
    """Interval times a point (numpy's array branch of ``Interval.__mul__``)."""
    a, b = lo * c, hi * c
    return dn(mn(a, b)), up(mx(a, b))


@inner
def isqr(lo, hi):
    a, b = lo * lo, hi * hi
    low = 0.0 if (lo <= 0 and hi >= 0) else dn(mn(a, b))
    return low, up(mx(a, b))


@inner
def icos(a, b):
    """``intervals.cos`` of ``[a, b]``."""
    ca, cb = math.cos(a), math.cos(b)
    lo, hi = mn(ca, cb), mx(ca, cb)
    has_max = np.ceil(a / TWO_PI) * TWO_PI <= b
    has_min = np.ceil((a - np.pi) / TWO_PI) * TWO_PI + np.pi <= b
    full = (b - a) >= TWO_PI
    if has_max or full:
        hi = 1.0
    if has_min or full:
        lo = -1.0
    m = 8.0 * EPS * (1.0 + mx(abs(a), abs(b)))
    return mx(lo - m, -1.0), mn(hi + m, 1.0)


@inner
def lm_end(lo, hi, magsum, g):
    """End of a ``LinearMap`` product: ``lo - err``, ``hi + err`` rounded outwards."""
    err = g * magsum + 4 * TINY
    return dn(lo - err), up(hi + err)


@inner
def lm1(xl, xh, g):
    """One selected entry through a ``LinearMap`` (it adds the error term as numpy does)."""
    return lm_end(xl, xh, mag(xl, xh), g)


@inner
def lm2(al, ah, bl, bh, g):
    """``a + b`` through a ``LinearMap`` (coefficients 1)."""
    return lm_end(al + bl, ah + bh, mag(al, ah) + mag(bl, bh), g)


@inner
def lm3(c0, c1, c2, al, ah, bl, bh, cl, ch, g):
    """``c0 a + c1 b + c2 c`` through a ``LinearMap`` (coefficients >= 0)."""
    lo = c0 * al + c1 * bl + c2 * cl
    hi = c0 * ah + c1 * bh + c2 * ch
    return lm_end(lo, hi, c0 * mag(al, ah) + c1 * mag(bl, bh) + c2 * mag(cl, ch), g)


@inner
def sgn(x):
    if x > 0:
        return 1.0
    if x < 0:
        return -1.0
    if x == 0:
        return 0.0
    return x  # NaN


# ---------------------------------------------------------------------- per-interval dynamics
# Row functions take and return tuples of (lo, hi) pairs (values: no array views, whose
# reference counting would cost more than the arithmetic).
@inner
def row3(lo, hi, k):
    """Interval vector ``k`` of ``(K, 3)`` end-point arrays as three (lo, hi) pairs."""
    return (lo[k, 0], hi[k, 0]), (lo[k, 1], hi[k, 1]), (lo[k, 2], hi[k, 2])


@inner
def mass_row(q2, q3, p):
    """M's entries (m11, m12, m13, m22, m23, m33) over ``[q2], [q3]`` (``_m_entries``)."""
    q23 = iadd(q2[0], q2[1], q3[0], q3[1])
    c2 = icos(q2[0], q2[1])
    c3 = icos(q3[0], q3[1])
    c23 = icos(q23[0], q23[1])
    al, ah = imul_s(c2[0], c2[1], p[3])
    bl, bh = imul_s(c3[0], c3[1], p[4])
    cl, ch = imul_s(c23[0], c23[1], p[5])
    e0 = lm3(2.0, 2.0, 2.0, al, ah, bl, bh, cl, ch, G5)
    e1 = lm3(1.0, 2.0, 1.0, al, ah, bl, bh, cl, ch, G5)
    e2 = lm3(0.0, 1.0, 1.0, al, ah, bl, bh, cl, ch, G5)
    e3 = lm3(0.0, 2.0, 0.0, al, ah, bl, bh, cl, ch, G5)
    e4 = lm3(0.0, 1.0, 0.0, al, ah, bl, bh, cl, ch, G5)
    e5 = lm3(0.0, 0.0, 0.0, al, ah, bl, bh, cl, ch, G5)
    return (
        (dn(e0[0] + p[21]), up(e0[1] + p[21])),
        (dn(e1[0] + p[22]), up(e1[1] + p[22])),
        (dn(e2[0] + p[23]), up(e2[1] + p[23])),
        (dn(e3[0] + p[24]), up(e3[1] + p[24])),
        (dn(e4[0] + p[25]), up(e4[1] + p[25])),
        (dn(e5[0] + p[26]), up(e5[1] + p[26])),
    )


@inner
def store_mass(ent, m_lo, m_hi, k):
    """The six entries of :func:`mass_row` as the symmetric [M] ``m_lo[k], m_hi[k]``."""
    idx = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))
    for n in range(6):
        i, j = idx[n]
        m_lo[k, i, j] = m_lo[k, j, i] = ent[n][0]
        m_hi[k, i, j] = m_hi[k, j, i] = ent[n][1]


@inner
def coriolis_row(s2, s3, s23, qd, w, p):
    """[C qd] (``ArmDynamics._coriolis_from``) of one interval from sin(q2), sin(q3),
    sin(q2 + q3) and [qd], [w] (three pairs each); returns three (lo, hi) pairs."""
    s12l, s12h = imul_s(s2[0], s2[1], p[3])
    s23l, s23h = imul_s(s3[0], s3[1], p[4])
    s13l, s13h = imul_s(s23[0], s23[1], p[5])
    a0 = lm1(qd[1][0], qd[1][1], G5)
    a1 = lm1(qd[2][0], qd[2][1], G5)
    a2 = lm2(qd[1][0], qd[1][1], qd[2][0], qd[2][1], G5)
    b0 = lm2(w[0][0], w[0][1], w[1][0], w[1][1], G5)
    b1 = lm2(w[1][0], w[1][1], w[2][0], w[2][1], G5)
    b2 = lm2(w[0][0], w[0][1], w[2][0], w[2][1], G5)
    w1sq = isqr(w[0][0], w[0][1])
    f = lm1(s12l, s12h, G5)
    p0 = imul(f[0], f[1], *imul(a0[0], a0[1], b0[0], b0[1]))
    f = lm1(s23l, s23h, G5)
    p1 = imul(f[0], f[1], *imul(a1[0], a1[1], b1[0], b1[1]))
    f = lm1(s13l, s13h, G5)
    p2 = imul(f[0], f[1], *imul(a2[0], a2[1], b2[0], b2[1]))
    f = lm2(s12l, s12h, s13l, s13h, G5)
    p3 = imul(f[0], f[1], w1sq[0], w1sq[1])
    f = lm1(s13l, s13h, G5)
    p4 = imul(f[0], f[1], w1sq[0], w1sq[1])
    f = lm1(s23l, s23h, G5)
    p5 = imul(f[0], f[1], *isqr(w[1][0], w[1][1]))
    m0, m1, m2 = mag(p0[0], p0[1]), mag(p1[0], p1[1]), mag(p2[0], p2[1])
    m3, m4, m5 = mag(p3[0], p3[1]), mag(p4[0], p4[1]), mag(p5[0], p5[1])
    h1 = lm_end(-p0[1] - p1[1] - p2[1], -p0[0] - p1[0] - p2[0], m0 + m1 + m2, G8)
    h2 = lm_end(-p1[1] + p3[0], -p1[0] + p3[1], m1 + m3, G8)
    h3 = lm_end(p4[0] + p5[0], p4[1] + p5[1], m4 + m5, G8)
    return h1, h2, h3


@inner
def gravity_term(th, cx, cy):
    """``p_i = gamma_i (g_x sin th_i - g_y cos th_i)`` over ``th`` (``_gravity_from``);
    ``cx, cy = g_x gamma_i, g_y gamma_i``."""
    sl, sh = icos(th[0] - HALF_PI, th[1] - HALF_PI)
    lo, hi = imul_s(sl, sh, cx)
    if cy != 0.0:
        cl, ch = icos(th[0], th[1])
        tl, tt = imul_s(cl, ch, cy)
        lo, hi = isub(lo, hi, tl, tt)
    return lo, hi


@inner
def friction_term(n, qd, cv, cc, coulomb):
    """``n + [F]``, ``[F] = B [qd] (+ f [sign lo, sign hi])`` (``friction_interval``)."""
    fl, fh = imul_s(qd[0], qd[1], cv)
    if coulomb:
        sl, sh = imul_s(sgn(qd[0]), sgn(qd[1]), cc)
        fl, fh = iadd(fl, fh, sl, sh)
    return iadd(n[0], n[1], fl, fh)


@inner
def nonlinear_row(q, qd, w, th, p):
    """[N] = [C qd] + [G] + [F] of one interval (``ArmDynamics.nonlinear_interval`` with
    ``omega``, ``theta`` given; three (lo, hi) pairs each); returns three pairs."""
    q23l, q23h = iadd(q[1][0], q[1][1], q[2][0], q[2][1])
    s2 = icos(q[1][0] - HALF_PI, q[1][1] - HALF_PI)
    s3 = icos(q[2][0] - HALF_PI, q[2][1] - HALF_PI)
    s23 = icos(q23l - HALF_PI, q23h - HALF_PI)
    c = coriolis_row(s2, s3, s23, qd, w, p)
    gx, gy = p[18], p[19]
    g0 = gravity_term(th[0], gx * p[6], gy * p[6])
    g1 = gravity_term(th[1], gx * p[7], gy * p[7])
    g2 = gravity_term(th[2], gx * p[8], gy * p[8])
    n0 = iadd(c[0][0], c[0][1], *lm3(1.0, 1.0, 1.0, g0[0], g0[1], g1[0], g1[1], g2[0], g2[1], G5))
    n1 = iadd(c[1][0], c[1][1], *lm2(g1[0], g1[1], g2[0], g2[1], G5))
    n2 = iadd(c[2][0], c[2][1], *lm1(g2[0], g2[1], G5))
    coulomb = p[20] != 0.0
    return (
        friction_term(n0, qd[0], p[12], p[15], coulomb),
        friction_term(n1, qd[1], p[13], p[16], coulomb),
        friction_term(n2, qd[2], p[14], p[17], coulomb),
    )


# ---------------------------------------------------------------------- eigenvalues, inverse
@inner
def lambda_min_lower(a):
    """``intervals._lambda_min_lower`` of one symmetric (3, 3) point matrix."""
    a11, a22, a33 = a[0, 0], a[1, 1], a[2, 2]
    a12, a13, a23 = a[0, 1], a[0, 2], a[1, 2]
    p1 = a12 * a12 + a13 * a13 + a23 * a23
    q = (a11 + a22 + a33) / 3.0
    b11, b22, b33 = a11 - q, a22 - q, a33 - q
    p = math.sqrt((b11 * b11 + b22 * b22 + b33 * b33 + 2.0 * p1) / 6.0)
    det_b = b11 * (b22 * b33 - a23 * a23) - a12 * (a12 * b33 - a23 * a13) + a13 * (a12 * a23 - b22 * a13)
    r = det_b / (2.0 * p * p * p) if p > 0 else 0.0
    phi = math.acos(mn(mx(r, -1.0), 1.0)) / 3.0
    l_min = q + 2.0 * p * math.cos(phi + 2.0 * np.pi / 3.0)
    fro = math.sqrt(a11 * a11 + a22 * a22 + a33 * a33 + 2.0 * p1)
    return l_min - (1e-6 * p + 72.0 * EPS * fro)


@inner
def min_eigenvector(a, lam):
    """An approximate eigenvector of the symmetric (3, 3) ``a`` for the eigenvalue near
    ``lam``: the largest cross product of two rows of ``a - lam I`` (any nonzero vector
    serves :func:`rayleigh`; zero if ``a - lam I`` has rank < 2)."""
    r0 = (a[0, 0] - lam, a[0, 1], a[0, 2])
    r1 = (a[1, 0], a[1, 1] - lam, a[1, 2])
    r2 = (a[2, 0], a[2, 1], a[2, 2] - lam)
    best, x = -1.0, (0.0, 0.0, 0.0)
    for u, v in ((r0, r1), (r0, r2), (r1, r2)):
        c = (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])
        n = c[0] * c[0] + c[1] * c[1] + c[2] * c[2]
        if n > best:
            best, x = n, c
    return x


@inner
def rayleigh(a, x):
    """``x^T a x / x^T x`` >= lambda_min(a) for any nonzero ``x`` (NaN for ``x = 0``)."""
    q = a[0, 0] * x[0] * x[0] + a[1, 1] * x[1] * x[1] + a[2, 2] * x[2] * x[2]
    q += 2.0 * (a[0, 1] * x[0] * x[1] + a[0, 2] * x[0] * x[2] + a[1, 2] * x[1] * x[2])
    return q / (x[0] * x[0] + x[1] * x[1] + x[2] * x[2])


@inner
def rohn_row(m_lo, m_hi, k, c, e, cand):
    """``intervals.rohn_eigenvalue_bounds`` (scaled, floors 1e-3, 1e-2, 1e-1) of one interval
    matrix ``lo, hi`` (3, 3): ``(lambda_min lower end, lambda_max upper end)`` (eq. 39).
    ``c, e, cand``: (3, 3) scratch. One function: the candidates share every intermediate."""
    for i in range(3):
        for j in range(3):
            c[i, j] = 0.5 * (0.5 * (m_lo[k, i, j] + m_hi[k, i, j]) + 0.5 * (m_lo[k, j, i] + m_hi[k, j, i]))
    for i in range(3):
        for j in range(3):
            e[i, j] = up(mx(m_hi[k, i, j] - c[i, j], c[i, j] - m_lo[k, i, j]))
    for i in range(3):
        for j in range(i + 1, 3):
            e[i, j] = e[j, i] = mx(e[i, j], e[j, i])
    rho = -np.inf
    rmag = -np.inf
    for i in range(3):
        rho = mx(rho, e[i, 0] + e[i, 1] + e[i, 2])
        rmag = mx(
            rmag,
            mag(m_lo[k, i, 0], m_hi[k, i, 0]) + mag(m_lo[k, i, 1], m_hi[k, i, 1]) + mag(m_lo[k, i, 2], m_hi[k, i, 2]),
        )
    rho = up(rho * (1 + 4 * EPS))
    # the scaled candidates first (floor 1e-3 is nearly always the best), Rohn's last. A later
    # candidate is skipped where its Rayleigh quotient at the first one's eigenvector -- an
    # upper bound of its lambda_min, which exceeds its lambda_min_lower by that one's margin
    # >= 1e-6 p + 72 eps |A|_F, far above the quotient's rounding -- is <= the best so far:
    # it cannot raise the maximum (NaN never skips).
    best = np.nan
    x = (np.nan, np.nan, np.nan)
    for n, fl in enumerate((1e-3, 1e-2, 1e-1)):
        d0 = mx(mx(e[0, 0], fl * abs(c[0, 0])), TINY * 1e10)
        d1 = mx(mx(e[1, 1], fl * abs(c[1, 1])), TINY * 1e10)
        d2 = mx(mx(e[2, 2], fl * abs(c[2, 2])), TINY * 1e10)
        d = (d0, d1, d2)
        v = (1.0 / math.sqrt(d0), 1.0 / math.sqrt(d1), 1.0 / math.sqrt(d2))
        rho_d = -np.inf
        for i in range(3):
            rs = e[i, 0] * (v[i] * v[0]) + e[i, 1] * (v[i] * v[1]) + e[i, 2] * (v[i] * v[2])
            rho_d = mx(rho_d, rs)
        rho_d = up(rho_d * (1 + 16 * EPS))
        for i in range(3):
            for j in range(3):
                cand[i, j] = c[i, j] - rho_d * ((1.0 if i == j else 0.0) * (d[j] * (1 + 8 * EPS)))
        if n == 0:
            best = lambda_min_lower(cand)
            x = min_eigenvector(cand, best)
        elif not rayleigh(cand, x) <= best:
            best = mx(best, lambda_min_lower(cand))
    for i in range(3):
        for j in range(3):
            cand[i, j] = c[i, j] - rho * (1.0 if i == j else 0.0)
    if not rayleigh(cand, x) <= best:
        best = mx(best, lambda_min_lower(cand))
    return dn(best), up(rmag * (1 + 4 * EPS))


@njit(**_JIT)
def rohn_kernel(m_lo, m_hi):
    """Eq. 39 on every interval: ``(lo, hi)`` (K,) from [M] ``(K, 3, 3)``."""
    n = m_lo.shape[0]
    lo = np.empty(n)
    hi = np.empty(n)
    c, e, cand = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    for k in range(n):
        lo[k], hi[k] = rohn_row(m_lo, m_hi, k, c, e, cand)
    return lo, hi


@inner
def tmul(a, b):
    return imul(a[0], a[1], b[0], b[1])


@inner
def tsub(a, b):
    return isub(a[0], a[1], b[0], b[1])


@inner
def inverse_row(lo, hi, out_lo, out_hi):
    """``adj([M]) / det([M])`` (eq. 31, ``inverse_mass_matrix_adj_det``) of one symmetric
    interval matrix (3, 3) into ``out_lo, out_hi`` (3, 3); infinite where det contains 0."""
    m11, m12, m13 = (lo[0, 0], hi[0, 0]), (lo[0, 1], hi[0, 1]), (lo[0, 2], hi[0, 2])
    m22, m23, m33 = (lo[1, 1], hi[1, 1]), (lo[1, 2], hi[1, 2]), (lo[2, 2], hi[2, 2])
    p0, p1, p2 = tmul(m22, m33), tmul(m12, m33), tmul(m12, m23)
    p3, p4, p5 = tmul(m11, m33), tmul(m11, m23), tmul(m11, m22)
    sq0, sq1, sq2 = isqr(m23[0], m23[1]), isqr(m13[0], m13[1]), isqr(m12[0], m12[1])
    r0, r1, r2 = tmul(m13, m23), tmul(m13, m22), tmul(m12, m13)
    a11, a12, a13 = tsub(p0, sq0), tsub(r0, p1), tsub(p2, r1)
    a22, a23, a33 = tsub(p3, sq1), tsub(r2, p4), tsub(p5, sq2)
    d0, d1, d2 = tmul(m11, a11), tmul(m12, a12), tmul(m13, a13)
    dl, dh = iadd(d0[0], d0[1], d1[0], d1[1])
    dl, dh = iadd(dl, dh, d2[0], d2[1])
    if dl <= 0 and dh >= 0:
        il, ih = -np.inf, np.inf
    else:
        il, ih = dn(1.0 / dh), up(1.0 / dl)
    adj = ((a11, a12, a13), (a12, a22, a23), (a13, a23, a33))
    for i in range(3):
        for j in range(3):
            out_lo[i, j], out_hi[i, j] = imul(adj[i][j][0], adj[i][j][1], il, ih)


@njit(**_JIT)
def inverse_kernel(m_lo, m_hi):
    """Eq. 31 on every interval: ``[M^-1]`` lo, hi ``(K, 3, 3)``."""
    lo = np.empty_like(m_lo)
    hi = np.empty_like(m_hi)
    for k in range(m_lo.shape[0]):
        inverse_row(m_lo[k], m_hi[k], lo[k], hi[k])
    return lo, hi


# ---------------------------------------------------------------------- whole-grid kernels
@njit(**_JIT)
def mass_kernel(q_lo, q_hi, p):
    """``[M]([q])`` ``(K, 3, 3)`` lo, hi for boxes ``[q]`` ``(K, 3)``."""
    n = q_lo.shape[0]
    m_lo = np.empty((n, 3, 3))
    m_hi = np.empty((n, 3, 3))
    for k in range(n):
        store_mass(mass_row((q_lo[k, 1], q_hi[k, 1]), (q_lo[k, 2], q_hi[k, 2]), p), m_lo, m_hi, k)
    return m_lo, m_hi


@njit(**_JIT)
def nonlinear_kernel(q_lo, q_hi, qd_lo, qd_hi, w_lo, w_hi, th_lo, th_hi, p):
    """``[N]`` ``(K, 3)`` lo, hi (``nonlinear_interval`` with omega and theta given)."""
    n = q_lo.shape[0]
    out_lo = np.empty((n, 3))
    out_hi = np.empty((n, 3))
    for k in range(n):
        r = nonlinear_row(row3(q_lo, q_hi, k), row3(qd_lo, qd_hi, k), row3(w_lo, w_hi, k), row3(th_lo, th_hi, k), p)
        for i in range(3):
            out_lo[k, i], out_hi[k, i] = r[i]
    return out_lo, out_hi


def contiguous(x) -> np.ndarray:
    """``x`` as a writable C-contiguous float64 array (one kernel signature per kernel)."""
    if isinstance(x, np.ndarray) and x.dtype == np.float64 and x.flags.c_contiguous and x.flags.writeable:
        return x
    return np.array(x, dtype=np.float64, order="C")


def warm_up() -> int:
    """Compile (or load from numba's cache) every kernel of this module on tiny inputs;
    returns how many entry kernels ran."""
    p = np.zeros(27)
    p[21:27] = 1.0
    q = np.zeros((1, 3))
    m_lo, m_hi = mass_kernel(q, q, p)
    nonlinear_kernel(q, q, q, q, q, q, q, q, p)
    rohn_kernel(m_lo, m_hi)
    inverse_kernel(m_lo, m_hi)
    return 4

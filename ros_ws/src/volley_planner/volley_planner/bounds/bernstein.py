"""Bernstein (Bezier) form of piecewise polynomials and their per-interval bounds
(Sec. IV-C1, eqs. 22-25, Appendix B of the paper).

Representation shared with the deformation (``deformation.py``): a piecewise polynomial of
degree ``l`` in ``d`` dimensions is ``breakpoints`` (K+1 increasing times) and ``coeffs`` of
shape ``(K, l+1, d)``: power-basis coefficients of each piece in the NORMALISED local time
``s = (t - t_j) / (t_{j+1} - t_j)`` in ``[0, 1]``, ascending powers::

    x(t) = sum_k coeffs[j, k] * s**k        for t in [t_j, t_{j+1}].

On one piece, ``x(s) = sum_k c_k B_k^l(s)`` with control points ``c = P c_pow`` (eq. 22,
``P[k, m] = C(k, m) / C(l, m)`` for ``m <= k``). Partition of unity and non-negativity of
the Bernstein basis put ``x`` in the convex hull of its control points, and the derivatives
are Bernstein polynomials of the forward differences (Appendix B)::

    [x]   = [min_k c_k, max_k c_k]
    [x']  = l / h        * [min_k (c_{k+1} - c_k), max_k (...)]
    [x''] = l (l-1) / h^2 * [min_k (c_{k+2} - 2 c_{k+1} + c_k), max_k (...)]

with ``h`` the real duration of the piece (eq. 25 in real time; note that the paper's eq. 25
prints a factor ``l`` on ``[x_s]`` which does not belong there: the position bound is the
hull of the control points). De Casteljau subdivision at ``s = 1/2`` gives the control points
of both halves; the hull of the halves' bounds is never wider, and converges to the true
range quadratically in the piece length.

Soundness under rounding: the control points are computed in floating point; an a-priori
error bound of the two linear maps (power->Bernstein and, for sub-intervals, the affine
re-parametrisation) ``gamma_n * (|P| |T| |c_pow|)`` is added, after which all differences,
subdivisions and scalings are done in outward-rounded interval arithmetic
(:mod:`volley_planner.bounds.intervals`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from math import comb

import numpy as np

from volley_planner.bounds.intervals import Interval, _clip, _down, _gamma, _up


# ---------------------------------------------------------------------- basis conversion
@lru_cache(maxsize=None)
def power_to_bernstein_matrix(degree: int) -> np.ndarray:
    """``P`` with ``bernstein_ctrl = P @ power_coeffs`` on [0, 1]:
    ``P[k, m] = C(k, m) / C(l, m)`` for ``m <= k`` (else 0)."""
    l = int(degree)
    p = np.zeros((l + 1, l + 1))
    for k in range(l + 1):
        for m in range(k + 1):
            p[k, m] = comb(k, m) / comb(l, m)
    p.setflags(write=False)
    return p


@lru_cache(maxsize=None)
def _binomials(degree: int) -> np.ndarray:
    l = int(degree)
    b = np.zeros((l + 1, l + 1))
    for n in range(l + 1):
        for m in range(n + 1):
            b[n, m] = comb(n, m)
    b.setflags(write=False)
    return b


def bernstein_control_points(coeffs) -> np.ndarray:
    """Bezier control points ``(..., l+1, d)`` of power coefficients ``(..., l+1, d)`` on
    [0, 1] (eq. 22)."""
    c = np.asarray(coeffs, float)
    return np.einsum("km,...md->...kd", power_to_bernstein_matrix(c.shape[-2] - 1), c)


def restrict_power_coeffs(coeffs, s0, s1) -> np.ndarray:
    """Power coefficients of ``sigma -> p(s0 + (s1 - s0) sigma)``, ``sigma in [0, 1]``: the
    piece restricted to the sub-interval ``[s0, s1]`` of its normalised time.
    ``coeffs (K, l+1, d)``, ``s0, s1 (K,)``."""
    return _restriction_matrix(np.asarray(coeffs).shape[-2] - 1, s0, s1) @ np.asarray(coeffs, float)


@lru_cache(maxsize=None)
def _restriction_pattern(degree: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The parts of :func:`_restriction_matrix` that depend on the degree only: powers
    ``0..l``, ``C(n, m)`` as ``[m, n]``, the index ``max(n - m, 0)`` and the mask ``n >= m``."""
    l = int(degree)
    pw = np.arange(l + 1)
    nm = pw[None, :] - pw[:, None]  # [m, n] -> n - m
    out = pw, _binomials(l).T[None], np.clip(nm, 0, l), nm >= 0
    for v in out:
        v.setflags(write=False)
    return out


def _restriction_matrix(degree, s0, s1) -> np.ndarray:
    """``T[k, m, n] = C(n, m) s0^(n-m) H^m`` (``n >= m``), so that ``a' = T @ a``."""
    pw, binom, idx, mask = _restriction_pattern(int(degree))
    s0 = np.asarray(s0, float)
    h = np.asarray(s1, float) - s0
    s0p = s0[..., None] ** pw  # (K, l+1)
    hp = h[..., None] ** pw
    t = binom * s0p[..., idx] * hp[..., :, None]
    return np.where(mask, t, 0.0)


def de_casteljau_split(ctrl, s: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Control points of the two pieces ``[0, s]`` and ``[s, 1]`` of a Bezier curve
    ``ctrl (..., l+1, d)`` (de Casteljau's algorithm). Point version (no rounding control)."""
    b = np.array(ctrl, float)
    l = b.shape[-2] - 1
    left = [b[..., 0, :].copy()]
    right = [b[..., l, :].copy()]
    for r in range(1, l + 1):
        b = (1.0 - s) * b[..., :-1, :] + s * b[..., 1:, :]
        left.append(b[..., 0, :].copy())
        right.append(b[..., -1, :].copy())
    return np.stack(left, axis=-2), np.stack(right[::-1], axis=-2)


def _split_half_interval(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """De Casteljau at s = 1/2 on interval control points ``(..., l+1, d)``, rounded outwards.
    Returns ``(..., 2, l+1, d)`` lo and hi (halves stacked on axis -3)."""
    l = lo.shape[-2] - 1
    left_lo, left_hi = [lo[..., 0, :]], [hi[..., 0, :]]
    right_lo, right_hi = [lo[..., l, :]], [hi[..., l, :]]
    for _ in range(l):
        lo = _down(0.5 * (lo[..., :-1, :] + lo[..., 1:, :]))
        hi = _up(0.5 * (hi[..., :-1, :] + hi[..., 1:, :]))
        left_lo.append(lo[..., 0, :])
        left_hi.append(hi[..., 0, :])
        right_lo.append(lo[..., -1, :])
        right_hi.append(hi[..., -1, :])
    lo2 = np.stack([np.stack(left_lo, -2), np.stack(right_lo[::-1], -2)], axis=-3)
    hi2 = np.stack([np.stack(left_hi, -2), np.stack(right_hi[::-1], -2)], axis=-3)
    return lo2, hi2


def subdivide_control_points(ctrl: Interval, levels: int) -> Interval:
    """``levels`` rounds of halving: ``(..., l+1, d)`` -> ``(..., 2**levels, l+1, d)``
    interval control points of the equal sub-pieces (in order)."""
    lo, hi = ctrl.lo[..., None, :, :], ctrl.hi[..., None, :, :]
    for _ in range(int(levels)):
        lo, hi = _split_half_interval(lo, hi)
        shp = lo.shape[:-4] + (lo.shape[-4] * 2,) + lo.shape[-2:]
        lo, hi = lo.reshape(shp), hi.reshape(shp)
    return Interval(lo, hi)


# ---------------------------------------------------------------------- bounds
def control_point_enclosure(coeffs, s0=None, s1=None, input_rel_err: float = 0.0, restriction=None) -> Interval:
    """Interval control points ``(K, l+1, d)`` of the pieces ``coeffs (K, l+1, d)``,
    optionally restricted to ``[s0, s1]`` of each piece, including the floating-point error
    of the conversion (and a relative error ``input_rel_err`` of the coefficients themselves).
    ``restriction``: a precomputed restriction matrix of at least this degree."""
    a = np.asarray(coeffs, float)
    l = a.shape[-2] - 1
    p = power_to_bernstein_matrix(l)
    if s0 is None:
        ctrl = np.einsum("km,...md->...kd", p, a)
        absum = np.einsum("km,...md->...kd", p, np.abs(a))
        g = _gamma(2 * (l + 2))
    else:
        t = _restriction_matrix(l, s0, s1) if restriction is None else restriction[..., : l + 1, : l + 1]
        pt = p @ t
        ctrl = pt @ a
        absum = pt @ np.abs(a)
        g = _gamma(6 * (l + 2))
    err = _up((2.0 * g + input_rel_err * (1 + 2.0 * g)) * absum)
    return Interval(_down(ctrl - err), _up(ctrl + err))


def power_derivative(coeffs, order: int) -> np.ndarray:
    """Power coefficients (same normalised variable) of the ``order``-th derivative with
    respect to it: ``(..., l+1-order, d)`` (a single zero coefficient beyond the degree)."""
    a = np.asarray(coeffs, float)
    l = a.shape[-2] - 1
    if order == 0:
        return a
    if order > l:
        return np.zeros(a.shape[:-2] + (1, a.shape[-1]))
    k = np.arange(order, l + 1)
    f = np.ones(k.size)
    for i in range(order):
        f = f * (k - i)
    return a[..., order:, :] * f[:, None]


def bernstein_bounds(
    coeffs, duration, orders=(0, 1, 2), subdivisions: int = 0, s0=None, s1=None
) -> tuple[Interval, ...]:
    """Per-piece bounds (eq. 25) of the time derivatives ``orders`` of polynomial pieces.

    ``coeffs (K, l+1, d)``: normalised power coefficients; ``duration (K,)``: the real time
    length of each piece (the whole piece, even when restricted). ``s0, s1 (K,)``: optional
    sub-interval of the normalised time of each piece to bound instead of [0, 1].
    ``subdivisions``: rounds of de Casteljau halving before taking the hull (tighter).
    Returns one :class:`Interval` of shape ``(K, d)`` per requested order, in real time units.

    Whole pieces use eq. 25 literally: forward differences of the control points over the
    piece duration. Restricted pieces differentiate the power form first (``/ h^r`` with the
    whole piece's duration ``h``) and take the control points of the derivative on the
    sub-interval -- the same Bernstein coefficients in exact arithmetic, but without dividing
    by the sub-interval's length, which would amplify rounding errors without limit for the
    very short intervals a superimposed grid can contain.
    """
    h = np.asarray(duration, float)
    out = []
    if s0 is None:
        ctrl = control_point_enclosure(coeffs)
        dur = Interval(h)
        for r in orders:
            # eq. 25: the derivative's Bernstein coefficients on the whole piece; subdividing
            # those (rather than the curve) keeps the rounding margins from being amplified
            c = ctrl if r == 0 else derivative_control_points(ctrl, r, dur)
            if subdivisions:
                c = subdivide_control_points(c, subdivisions)  # (K, P, l+1-r, d)
                lo, hi = c.lo.min(axis=(-3, -2)), c.hi.max(axis=(-3, -2))
            else:
                lo, hi = c.lo.min(axis=-2), c.hi.max(axis=-2)
            out.append(Interval(lo, hi))
        return tuple(out)
    a = np.asarray(coeffs, float)
    l = a.shape[-2] - 1
    t = _restriction_matrix(l, s0, s1)
    inv_h = 1.0 / h
    orders = tuple(int(r) for r in orders)
    if not subdivisions and orders and max(orders) <= l and a.ndim == 3:
        return _restricted_bounds(a, l, t, inv_h, orders)
    for r in orders:
        ar = power_derivative(a, r)
        if r:
            ar = ar * (inv_h**r)[:, None, None]
        ctrl = control_point_enclosure(ar, s0, s1, input_rel_err=_gamma(2 * r + 2), restriction=t)
        if subdivisions:
            ctrl = subdivide_control_points(ctrl, subdivisions)
            lo, hi = ctrl.lo.min(axis=(-3, -2)), ctrl.hi.max(axis=(-3, -2))
        else:
            lo, hi = ctrl.lo.min(axis=-2), ctrl.hi.max(axis=-2)
        out.append(Interval(lo, hi))
    return tuple(out)


@lru_cache(maxsize=None)
def _stacked_orders(degree: int, orders: tuple) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For :func:`_restricted_bounds`: ``P_{l-r}`` of every order ``r`` in the top-left block of
    an ``(R, l+1, l+1)`` stack (zero elsewhere), the error factors of
    :func:`control_point_enclosure` per order ``(R, 1, 1)``, an ``(R, l+1, 1)`` mask that is
    0 on the ``l+1-r`` control points of order ``r`` and inf on the padding, and the
    ``(R, l+1, l+1)`` integer matrices of :func:`power_derivative` (one entry per row, so the
    product with them is the exact single multiplication of ``power_derivative``)."""
    l = int(degree)
    pad = np.zeros((len(orders), l + 1, l + 1))
    coef = np.zeros((len(orders), 1, 1))
    mask = np.full((len(orders), l + 1, 1), np.inf)
    deriv = np.zeros((len(orders), l + 1, l + 1))
    for i, r in enumerate(orders):
        n = l + 1 - r
        pad[i, :n, :n] = power_to_bernstein_matrix(n - 1)
        g = _gamma(6 * (n - 1 + 2))
        coef[i] = 2.0 * g + _gamma(2 * r + 2) * (1 + 2.0 * g)
        mask[i, :n] = 0.0
        kk = np.arange(r, l + 1)
        f = np.ones(n)
        for j in range(r):  # the factors of power_derivative
            f = f * (kk - j)
        deriv[i, np.arange(n), kk] = f
    for v in (pad, coef, mask, deriv):
        v.setflags(write=False)
    return pad, coef, mask, deriv


def _restricted_bounds(a, l, t, inv_h, orders) -> tuple[Interval, ...]:
    """The restricted branch of :func:`bernstein_bounds` (no subdivision) for all ``orders``
    at once: each order's derivative coefficients are zero-padded to ``l+1`` and its
    power->Bernstein matrix ``P_{l-r}`` (eq. 22) is the top-left block of a padded one, so one
    stacked product gives every order's control points -- the same sums as
    :func:`control_point_enclosure` plus exact zero terms, with the same error bound per
    order -- and the padding is masked out (+-inf) of the hull, whose two ends are then
    rounded outwards (instead of every control point)."""
    k = a.shape[0]
    pad, coef, mask, deriv = _stacked_orders(l, orders)
    scale = np.empty((k, len(orders), 1, 1))  # (1 / h)^r as power_derivative's
    for i, r in enumerate(orders):  # callers compute it
        scale[:, i, 0, 0] = 1.0 if r == 0 else inv_h if r == 1 else inv_h**r
    ar = (deriv @ a[:, None]) * scale  # (K, R, l+1, d), zero-padded
    pt = pad @ t[:, None]  # (K, R, l+1, l+1)
    ctrl = pt @ ar
    err = _up(coef * (pt @ np.abs(ar)))
    clo = ctrl - err + mask  # (exact: + 0 or + inf)
    chi = ctrl + err - mask
    lo, hi = clo[:, :, 0], chi[:, :, 0]  # (K, R, d); a loop over the
    for j in range(1, l + 1):  # l+1 points beats a reduction
        lo = np.minimum(lo, clo[:, :, j])  # along a short middle axis
        hi = np.maximum(hi, chi[:, :, j])
    # round the hull's ends outwards, not every control point: round-to-nearest is
    # monotone, so each exact c_j - e_j is >= (the rounded minimum) - ulp/2 >= _down(it)
    lo, hi = _down(lo), _up(hi)
    return tuple(Interval(lo[:, i], hi[:, i]) for i in range(len(orders)))


def derivative_control_points(ctrl: Interval, order: int, duration) -> Interval:
    """Interval control points of the ``order``-th time derivative of Bezier pieces
    ``ctrl (..., l+1, d)`` of real ``duration`` (array or :class:`Interval`, shape ``(...)``),
    Appendix B: ``l!/(l-r)!`` times the ``r``-th forward differences over ``duration**r``.
    Shape ``(..., l+1-r, d)``; a derivative beyond the degree is the single point 0."""
    dur = duration if isinstance(duration, Interval) else Interval(np.asarray(duration, float))
    l = ctrl.shape[-2] - 1
    if order == 0:
        return ctrl
    if order > l:
        z = np.zeros(ctrl.shape[:-2] + (1, ctrl.shape[-1]))
        return Interval(z, z)
    c = ctrl
    for _ in range(order):
        c = c[..., 1:, :] - c[..., :-1, :]
    factor = float(np.prod(np.arange(l - order + 1, l + 1)))
    den = dur
    for _ in range(order - 1):
        den = den * dur
    inv = Interval(den.lo[..., None, None], den.hi[..., None, None]).reciprocal()
    return (c * factor) * inv


# ---------------------------------------------------------------------- piecewise polynomial
class PiecewiseForm:
    """Shape of a piecewise polynomial in the normalised power form of this module, for classes
    with ``breakpoints (K+1,)`` and ``coeffs (K, l+1, d)``."""

    @property
    def degree(self) -> int:
        return self.coeffs.shape[1] - 1

    @property
    def dim(self) -> int:
        return self.coeffs.shape[2]

    @property
    def durations(self) -> np.ndarray:
        return np.diff(self.breakpoints)


@dataclass
class PiecewisePolynomial(PiecewiseForm):
    """Piecewise polynomial in the normalised power form of this module.

    ``breakpoints (K+1,)`` increasing; ``coeffs (K, l+1, d)``. The same arrays that the
    deformation produces for its spline part x_s; also used for the original motion x_o.
    """

    breakpoints: np.ndarray
    coeffs: np.ndarray

    def __post_init__(self):
        self.breakpoints = np.asarray(self.breakpoints, float)
        self.coeffs = np.asarray(self.coeffs, float)
        if self.coeffs.ndim == 2:
            self.coeffs = self.coeffs[:, :, None]
        if self.breakpoints.ndim != 1 or self.coeffs.ndim != 3 or self.coeffs.shape[0] != self.breakpoints.size - 1:
            raise ValueError("need breakpoints (K+1,) and coeffs (K, degree+1, d)")
        if np.any(np.diff(self.breakpoints) <= 0):
            raise ValueError("breakpoints must be strictly increasing")

    @property
    def span(self) -> tuple[float, float]:
        return float(self.breakpoints[0]), float(self.breakpoints[-1])

    def piece_index(self, t) -> np.ndarray:
        """Index of the piece that contains ``t`` (the last piece for the end point)."""
        return _clip(np.searchsorted(self.breakpoints, t, side="right") - 1, 0, len(self.coeffs) - 1)

    def __call__(self, t, derivative: int = 0, piece=None) -> np.ndarray:
        """Value (or ``derivative``-th time derivative) at times ``t``: ``(len(t), d)``.
        ``piece``: evaluate that piece's polynomial (also at its end point, where a
        discontinuous function would otherwise take the next piece's value)."""
        return self.derivatives(t, (derivative,), piece)[0]

    def derivatives(self, t, orders=(0, 1, 2), piece=None) -> tuple[np.ndarray, ...]:
        """``tuple(self(t, k, piece) for k in orders)`` in one pass: the piece lookup, the
        local times and one Horner loop are shared by all orders (the derivative
        coefficients, zero-padded at the high powers, go through the same Horner steps, so
        every value is bit for bit the one of a single-order call)."""
        t = np.atleast_1d(np.asarray(t, float))
        bp = self.breakpoints
        j = self.piece_index(t) if piece is None else np.broadcast_to(np.asarray(piece), t.shape)
        h = bp[j + 1] - bp[j]
        s = (t - bp[j]) / h
        c0 = self.coeffs
        n_c = c0.shape[1]
        n_r, d = len(orders), c0.shape[2]
        dc = np.zeros((c0.shape[0], n_c, n_r, d))  # (K, l+1, R, d)
        hp = np.empty((t.size, n_r, 1))
        for i, r in enumerate(orders):
            c = c0
            for _ in range(r):
                if c.shape[1] == 1:
                    c = np.zeros_like(c)
                    break
                c = c[:, 1:, :] * np.arange(1, c.shape[1])[None, :, None]
            dc[:, : c.shape[1], i] = c
            hp[:, i, 0] = 1.0 if r == 0 else h if r == 1 else h**r
        c = dc.reshape(c0.shape[0], n_c, n_r * d).take(j, axis=0)  # (n, l+1, R d)
        out = c[:, -1].copy()
        sc = s[:, None]
        for k in range(n_c - 2, -1, -1):
            out = out * sc + c[:, k]
        out = out.reshape(t.size, n_r, d) / hp
        return tuple(out[:, i, :] for i in range(n_r))

    def control_points(self) -> np.ndarray:
        return bernstein_control_points(self.coeffs)

    def bounds(self, orders=(0, 1, 2), subdivisions: int = 0) -> tuple[Interval, ...]:
        """Per-piece bounds (eq. 25) of the derivatives ``orders``: ``Interval (K, d)`` each."""
        return bernstein_bounds(self.coeffs, self.durations, orders, subdivisions)

    def shifted(self, dt: float) -> "PiecewisePolynomial":
        return PiecewisePolynomial(self.breakpoints + dt, self.coeffs)

    def __add__(self, other: "PiecewisePolynomial") -> "PiecewisePolynomial":
        """Sum of two piecewise polynomials on the union of their breakpoints."""
        grid = np.union1d(self.breakpoints, other.breakpoints)
        a, b = self.restricted(grid), other.restricted(grid)
        la, lb = a.coeffs.shape[1], b.coeffs.shape[1]
        n = max(la, lb)
        ca = np.pad(a.coeffs, ((0, 0), (0, n - la), (0, 0)))
        cb = np.pad(b.coeffs, ((0, 0), (0, n - lb), (0, 0)))
        return PiecewisePolynomial(grid, ca + cb)

    def restricted(self, grid) -> "PiecewisePolynomial":
        """The same function re-expressed on a finer ``grid`` (inside the span)."""
        grid = np.asarray(grid, float)
        mid = 0.5 * (grid[:-1] + grid[1:])
        j = self.piece_index(mid)
        h = self.durations[j]
        s0 = (grid[:-1] - self.breakpoints[j]) / h
        s1 = (grid[1:] - self.breakpoints[j]) / h
        return PiecewisePolynomial(grid, restrict_power_coeffs(self.coeffs[j], s0, s1))

    @classmethod
    def hermite(cls, times, positions, velocities, accelerations=None) -> "PiecewisePolynomial":
        """Cubic (or, with ``accelerations``, quintic) Hermite interpolant through the knots
        ``times (K+1,)`` with values ``(K+1, d)`` and derivatives ``(K+1, d)``."""
        t = np.asarray(times, float)
        x = np.atleast_2d(np.asarray(positions, float))
        v = np.atleast_2d(np.asarray(velocities, float))
        if x.shape[0] != t.size:
            x, v = x.T, v.T
        h = np.diff(t)[:, None]
        x0, x1, v0, v1 = x[:-1], x[1:], v[:-1] * h, v[1:] * h
        if accelerations is None:
            c = np.stack([x0, v0, 3 * (x1 - x0) - 2 * v0 - v1, 2 * (x0 - x1) + v0 + v1], axis=1)
        else:
            a = np.atleast_2d(np.asarray(accelerations, float))
            if a.shape[0] != t.size:
                a = a.T
            a0, a1 = a[:-1] * h * h, a[1:] * h * h
            c = np.stack(
                [
                    x0,
                    v0,
                    0.5 * a0,
                    10 * (x1 - x0) - 6 * v0 - 4 * v1 - 1.5 * a0 + 0.5 * a1,
                    -15 * (x1 - x0) + 8 * v0 + 7 * v1 + 1.5 * a0 - a1,
                    6 * (x1 - x0) - 3 * v0 - 3 * v1 - 0.5 * a0 + 0.5 * a1,
                ],
                axis=1,
            )
        return cls(t, c)

    @classmethod
    def from_ppoly(cls, pp) -> "PiecewisePolynomial":
        """From a ``scipy.interpolate.PPoly`` (descending powers of ``t - x_j``; ``c`` of shape
        ``(l+1, K)`` or ``(l+1, K, d)``)."""
        c = np.asarray(pp.c, float)
        if c.ndim == 2:
            c = c[:, :, None]
        x = np.asarray(pp.x, float)
        h = np.diff(x)
        l = c.shape[0] - 1
        asc = c[::-1].transpose(1, 0, 2)  # (K, l+1, d) ascending in (t - x_j)
        scale = h[:, None] ** np.arange(l + 1)[None, :]
        return cls(x, asc * scale[:, :, None])

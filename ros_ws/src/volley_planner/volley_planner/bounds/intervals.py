"""Vectorised interval arithmetic on numpy arrays (Sec. IV-A of the paper, Moore et al. [36]).

An :class:`Interval` is a pair of equally shaped float64 arrays ``lo <= hi``: an array of
scalar intervals ``[lo, hi]`` (``as_array()`` stacks them into ``[..., 2]``). Interval vectors
and interval matrices are simply intervals whose arrays have one or two trailing axes, and
every operation broadcasts like numpy, so the bounds of all grid intervals of a motion
(about 68 in the paper's example) are computed in one call per operation.

Why hand-written: the feasibility check of Algorithm 1 has to bound the torques of a whole
motion in about a millisecond. The maintained Python interval packages work on one scalar
interval (or one mpmath interval) per Python object, which costs microseconds per
elementary operation and per grid interval; none offers vectorised min/max products over
numpy arrays. Here one operation costs a handful of numpy calls whatever the number of
grid intervals.

Rounding. Every operation whose floating-point result may be inexact is rounded outwards:
``+ - * /`` and ``sqr`` move the computed end points at least one ulp outwards
(round-to-nearest is within half an ulp, so the enclosure stays sound), as
``x +- (|x| eps + eta)`` with ``eta`` the smallest subnormal: ``|x| eps`` is at least the
spacing of the floats around ``x`` and ``eta`` covers ``x = 0`` and subnormals, so the rounded
result lies at or beyond ``np.nextafter(x, +-inf)`` (at most ~2 ulps further out). Three
vectorised multiply/add calls are several times faster than ``np.nextafter``, which numpy
evaluates element by element through libm. A wrong-signed infinite end point (only from an
overflow) becomes NaN, which every check treats as not certified;
sums over an axis subtract/add the a-priori error bound of floating-point summation
(gamma_{n-1} * sum|x_i|, Higham, *Accuracy and Stability of Numerical Algorithms*, Thm 4.1,
valid for any summation order); the elementary functions ``cos``, ``sin``, ``arccos``,
``atan2``, ``exp`` are widened by an absolute/relative margin of several ulps, which covers
the error of numpy's (not correctly rounded) implementations. Exact operations (negation,
end-point selection, hull, intersection) are not rounded. Underflow into subnormal numbers
is not guarded (all quantities here are far from 1e-300).
"""

from __future__ import annotations

import numpy as np

EPS = np.finfo(float).eps
_INF = np.inf
_TINY = np.finfo(float).tiny


_ETA = 5e-324  # smallest subnormal


def _down(x):
    """A float <= ``np.nextafter(x, -inf)`` (see the module docstring on rounding)."""
    d = np.abs(x) * EPS
    d += _ETA
    return x - d


def _up(x):
    """A float >= ``np.nextafter(x, inf)`` (see the module docstring on rounding)."""
    d = np.abs(x) * EPS
    d += _ETA
    d += x
    return d


class Interval:
    """Array of scalar intervals ``[lo, hi]`` (component-wise ``lo <= hi``).

    ``Interval(lo, hi)``; ``Interval(x)`` is the degenerate interval ``[x, x]``.
    Arithmetic with plain numbers or arrays treats them as degenerate intervals.
    """

    __slots__ = ("lo", "hi")
    __array_priority__ = 1000  # make ndarray + Interval dispatch to Interval.__radd__

    def __init__(self, lo, hi=None):
        lo = np.asarray(lo, dtype=float)
        if hi is None:
            hi = lo
        else:
            hi = np.asarray(hi, dtype=float)
            if hi.shape != lo.shape:  # keep the invariant lo.shape == hi.shape
                lo, hi = np.broadcast_arrays(lo, hi)
        self.lo = lo
        self.hi = hi

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_center_radius(cls, center, radius) -> "Interval":
        """``[c - r, c + r]`` (the centre/radius form of Sec. IV-A), rounded outwards."""
        c = np.asarray(center, float)
        r = np.asarray(radius, float)
        return cls(_down(c - r), _up(c + r))

    @classmethod
    def symmetric(cls, radius) -> "Interval":
        """``[-r, r]`` (exact)."""
        r = np.asarray(radius, float)
        return cls(-r, r)

    @classmethod
    def hull_of(cls, samples, axis=0) -> "Interval":
        """Smallest interval containing ``samples`` along ``axis`` (exact)."""
        s = np.asarray(samples, float)
        return cls(s.min(axis=axis), s.max(axis=axis))

    # ------------------------------------------------------------------ properties
    @property
    def shape(self):
        return self.lo.shape

    @property
    def mid(self) -> np.ndarray:
        """Centre ``(lo + hi) / 2`` (a point, not an enclosure)."""
        return 0.5 * (self.lo + self.hi)

    @property
    def rad(self) -> np.ndarray:
        """Radius such that ``[mid - rad, mid + rad]`` contains the interval (rounded up)."""
        m = self.mid
        return _up(np.maximum(self.hi - m, m - self.lo))

    @property
    def width(self) -> np.ndarray:
        return self.hi - self.lo

    @property
    def mag(self) -> np.ndarray:
        """Magnitude ``max |x|`` over the interval (exact)."""
        return np.maximum(np.abs(self.lo), np.abs(self.hi))

    @property
    def mig(self) -> np.ndarray:
        """Mignitude ``min |x|`` over the interval (exact)."""
        return np.where((self.lo <= 0) & (self.hi >= 0), 0.0, np.minimum(np.abs(self.lo), np.abs(self.hi)))

    def as_array(self) -> np.ndarray:
        """``[..., 2]`` array of ``[lo, hi]``."""
        return np.stack([self.lo, self.hi], axis=-1)

    def contains(self, x, rtol: float = 0.0, atol: float = 0.0) -> np.ndarray:
        """Element-wise ``lo - tol <= x <= hi + tol`` with ``tol = atol + rtol * mag``."""
        tol = atol + rtol * self.mag
        x = np.asarray(x, float)
        return (x >= self.lo - tol) & (x <= self.hi + tol)

    def is_subset(self, other: "Interval") -> np.ndarray:
        return (self.lo >= other.lo) & (self.hi <= other.hi)

    def __getitem__(self, idx) -> "Interval":
        return _new(self.lo[idx], self.hi[idx])

    def __len__(self):
        return self.shape[0]

    def __repr__(self):
        return f"Interval(lo={self.lo!r}, hi={self.hi!r})"

    def copy(self) -> "Interval":
        return Interval(np.array(self.lo), np.array(self.hi))

    # ------------------------------------------------------------------ arithmetic
    def __neg__(self):
        return _new(-self.hi, -self.lo)

    def __pos__(self):
        return self

    def __add__(self, other):
        if isinstance(other, Interval):
            return _new(_down(self.lo + other.lo), _up(self.hi + other.hi))
        o = other if isinstance(other, float) else np.asarray(other, float)
        return _new(_down(self.lo + o), _up(self.hi + o))

    __radd__ = __add__

    def __sub__(self, other):
        if isinstance(other, Interval):
            return _new(_down(self.lo - other.hi), _up(self.hi - other.lo))
        o = other if isinstance(other, float) else np.asarray(other, float)
        return _new(_down(self.lo - o), _up(self.hi - o))

    def __rsub__(self, other):
        o = other if isinstance(other, float) else np.asarray(other, float)
        return _new(_down(o - self.hi), _up(o - self.lo))

    def __mul__(self, other):
        if isinstance(other, Interval):
            p1 = self.lo * other.lo
            p2 = self.lo * other.hi
            p3 = self.hi * other.lo
            p4 = self.hi * other.hi
            lo = np.minimum(np.minimum(p1, p2), np.minimum(p3, p4))
            hi = np.maximum(np.maximum(p1, p2), np.maximum(p3, p4))
            return _new(_down(lo), _up(hi))
        if isinstance(other, (float, int)):
            o = float(other)
            if o >= 0.0:
                return _new(_down(self.lo * o), _up(self.hi * o))
            return _new(_down(self.hi * o), _up(self.lo * o))
        o = np.asarray(other, float)
        a, b = self.lo * o, self.hi * o
        return _new(_down(np.minimum(a, b)), _up(np.maximum(a, b)))

    __rmul__ = __mul__

    def reciprocal(self) -> "Interval":
        """``1/[b] = [1/hi, 1/lo]`` for ``0 not in [b]``; ``[-inf, inf]`` where it is."""
        zero_in = (self.lo <= 0) & (self.hi >= 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            lo = np.where(zero_in, -_INF, _down(1.0 / self.hi))
            hi = np.where(zero_in, _INF, _up(1.0 / self.lo))
        return _new(lo, hi)

    def __truediv__(self, other):
        if isinstance(other, Interval):
            return self * other.reciprocal()
        if isinstance(other, (float, int)):
            o = float(other)
            if o > 0.0:
                return _new(_down(self.lo / o), _up(self.hi / o))
        o = np.asarray(other, float)
        with np.errstate(divide="ignore", invalid="ignore"):
            a, b = self.lo / o, self.hi / o
        return _new(_down(np.minimum(a, b)), _up(np.maximum(a, b)))

    def __rtruediv__(self, other):
        return Interval(np.asarray(other, float)) * self.reciprocal()

    def sqr(self) -> "Interval":
        """``{x^2 | x in [x]}`` (tighter than ``[x]*[x]``)."""
        a, b = self.lo * self.lo, self.hi * self.hi
        zero_in = (self.lo <= 0) & (self.hi >= 0)
        lo = np.where(zero_in, 0.0, _down(np.minimum(a, b)))
        return _new(lo, _up(np.maximum(a, b)))

    def abs(self) -> "Interval":
        return Interval(self.mig, self.mag)

    def sum(self, axis=-1) -> "Interval":
        """Sum along ``axis``, rounded outwards: short axes (<= 4) add term by term with
        outward rounding of every partial sum; longer ones add the a-priori error bound of
        floating-point summation, gamma_{n-1} * sum |x_i|."""
        n = self.lo.shape[axis]
        if n <= 4:
            if axis == -1 or axis == self.lo.ndim - 1:
                lo, hi = self.lo, self.hi
                slo, shi = lo[..., 0], hi[..., 0]
                for i in range(1, n):
                    slo = _down(slo + lo[..., i])
                    shi = _up(shi + hi[..., i])
                return _new(slo, shi)
            lo = np.moveaxis(self.lo, axis, 0)
            hi = np.moveaxis(self.hi, axis, 0)
            slo, shi = lo[0], hi[0]
            for i in range(1, n):
                slo = _down(slo + lo[i])
                shi = _up(shi + hi[i])
            return _new(slo, shi)
        lo = self.lo.sum(axis=axis)
        hi = self.hi.sum(axis=axis)
        g = _gamma(n - 1)
        return _new(
            lo - g * np.abs(self.lo).sum(axis=axis) - n * _TINY, hi + g * np.abs(self.hi).sum(axis=axis) + n * _TINY
        )

    def hull(self, other: "Interval") -> "Interval":
        return _new(np.minimum(self.lo, other.lo), np.maximum(self.hi, other.hi))

    def intersect(self, other: "Interval") -> "Interval":
        """Intersection; where empty (cannot happen for two enclosures of the same set) the
        result has ``lo > hi``."""
        return _new(np.maximum(self.lo, other.lo), np.minimum(self.hi, other.hi))

    def widen(self, absolute=0.0, relative=0.0) -> "Interval":
        """Widen by ``absolute + relative * mag`` on both sides (rounded outwards)."""
        m = absolute + relative * self.mag
        return Interval(_down(self.lo - m), _up(self.hi + m))

    def transpose(self, axes=None) -> "Interval":
        return Interval(np.transpose(self.lo, axes), np.transpose(self.hi, axes))

    def swapaxes(self, a, b) -> "Interval":
        return Interval(np.swapaxes(self.lo, a, b), np.swapaxes(self.hi, a, b))


def _new(lo: np.ndarray, hi: np.ndarray) -> Interval:
    """Interval from two float arrays of equal shape, without checks (internal fast path)."""
    obj = object.__new__(Interval)
    obj.lo = lo
    obj.hi = hi
    return obj


def _gamma(n: int) -> float:
    u = EPS / 2
    return n * u / (1 - n * u)


def point(x) -> Interval:
    """Degenerate interval ``[x, x]``."""
    return Interval(x)


def _stack(arrays, axis=-1) -> np.ndarray:
    """``np.stack`` of equally shaped arrays (no checks; a new axis per array and one
    ``np.concatenate``, a few times cheaper than ``np.stack`` for the small arrays here)."""
    first = np.asarray(arrays[0])
    ax = axis % (first.ndim + 1)
    idx = (slice(None),) * ax + (None,)
    return np.concatenate([np.asarray(a)[idx] for a in arrays], axis=ax)


def _clip(x, lo, hi):
    """``np.clip`` as two ufunc calls (``np.clip`` has a slow Python-level wrapper)."""
    return np.minimum(np.maximum(x, lo), hi)


def stack(intervals, axis=-1) -> Interval:
    """Stack equally shaped intervals along a new axis (like ``np.stack``)."""
    return _new(_stack([i.lo for i in intervals], axis=axis), _stack([i.hi for i in intervals], axis=axis))


def concatenate(intervals, axis=0) -> Interval:
    return _new(
        np.concatenate([i.lo for i in intervals], axis=axis), np.concatenate([i.hi for i in intervals], axis=axis)
    )


# ---------------------------------------------------------------------- elementary functions
def cos(x: Interval) -> Interval:
    """Exact range of ``cos`` over each interval, widened by the evaluation error.

    cos is monotone between multiples of pi: the range is spanned by the end points, plus
    +1 where the interval contains an even multiple of pi and -1 where it contains an odd one.
    """
    a, b = x.lo, x.hi
    ca, cb = np.cos(a), np.cos(b)
    lo = np.minimum(ca, cb)
    hi = np.maximum(ca, cb)
    two_pi = 2.0 * np.pi
    has_max = np.ceil(a / two_pi) * two_pi <= b
    has_min = np.ceil((a - np.pi) / two_pi) * two_pi + np.pi <= b
    full = (b - a) >= two_pi
    hi = np.where(has_max | full, 1.0, hi)
    lo = np.where(has_min | full, -1.0, lo)
    m = 8.0 * EPS * (1.0 + np.maximum(np.abs(a), np.abs(b)))
    return _new(np.maximum(lo - m, -1.0), np.minimum(hi + m, 1.0))


def sin(x: Interval) -> Interval:
    """Range of ``sin`` (``sin x = cos(x - pi/2)``; the shift error is in cos's margin)."""
    return cos(Interval(x.lo - 0.5 * np.pi, x.hi - 0.5 * np.pi))


def cos_sin(x: Interval) -> tuple[Interval, Interval]:
    """``(cos([x]), sin([x]))`` in one call."""
    both = cos(_new(_stack([x.lo, x.lo - 0.5 * np.pi], 0), _stack([x.hi, x.hi - 0.5 * np.pi], 0)))
    return both[0], both[1]


def sqr(x: Interval) -> Interval:
    return x.sqr()


def sqrt(x: Interval) -> Interval:
    """``sqrt`` on the non-negative part (``lo`` clipped at 0)."""
    lo = np.sqrt(np.maximum(x.lo, 0.0))
    hi = np.sqrt(np.maximum(x.hi, 0.0))
    return Interval(np.maximum(_down(lo), 0.0), _up(hi))


def exp(x: Interval) -> Interval:
    m = 8.0 * EPS
    return Interval(np.exp(x.lo) * (1 - m), np.exp(x.hi) * (1 + m))


def arccos(x: Interval) -> Interval:
    """``arccos`` (decreasing) of the part of ``[x]`` inside ``[-1, 1]``; NaN where the
    interval lies entirely outside."""
    lo = _clip(x.lo, -1.0, 1.0)
    hi = _clip(x.hi, -1.0, 1.0)
    bad = (x.lo > 1.0) | (x.hi < -1.0)
    m = 16.0 * EPS
    r_lo = np.maximum(np.arccos(hi) - m, 0.0)
    r_hi = np.minimum(np.arccos(lo) + m, np.pi)
    return Interval(np.where(bad, np.nan, r_lo), np.where(bad, np.nan, r_hi))


def atan2(y: Interval, x: Interval) -> Interval:
    """Range of the angle ``atan2(y, x)`` over each box ``[x] x [y]``.

    For a box that does not contain the origin and does not cross the branch cut (the
    negative x axis) the angle is extreme at corners. Boxes that contain the origin or
    straddle the cut get ``[-pi, pi]``.
    """
    corners = _stack(
        [np.arctan2(y.lo, x.lo), np.arctan2(y.lo, x.hi), np.arctan2(y.hi, x.lo), np.arctan2(y.hi, x.hi)], 0
    )
    lo = corners.min(axis=0)
    hi = corners.max(axis=0)
    cut = (x.lo <= 0) & (y.lo <= 0) & (y.hi >= 0)  # origin inside or the cut crossed
    m = 16.0 * EPS
    lo = np.where(cut, -np.pi, lo - m)
    hi = np.where(cut, np.pi, hi + m)
    return Interval(lo, hi)


# ---------------------------------------------------------------------- matrices
def matvec(a: Interval, x: Interval) -> Interval:
    """Interval matrix-vector product ``[A][x]`` (Sec. IV-A): ``(..., m, n) x (..., n)``."""
    xe = _new(x.lo[..., None, :], x.hi[..., None, :])
    return (a * xe).sum(axis=-1)


class LinearMap:
    """A constant point matrix ``A`` ``(m, n)`` prepared for products with interval vectors
    (``A(x)`` = :func:`point_matvec`), its positive/negative parts computed once."""

    __slots__ = ("a", "ap", "an", "aabs", "g")

    def __init__(self, a):
        self.a = np.array(a, float)
        self.ap = np.maximum(self.a, 0.0).T.copy()
        self.an = np.minimum(self.a, 0.0).T.copy()
        self.aabs = np.abs(self.a).T.copy()
        self.g = _gamma(self.a.shape[-1] + 2)

    def __call__(self, x: "Interval") -> "Interval":
        lo = x.lo @ self.ap + x.hi @ self.an
        hi = x.hi @ self.ap + x.lo @ self.an
        err = self.g * (np.maximum(np.abs(x.lo), np.abs(x.hi)) @ self.aabs) + 4 * _TINY
        return _new(_down(lo - err), _up(hi + err))


def point_matvec(a, x: Interval) -> Interval:
    """Product of a point matrix ``a`` ``(m, n)`` with interval vectors ``x`` ``(..., n)``:
    ``lo = A+ lo + A- hi``, ``hi = A+ hi + A- lo`` (A+/A- the positive/negative parts), plus the
    a-priori rounding error ``gamma_{n+2} |A| mag(x)`` (Higham, Thm 3.5)."""
    return (a if isinstance(a, LinearMap) else LinearMap(a))(x)


def matmul(a: Interval, b: Interval) -> Interval:
    """Interval matrix product ``(..., m, k) x (..., k, n)``."""
    ae = Interval(a.lo[..., :, :, None], a.hi[..., :, :, None])
    be = Interval(b.lo[..., None, :, :], b.hi[..., None, :, :])
    return (ae * be).sum(axis=-2)


def symmetric_eigenvalues_3x3(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eigenvalues (ascending) of real symmetric 3x3 matrices ``(..., 3, 3)`` in closed form
    (trigonometric solution of the characteristic cubic), and an error bound ``err`` such
    that each true eigenvalue lies within ``+-err`` of the returned one.

    The closed form is vectorised and ~10x faster than ``np.linalg.eigvalsh`` on a stack of
    68 matrices. Its error is dominated by ``arccos`` near +-1 (nearly repeated
    eigenvalues), of order ``sqrt(eps) * p`` with ``p`` the spread of the spectrum; the
    returned bound is ``1e-6 p + 64 eps ||A||_F``, a wide safety factor over that.
    """
    a = np.asarray(a, float)
    a11, a22, a33 = a[..., 0, 0], a[..., 1, 1], a[..., 2, 2]
    a12, a13, a23 = a[..., 0, 1], a[..., 0, 2], a[..., 1, 2]
    p1 = a12 * a12 + a13 * a13 + a23 * a23
    q = (a11 + a22 + a33) / 3.0
    b11, b22, b33 = a11 - q, a22 - q, a33 - q
    p2 = b11 * b11 + b22 * b22 + b33 * b33 + 2.0 * p1
    p = np.sqrt(p2 / 6.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_p = np.where(p > 0, 1.0 / p, 0.0)
    c11, c22, c33 = b11 * inv_p, b22 * inv_p, b33 * inv_p
    c12, c13, c23 = a12 * inv_p, a13 * inv_p, a23 * inv_p
    det_b = c11 * (c22 * c33 - c23 * c23) - c12 * (c12 * c33 - c23 * c13) + c13 * (c12 * c23 - c22 * c13)
    r = np.clip(det_b / 2.0, -1.0, 1.0)
    phi = np.arccos(r) / 3.0
    l_max = q + 2.0 * p * np.cos(phi)
    l_min = q + 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0)
    l_mid = 3.0 * q - l_max - l_min
    fro = np.sqrt(a11 * a11 + a22 * a22 + a33 * a33 + 2.0 * p1)
    err = 1e-6 * p + 64.0 * EPS * fro
    return np.stack([l_min, l_mid, l_max], axis=-1), err, fro


def rohn_eigenvalue_bounds(m: Interval, scaled: bool = True, floors=(1e-3, 1e-2, 1e-1)) -> Interval:
    """Enclosure ``[lambda_min, lambda_max]`` of the eigenvalues of every symmetric matrix in
    ``[M]`` (eq. 39, Rohn [37]): ``[lambda_min(M_c) - rho(M_eps), lambda_max(M_c) + rho(M_eps)]``.

    Sound by Weyl's inequality: for ``M = M_c + E`` with ``|E| <= M_eps`` element-wise,
    ``|lambda_i(M) - lambda_i(M_c)| <= ||E||_2 <= rho(|E|) <= rho(M_eps)`` (Perron-Frobenius);
    ``rho(M_eps)`` is bounded by the largest row sum of the non-negative ``M_eps``. The upper
    end returned is the (cheaper, also sound) row-sum bound ``max_i sum_j mag(M_ij)``; the
    methods of the paper only use the lower end.

    ``scaled``: also use the diagonally scaled form of the same argument and keep the larger
    lower end. For any positive diagonal ``D``, ``x^T E x >= -|x|^T M_eps |x| >=
    -rho(D^-1 M_eps D^-1) x^T D^2 x``, hence ``M >= M_c - rho_D D^2`` (Loewner order) and
    ``lambda_min(M) >= lambda_min(M_c - rho_D D^2)``; ``D = I`` is Rohn's bound. With
    ``D^2 = max(diag(M_eps), floor * diag(M_c))`` (for each of ``floors``, keeping the best
    bound) the subtracted matrix is concentrated on the joints whose inertia actually varies
    over the box, so a light distal link (small
    lambda_min, nearly constant) is not swamped by the variation of the proximal entries: for
    the cell's arm plain Rohn is negative on most 15 ms boxes of a fast motion
    (rho(M_eps) ~ 0.02-0.04 > lambda_min ~ 0.008 kg m^2), the scaled bound is within a few
    percent of the true minimum.

    Input ``(..., 3, 3)``; output ``(...)``.
    """
    c = m.mid
    c = 0.5 * (c + np.swapaxes(c, -1, -2))
    eps_m = _up(np.maximum(m.hi - c, c - m.lo))
    eps_m = np.maximum(eps_m, np.swapaxes(eps_m, -1, -2))
    rho = _up(eps_m.sum(axis=-1).max(axis=-1) * (1 + 4 * EPS))  # >= rho(M_eps)
    eye = np.eye(3)
    plain = c - rho[..., None, None] * eye  # Rohn (D = I)
    if scaled:
        fl = np.asarray(floors, float).reshape((-1,) + (1,) * (c.ndim - 1))
        de = np.diagonal(eps_m, axis1=-2, axis2=-1)
        dc = np.abs(np.diagonal(c, axis1=-2, axis2=-1))
        d2 = np.maximum(np.maximum(de, fl * dc), _TINY * 1e10)  # (F, ..., 3)
        dinv = 1.0 / np.sqrt(d2)
        f = eps_m * (dinv[..., :, None] * dinv[..., None, :])
        # rho_D <= largest row sum of the non-negative f (computed with rounding: margin)
        rho_d = _up(f.sum(axis=-1).max(axis=-1) * (1 + 16 * EPS))
        cands = np.concatenate([plain[None], c - rho_d[..., None, None] * (eye * (d2 * (1 + 8 * EPS))[..., None, :])])
    else:
        cands = plain[None]
    lo = _lambda_min_lower(cands).max(axis=0)
    # upper end: lambda_max <= ||M||_inf <= largest row sum of mag([M]) (Gershgorin)
    hi = _up(m.mag.sum(axis=-1).max(axis=-1) * (1 + 4 * EPS))
    return Interval(_down(lo), hi)


def _lambda_min_lower(a: np.ndarray) -> np.ndarray:
    """Lower bound of the smallest eigenvalue of symmetric 3x3 matrices ``(..., 3, 3)``: the
    closed form of :func:`symmetric_eigenvalues_3x3` minus its error bound."""
    a11, a22, a33 = a[..., 0, 0], a[..., 1, 1], a[..., 2, 2]
    a12, a13, a23 = a[..., 0, 1], a[..., 0, 2], a[..., 1, 2]
    p1 = a12 * a12 + a13 * a13 + a23 * a23
    q = (a11 + a22 + a33) / 3.0
    b11, b22, b33 = a11 - q, a22 - q, a33 - q
    p = np.sqrt((b11 * b11 + b22 * b22 + b33 * b33 + 2.0 * p1) / 6.0)
    det_b = b11 * (b22 * b33 - a23 * a23) - a12 * (a12 * b33 - a23 * a13) + a13 * (a12 * a23 - b22 * a13)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(p > 0, det_b / (2.0 * p * p * p), 0.0)
    phi = np.arccos(_clip(r, -1.0, 1.0)) / 3.0
    l_min = q + 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0)
    fro = np.sqrt(a11 * a11 + a22 * a22 + a33 * a33 + 2.0 * p1)
    return l_min - (1e-6 * p + 72.0 * EPS * fro)

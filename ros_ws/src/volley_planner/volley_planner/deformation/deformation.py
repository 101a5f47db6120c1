"""Spline deformation of a task-space trajectory (paper Sec. III, eqs. 13-14, Appendix A).

The deformed trajectory is the original one, translated, plus a spline (eq. 13):

    x_d(t) = x_o(t) + δx_i + x_s(t),        δx_i = x_d(t_0) - x_o(t_0).

It solves problem (1) without the inequality constraints (1e): minimise the n-th-derivative
deviation J = ∫ ||x_d^(n) - x_o^(n)||² dt (eq. 1a) = ∫ ||x_s^(n)||² dt subject to the full
state up to the (n-1)-th derivative at every boundary time t_b = [t_0, t_s1, ..., t_f]
(eqs. 1b, 1c). Because the whole state up to n-1 is prescribed at every boundary time (the
hit at t_h included), the variations η of Appendix A (eq. 44) vanish with n-1 derivatives at
*every* boundary, so the problem splits into one independent two-point Hermite problem per
interval: x_s^(2n) = 0 inside each interval (eq. 48), hence x_s is a polynomial of degree
2n-1 per interval (eqs. 14, 49) fixed by its 2n end conditions. At an interior boundary x_s is
C^(n-1) (the prescribed derivatives), and in general not C^n: the n-th and higher derivatives
jump there. (Prescribing only positions at an interior point would instead give the C^(2n-2)
natural spline; that is not the paper's problem.) n = 1, 2, 3, 4: linear, cubic, quintic,
septic pieces, preserving velocity, acceleration, jerk, snap of x_o.

The differences the spline has to make up are, per boundary j and derivative k < n,

    D[j, k] = x_db^(k)(t_j) - x_o^(k)(t_j) - [k == 0] δx_i          (D[0, 0] = 0),

i.e. the paper's C̄_2 = C̄ - C̄_1 (eq. 13) extended to the derivative conditions (1c).

Representation (the interface the Bernstein/bounds code builds on): per interval j the spline
part is a polynomial in the *normalised local time* s = (t - t_j) / (t_{j+1} - t_j) ∈ [0, 1],

    x_s(t) = Σ_{i=0}^{2n-1} coeffs[j, i] s^i,     coeffs shape (K, 2n, d), ascending powers,

and d^k x_s/dt^k = h_j^(-k) d^k/ds^k of it, h_j = t_{j+1} - t_j. In s every interval is the same
Hermite problem, so one constant exact-rational matrix (hermite_matrix) maps the scaled end
data [h^k D[j, k]]_k, [h^k D[j+1, k]]_k to the coefficients; boundary conditions then hold to
rounding (~1e-15 relative) in s, whatever the interval length.

No rclpy here: this is the pure library the deformation planner node calls.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
from functools import lru_cache
from math import factorial
from typing import Callable, Sequence, Union

import numpy as np

from volley_planner.bounds.bernstein import PiecewiseForm

MAX_ORDER = 4  # n = 1..4 (linear .. septic) as in the paper

# x_o at the boundary times: either an array (K+1, >=n, d) of states x_o^(k)(t_j), or a
# callable original(times, k) -> (len(times), d) giving the k-th derivative of x_o.
OriginalStates = Union[np.ndarray, Callable[[np.ndarray, int], np.ndarray]]


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)  # own copy
    a.setflags(write=False)
    return a


def falling_factorial(i: np.ndarray, r: int) -> np.ndarray:
    """i (i-1) ... (i-r+1), the factor d^r/ds^r puts on s^i (0 where i < r)."""
    i = np.asarray(i)
    out = np.ones(i.shape)
    for q in range(r):
        out = out * (i - q)
    return np.where(i >= r, out, 0.0)


def _vandermonde(s: np.ndarray, columns: int) -> np.ndarray:
    """[1, s, s², ...] rows (np.vander is several times slower for these small widths)."""
    v = np.empty((s.size, columns))
    v[:, 0] = 1.0
    for i in range(1, columns):
        np.multiply(v[:, i - 1], s, out=v[:, i])
    return v


@lru_cache(maxsize=None)
def hermite_matrix(order: int) -> np.ndarray:
    """Matrix H (2n, 2n) of the two-point Hermite problem of degree 2n-1 on s ∈ [0, 1].

    coeffs = H @ [p(0), p'(0), ..., p^(n-1)(0), p(1), p'(1), ..., p^(n-1)(1)], with coeffs the
    ascending power-basis coefficients of the unique polynomial p of degree 2n-1 with those
    end derivatives (d/ds). Inverted exactly in rationals, then rounded once to float.
    """
    if not 1 <= order <= MAX_ORDER:
        raise ValueError(f"order must be 1..{MAX_ORDER}, got {order}")
    m = 2 * order
    # Rows: derivative k at s=0 is k! c_k; at s=1 it is Σ_i i!/(i-k)! c_i.
    a = [[Fraction(factorial(k)) if i == k else Fraction(0) for i in range(m)] for k in range(order)]
    a += [
        [Fraction(factorial(i) // factorial(i - k)) if i >= k else Fraction(0) for i in range(m)] for k in range(order)
    ]
    inv = [[Fraction(int(r == c)) for c in range(m)] for r in range(m)]
    for col in range(m):  # Gauss-Jordan, exact
        piv = next(r for r in range(col, m) if a[r][col] != 0)
        a[col], a[piv], inv[col], inv[piv] = a[piv], a[col], inv[piv], inv[col]
        p = a[col][col]
        a[col] = [v / p for v in a[col]]
        inv[col] = [v / p for v in inv[col]]
        for r in range(m):
            if r != col and a[r][col] != 0:
                f = a[r][col]
                a[r] = [x - f * y for x, y in zip(a[r], a[col])]
                inv[r] = [x - f * y for x, y in zip(inv[r], inv[col])]
    return _frozen([[float(v) for v in row] for row in inv])


@dataclass(frozen=True)
class BoundaryConditions:
    """Desired boundary states of the deformed motion (eqs. 1b, 1c).

    times:  (K+1,) strictly increasing boundary times t_b = [t_0, t_s..., t_f] (s).
    states: (K+1, n_derivs, d); states[j, k] = x_db^(k)(times[j]), k = 0 .. n_derivs-1.
    """

    times: np.ndarray
    states: np.ndarray

    def __post_init__(self):
        times = _frozen(self.times)
        states = _frozen(self.states)
        if times.ndim != 1 or times.size < 2:
            raise ValueError(f"times must be 1-D with >= 2 entries, got shape {times.shape}")
        if not np.all(np.isfinite(times)) or np.any(np.diff(times) <= 0):
            raise ValueError("times must be finite and strictly increasing")
        if states.ndim != 3 or states.shape[0] != times.size or states.shape[1] < 1:
            raise ValueError(f"states must have shape ({times.size}, n_derivs, d), got {states.shape}")
        if not np.all(np.isfinite(states)):
            raise ValueError("states must be finite")
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "states", states)

    @classmethod
    def from_derivatives(cls, times: Sequence[float], derivatives: Sequence[np.ndarray]) -> "BoundaryConditions":
        """From [x (K+1, d), ẋ (K+1, d), ...]: positions, velocities, ... at the boundary times."""
        return cls(times, np.stack([np.asarray(v, float) for v in derivatives], axis=1))

    @property
    def n_boundaries(self) -> int:
        return self.times.size

    @property
    def n_derivs(self) -> int:
        return self.states.shape[1]

    @property
    def dim(self) -> int:
        return self.states.shape[2]


def times_in_span(t, breakpoints: np.ndarray, span: str = "") -> tuple[np.ndarray, bool]:
    """``t`` as a 1-d float array and whether it was a scalar; raises unless every t lies in
    [t_0, t_K] of ``breakpoints`` (to 1e-12 relative); ``span`` names it in the message."""
    t = np.asarray(t, dtype=float)
    scalar = t.ndim == 0
    t = np.atleast_1d(t)
    b = breakpoints
    tol = 1e-12 * max(1.0, abs(b[0]), abs(b[-1]))
    if t.size and (t.min() < b[0] - tol or t.max() > b[-1] + tol):
        raise ValueError(f"t outside {span}[{b[0]}, {b[-1]}]")
    return t, scalar


@dataclass(frozen=True)
class Deformation(PiecewiseForm):
    """Result of deform_trajectory: x_d = x_o + offset + x_s (eq. 13).

    breakpoints: (K+1,) the boundary times.
    coeffs:      (K, 2n, d) power-basis coefficients of x_s per interval in normalised local
                 time s = (t - breakpoints[j]) / (breakpoints[j+1] - breakpoints[j]) ∈ [0, 1],
                 ascending powers (eq. 14 per interval). Time derivatives: divide the s-
                 derivative by the interval length to the power k.
    offset:      (d,) the translation δx_i = x_d(t_0) - x_o(t_0) (eq. 13).
    """

    breakpoints: np.ndarray
    coeffs: np.ndarray
    offset: np.ndarray

    def __post_init__(self):
        for name in ("breakpoints", "coeffs", "offset"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))
        k, m, d = self.coeffs.shape
        if self.breakpoints.shape != (k + 1,) or m % 2 or self.offset.shape != (d,):
            raise ValueError("inconsistent shapes of breakpoints, coeffs, offset")

    @property
    def order(self) -> int:
        """n: the preserved derivative; x_s pieces have degree 2n-1."""
        return self.coeffs.shape[1] // 2

    def evaluate(self, t, derivative: int = 0) -> np.ndarray:
        """x_s^(derivative)(t), shape (len(t), d) (or (d,) for scalar t).

        t must lie in [t_0, t_K]. At an interior boundary the right interval is used; the two
        sides agree up to derivative n-1, higher derivatives jump there (see module doc).
        """
        t, scalar = times_in_span(t, self.breakpoints, "the deformation's time span ")
        b = self.breakpoints
        if derivative < 0:
            raise ValueError("derivative must be >= 0")
        out = np.zeros((t.size, self.dim))
        if derivative > self.degree or t.size == 0:
            return out[0] if scalar else out
        order = None
        if t.size > 1 and np.any(t[1:] < t[:-1]):  # evaluate sorted, scatter back
            order = np.argsort(t, kind="stable")
            t = t[order]
        # Samples of interval j: t in [b_j, b_{j+1}) (the last interval also takes t = b_K).
        cuts = np.concatenate(([0], np.searchsorted(t, b[1:-1], side="left"), [t.size]))
        powers = np.arange(derivative, self.degree + 1)
        ff = falling_factorial(powers, derivative)[:, None]
        h = np.diff(b)
        for jj in range(b.size - 1):  # loop over intervals (few), never over samples
            lo, hi = cuts[jj], cuts[jj + 1]
            if hi > lo:
                s = (t[lo:hi] - b[jj]) / h[jj]
                c = self.coeffs[jj, derivative:] * (ff / h[jj] ** derivative)
                out[lo:hi] = _vandermonde(s, powers.size) @ c
        if order is not None:
            out[order] = out.copy()
        return out[0] if scalar else out

    def apply(self, x_o_samples: np.ndarray, t_samples, derivative: int = 0) -> np.ndarray:
        """x_d^(derivative) at t_samples from x_o^(derivative) sampled there (eq. 13).

        x_o_samples: (len(t_samples), d), the derivative-th derivative of x_o at t_samples.
        """
        x_o_samples = np.asarray(x_o_samples, dtype=float)
        x_s = self.evaluate(t_samples, derivative)
        if x_o_samples.shape != x_s.shape:
            raise ValueError(f"x_o_samples must have shape {x_s.shape}, got {x_o_samples.shape}")
        return x_o_samples + x_s + (self.offset if derivative == 0 else 0.0)


def original_states_at(original: OriginalStates, times: np.ndarray, order: int, dim: int) -> np.ndarray:
    """x_o^(k)(times[j]) for k < order as an array (len(times), order, dim)."""
    if callable(original):
        states = np.stack(
            [np.asarray(original(times, k), float).reshape(len(times), dim) for k in range(order)], axis=1
        )
    else:
        states = np.asarray(original, dtype=float)
        if states.ndim != 3 or states.shape[0] != len(times) or states.shape[1] < order or states.shape[2] != dim:
            raise ValueError(f"original states must have shape ({len(times)}, >={order}, {dim}), got {states.shape}")
        states = states[:, :order]
    if not np.all(np.isfinite(states)):
        raise ValueError("original states must be finite")
    return states


def states_from_samples(
    t_samples: np.ndarray, derivative_samples: Sequence[np.ndarray], times: np.ndarray
) -> np.ndarray:
    """Original states (len(times), len(derivative_samples), d) from sampled x_o, ẋ_o, ...

    derivative_samples[k] is x_o^(k) at t_samples, shape (len(t_samples), d). Exact where a
    boundary time is a sample time (the usual case: boundary times on the 1 ms grid, as the
    paper aligns its grids, Fig. 4); linear interpolation in between.
    """
    t_samples = np.asarray(t_samples, float)
    times = np.asarray(times, float)
    if times.min() < t_samples[0] or times.max() > t_samples[-1]:
        raise ValueError("boundary times outside the sampled original trajectory")
    i = np.clip(np.searchsorted(t_samples, times, side="right") - 1, 0, t_samples.size - 2)
    w = ((times - t_samples[i]) / (t_samples[i + 1] - t_samples[i]))[:, None]
    w[np.isclose(w, 0.0, rtol=0, atol=1e-9)] = 0.0
    w[np.isclose(w, 1.0, rtol=0, atol=1e-9)] = 1.0
    return np.stack([(1 - w) * np.asarray(x)[i] + w * np.asarray(x)[i + 1] for x in derivative_samples], axis=1)


def boundary_differences(desired: np.ndarray, original: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(D, δx_i): what x_s must make up at the boundaries after the translation (eq. 13).

    desired, original: (K+1, n, d) states. D[j, k] = desired - original - [k == 0] δx_i.
    """
    diff = desired - original
    offset = diff[0, 0].copy()
    diff[:, 0] -= offset
    diff[0, 0] = 0.0  # exactly: x_s(t_0) = 0 by construction
    return diff, offset


def hermite_coefficients(breakpoints: np.ndarray, diff: np.ndarray) -> np.ndarray:
    """coeffs (K, 2n, d) of x_s from the boundary differences D (K+1, n, d) (eq. 14)."""
    n = diff.shape[1]
    h = np.diff(breakpoints)
    scale = h[:, None] ** np.arange(n)[None, :]  # d^k/ds^k = h^k d^k/dt^k
    scale = np.concatenate((scale, scale), axis=1)[:, :, None]
    ends = np.concatenate((diff[:-1], diff[1:]), axis=1)  # (K, 2n, d): start data, end data
    return hermite_matrix(n) @ (ends * scale)


def deform_trajectory(
    conditions: BoundaryConditions, original: OriginalStates, order: int | None = None
) -> Deformation:
    """Spline deformation preserving the order-th derivative of x_o (Sec. III-B, eqs. 13-14).

    conditions: desired boundary states; the first `order` derivatives of each are imposed
                (order defaults to conditions.n_derivs; extra derivatives are then not used).
    original:   x_o at the boundary times: array (K+1, >=order, d) of x_o^(k)(t_j), or a
                callable original(times, k) -> (K+1, d) (see states_from_samples for
                sampled trajectories).
    order:      n in 1..4 (linear, cubic, quintic, septic x_s).
    """
    n = conditions.n_derivs if order is None else int(order)
    if not 1 <= n <= MAX_ORDER:
        raise ValueError(f"order must be 1..{MAX_ORDER}, got {n}")
    if conditions.n_derivs < n:
        raise ValueError(
            f"order {n} needs boundary states up to derivative {n - 1}, "
            f"conditions have {conditions.n_derivs} derivatives"
        )
    desired = conditions.states[:, :n]
    x_o = original_states_at(original, conditions.times, n, conditions.dim)
    diff, offset = boundary_differences(desired, x_o)
    return Deformation(conditions.times, hermite_coefficients(conditions.times, diff), offset)


class GridDeformer:
    """Lean deformation of one original motion on its fixed sample grid.

    The paper keeps boundary *times* fixed by the database motion and only moves boundary
    *states* (Sec. VI: the timing of fixed points remains unchanged after deformation), so the
    normalised local times of all samples, their interval, and the Vandermonde rows in s can
    be computed once per database motion. deform() then costs: boundary differences, one
    (2n x 2n) @ (K, 2n, d) product for the coefficients, one (N_j x 2n) @ (2n x d) product per
    interval. No Python loop over samples.
    """

    def __init__(
        self, breakpoints: Sequence[float], t_samples: Sequence[float], order: int, derivatives: Sequence[int] = (0,)
    ):
        self.breakpoints = _frozen(breakpoints)
        self.t_samples = _frozen(t_samples)
        self.order = int(order)
        hermite_matrix(self.order)  # validates order
        b, t = self.breakpoints, self.t_samples
        if np.any(np.diff(b) <= 0) or np.any(np.diff(t) < 0):
            raise ValueError("breakpoints must increase strictly, t_samples must be sorted")
        if t[0] < b[0] - 1e-12 or t[-1] > b[-1] + 1e-12:
            raise ValueError("t_samples outside the breakpoints")
        h = np.diff(b)
        m = 2 * self.order
        j = np.clip(np.searchsorted(b, t, side="right") - 1, 0, b.size - 2)
        cuts = np.searchsorted(j, np.arange(b.size))  # samples of interval jj: cuts[jj]:cuts[jj+1]
        self._slices = [slice(cuts[jj], cuts[jj + 1]) for jj in range(b.size - 1)]
        scale = h[:, None] ** np.arange(self.order)[None, :]
        self._scale = np.concatenate((scale, scale), axis=1)[:, :, None]
        self._vandermonde = {}
        for r in derivatives:
            mats = []
            for jj, sl in enumerate(self._slices):
                s = (t[sl] - b[jj]) / h[jj]
                powers = np.arange(m)
                with np.errstate(divide="ignore", invalid="ignore"):
                    v = np.where(powers >= r, s[:, None] ** np.maximum(powers - r, 0), 0.0)
                mats.append(v * falling_factorial(powers, r)[None, :] / h[jj] ** r)
            self._vandermonde[r] = mats

    def deformation(self, desired_states: np.ndarray, original_states: np.ndarray) -> Deformation:
        """The Deformation (coefficients, offset) for these boundary states, each (K+1, n, d)."""
        diff, offset = boundary_differences(np.asarray(desired_states, float), np.asarray(original_states, float))
        return Deformation(self.breakpoints, hermite_coefficients(self.breakpoints, diff), offset)

    def deform(
        self, x_o_samples: np.ndarray, desired_states: np.ndarray, original_states: np.ndarray, derivative: int = 0
    ) -> np.ndarray:
        """x_d^(derivative) at t_samples; x_o_samples is x_o^(derivative) there, (N, d)."""
        diff = desired_states - original_states
        offset = diff[0, 0].copy()
        diff[:, 0] -= offset
        ends = np.concatenate((diff[:-1], diff[1:]), axis=1)
        coeffs = hermite_matrix(self.order) @ (ends * self._scale)
        out = x_o_samples + offset if derivative == 0 else x_o_samples.copy()
        for sl, v, c in zip(self._slices, self._vandermonde[derivative], coeffs):
            out[sl] += v @ c
        return out

"""Laplacian trajectory editing (LTE), the discrete least squares of Sec. III-A (eqs. 2-12, 16).

The reference the spline deformation (deformation.py) is measured against: the trajectory is
sampled at n_d equidistant points, the n-th derivative is encoded by finite differences L
(eqs. 3, 4, 9-11), and

    [L; P̄] P = [Δ; C̄],   Δ = L P_o                                  (eqs. 8, 12)

is solved in the least-squares sense for the deformed samples P. Choices made here, and why:

* Stencil. L_n is the plain n-th forward difference Δ^n / Δt^n ((n_d - n) x n_d; binomial
  stencil). For n = 2 it is eq. 10. The central stencils printed for n = 1 and 3 (eqs. 9, 11;
  eq. 11 also lacks its factor 1/2) have the alternating sequence (-1)^i in their kernel
  (their symbol vanishes at the Nyquist frequency), so with boundary constraints alone the
  least squares is rank-deficient or returns an odd/even zig-zag instead of a spline. The
  forward difference has only the polynomials of degree < n in its kernel.
* Derivative constraints (1c). P̄ of eqs. 5-7 pins positions only; the paper's problem also
  prescribes derivatives up to n-1 at every boundary time. They are imposed as one-sided
  n-point differences on each side of a boundary sample, which is the same as pinning the
  n-1 neighbouring samples on each side to the boundary state's Taylor polynomial. This is
  first-order accurate, so LTE converges to the continuous (spline) solution as O(Δt).
* Hard constraints. Pinned samples are eliminated (exact), not weighted: the soft form needs
  weights of 1e6-1e8 to be tight, which squares into the normal equations' condition number,
  already ~ n_d^(2n), and loses the boundary accuracy. Eliminating keeps the normal matrix
  symmetric positive definite and banded (half-bandwidth n), solved by banded Cholesky
  (scipy.linalg.solveh_banded) in O(n_d n² d). solver="kkt" solves the same problem through
  the sparse KKT system with SuperLU (the general form; a cross-check).
* Conditioning. The normal matrix has condition ~ (n_seg/π)^(2n) (n_seg samples between
  boundaries): banded Cholesky loses all accuracy near n_seg ~ 10^4-10^5 for n = 2 and near
  n_seg ~ 10^3 for n = 3, 4. solver="differences" (single derivative only) computes the same
  least-squares minimiser with the n-th differences r = Δ^n Q as unknowns: per interval
  Q follows from its pinned start samples and r by the discrete Newton/Taylor formula, the
  pinned end samples become n linear equations G r = g with polynomial rows of distinct
  degrees, and min ||r||² s.t. G r = g is r = Gᵀ(G Gᵀ)⁻¹g, an n x n solve. O(n_d n d) and
  accurate to the rounding of the pinned samples (their k-th differences carry ~eps |Q| of
  noise, amplified ~n_seg^(k) on the way in; harmless at 1 ms spacing). For one derivative
  the minimiser is, per interval, the degree-(2n-1) polynomial in the sample index through
  the 2n pinned samples (the normal equations read Δ^(2n) Q = 0 at every free sample): the
  discrete twin of eq. 14, and why LTE converges to the spline. The banded Cholesky stays
  the default: it is the general sparse LTE solve (any Laplacian, eq. 16) the paper's
  method stands for.
* Unknown. We solve for Q = P - P_o. Because L annihilates translations and Δ = L P_o, the
  least squares for P is the same as ||L Q||² -> min with Q pinned to C̄ - P_o at the pinned
  samples: Q is the discrete δx_i + x_s of eq. 13, and no cancellation P ≈ P_o enters.
* Weighted sum (eq. 16). Rows of L_i are scaled by √(β_i Δt): the residual is then the
  Riemann sum of eq. 15 with the same β_i. Eq. 16 as printed scales rows by β_i, which
  weights the squared residuals by β_i², i.e. eq. 15 with β_i².
* Sample spacing. Δt = (t_nd - t_1)/(n_d - 1) (eq. 2 prints n_d; an off-by-one).
"""

from __future__ import annotations

from math import comb, factorial
from typing import Sequence

import numpy as np
import scipy.sparse as sp
from scipy.linalg import solveh_banded
from scipy.sparse.linalg import spsolve

from volley_planner.deformation.deformation import BoundaryConditions, MAX_ORDER


def difference_stencil(order: int) -> np.ndarray:
    """Forward n-th difference weights: (Δ^n p)_j = Σ_m stencil[m] p_{j+m}."""
    return np.array([(-1) ** (order - m) * comb(order, m) for m in range(order + 1)], float)


def difference_operator(n_samples: int, order: int, dt: float) -> sp.csr_matrix:
    """L_n: (n_samples - order, n_samples) sparse n-th forward difference / dt^n (eq. 10 for n=2)."""
    st = difference_stencil(order) / dt**order
    rows = n_samples - order
    return sp.diags(
        [np.full(rows, v) for v in st], offsets=list(range(order + 1)), shape=(rows, n_samples), format="csr"
    )


def _uniform_step(t_samples: np.ndarray) -> float:
    dt = (t_samples[-1] - t_samples[0]) / (t_samples.size - 1)
    if not np.allclose(np.diff(t_samples), dt, rtol=1e-9, atol=0):
        raise ValueError("LTE needs equidistant samples (eq. 2)")
    return dt


def pinned_samples(t_samples: np.ndarray, conditions: BoundaryConditions, order: int) -> tuple[np.ndarray, np.ndarray]:
    """(indices (M,), values (M, d)) of the samples the boundary conditions fix (eqs. 1b, 1c).

    Boundary times must be sample times. Around boundary j (sample i_j) the samples
    i_j + m, |m| < n, on the side(s) inside the trajectory take the Taylor polynomial
    Σ_{k<n} x_db^(k)(t_j) (m Δt)^k / k!, equivalent to one-sided n-point difference
    constraints on position and derivatives up to n-1.
    """
    t_samples = np.asarray(t_samples, float)
    dt = _uniform_step(t_samples)
    pos = (conditions.times - t_samples[0]) / dt
    idx = np.rint(pos).astype(int)
    if np.any(np.abs(pos - idx) > 1e-6) or idx[0] < 0 or idx[-1] > t_samples.size - 1:
        raise ValueError("LTE needs every boundary time on the sample grid")
    if np.any(np.diff(idx) < 2 * order - 1):
        raise ValueError(f"order {order} needs >= {2 * order - 1} sample steps between boundaries")
    n = order
    indices, values = [], []
    fact = np.array([factorial(k) for k in range(n)], float)
    for j, i in enumerate(idx):
        lo = 0 if j == 0 else -(n - 1)
        hi = 0 if j == idx.size - 1 else n - 1
        m = np.arange(lo, hi + 1)
        taylor = (m[:, None] * dt) ** np.arange(n)[None, :] / fact[None, :]  # (len(m), n)
        indices.append(i + m)
        values.append(taylor @ conditions.states[j, :n])
    return np.concatenate(indices), np.concatenate(values)


def _normal_matrix_banded(n_samples: int, weights: Sequence[float], dt: float) -> np.ndarray:
    """Upper banded storage ab (u+1, N) of Σ_i w_i L_iᵀ L_i, u = len(weights): ab[u-k, b] = N[b-k, b]."""
    u = len(weights)
    ab = np.zeros((u + 1, n_samples))
    for i, w in enumerate(weights, start=1):
        if w == 0.0:
            continue
        st = difference_stencil(i) / dt**i
        rows = n_samples - i
        for k in range(i + 1):
            for m in range(i + 1 - k):  # rows j touch (j+m, j+m+k), j = 0 .. rows-1
                ab[u - k, m + k : m + k + rows] += w * st[m] * st[m + k]
    return ab


def _banded_matvec(ab: np.ndarray, q: np.ndarray) -> np.ndarray:
    u = ab.shape[0] - 1
    y = ab[u][:, None] * q
    for k in range(1, u + 1):
        d = ab[u - k, k:][:, None]
        y[:-k] += d * q[k:]
        y[k:] += d * q[:-k]
    return y


def _restrict_banded(ab: np.ndarray, free: np.ndarray) -> np.ndarray:
    """Banded storage of N[free][:, free] (free sorted); entries beyond the band are zero."""
    u = ab.shape[0] - 1
    out = np.zeros((u + 1, free.size))
    out[u] = ab[u, free]
    for k in range(1, u + 1):
        gap = free[k:] - free[:-k]  # original offset of compressed offset k
        ok = gap <= u
        out[u - k, k:][ok] = ab[u - gap[ok], free[k:][ok]]
    return out


def _segment_by_differences(q: np.ndarray, n: int) -> np.ndarray:
    """Least-squares Q on one interval (samples 0..g) with Q[:n], Q[g-n+1:] pinned, for ||Δ^n Q||².

    Unknowns r_i = (Δ^n Q)_i, i = 0..g-n. With e = g-n+1 (first pinned end sample), the
    discrete Taylor formula gives, for k < n,
        (Δ^k Q)_e = Σ_{l<n-k} C(e, l) (Δ^{k+l} Q)_0 + Σ_i C(e-1-i, n-1-k) r_i,
    n equations G r = g for the pinned end differences. Rows are scaled to O(1).
    """
    g_len = q.shape[0] - 1
    e = g_len - n + 1
    start = np.array([np.diff(q[:n], k, axis=0)[0] for k in range(n)])  # (Δ^k Q)_0
    end = np.array([np.diff(q[e:], k, axis=0)[0] for k in range(n)])  # (Δ^k Q)_e
    u = (e - 1 - np.arange(e)).astype(float)  # e-1-i for i = 0..e-1
    rows, rhs = [], []
    for k in range(n):
        m = n - 1 - k
        binom_u = np.ones_like(u)
        for p in range(m):
            binom_u *= (u - p) / (p + 1)
        known = sum(_binom(e, l) * start[k + l] for l in range(n - k))
        scale = max(float(e), 1.0) ** m  # row k grows like e^m; keep G Gᵀ well scaled
        rows.append(binom_u / scale)
        rhs.append((end[k] - known) / scale)
    gmat = np.array(rows)
    r = gmat.T @ np.linalg.solve(gmat @ gmat.T, np.array(rhs))  # (e, d)
    # Rebuild Δ^{n-1} Q, ..., Q by cumulative sums from the start differences.
    diffs = r
    for k in range(n - 1, -1, -1):
        diffs = np.concatenate((start[k][None], start[k][None] + np.cumsum(diffs, axis=0)))
    return diffs[: g_len + 1]


def _binom(a: int, b: int) -> float:
    return float(comb(a, b)) if 0 <= b <= a else 0.0


def lte_deform(
    t_samples: Sequence[float],
    x_o_samples: np.ndarray,
    conditions: BoundaryConditions,
    order: int | None = None,
    *,
    betas: Sequence[float] | None = None,
    solver: str = "banded",
) -> np.ndarray:
    """Deformed samples P (n_d, d) by LTE (eq. 12), or the weighted LTE of eq. 16.

    t_samples:   (n_d,) equidistant; every conditions.times entry must be one of them.
    x_o_samples: (n_d, d) the original trajectory P_o.
    order:       n, the preserved derivative (default conditions.n_derivs); boundary states
                 up to derivative n-1 are imposed.
    betas:       optional (n,) weights β_1..β_n of eq. 15/16 (β_n > 0); default: only β_n = 1.
    solver:      "banded" (eliminate pinned samples, banded Cholesky), "kkt" (sparse KKT, SuperLU)
                 or "differences" (n-th differences as unknowns; single derivative only).
    """
    t_samples = np.asarray(t_samples, float)
    x_o = np.asarray(x_o_samples, float)
    n = conditions.n_derivs if order is None else int(order)
    if not 1 <= n <= MAX_ORDER or conditions.n_derivs < n:
        raise ValueError(f"order must be 1..{MAX_ORDER} and <= conditions.n_derivs")
    if x_o.shape != (t_samples.size, conditions.dim):
        raise ValueError(f"x_o_samples must have shape ({t_samples.size}, {conditions.dim})")
    w = _betas(n, betas)
    dt = _uniform_step(t_samples)
    w = _row_weights(w, dt)
    idx, pinned_p = pinned_samples(t_samples, conditions, n)
    q = np.zeros_like(x_o)
    q[idx] = pinned_p - x_o[idx]
    if solver == "banded":
        _solve_banded(q, w, idx)
    elif solver == "kkt":
        q = _solve_kkt(q, w, idx)
    elif solver == "differences":
        if np.count_nonzero(w) != 1:
            raise ValueError('solver="differences" handles a single derivative (betas = β_n e_n) only')
        bidx = np.rint((conditions.times - t_samples[0]) / dt).astype(int)
        for a, b in zip(bidx[:-1], bidx[1:]):
            q[a : b + 1] = _segment_by_differences(q[a : b + 1], n)
        q[idx] = pinned_p - x_o[idx]  # the pinned samples exactly, not their reconstruction
    else:
        raise ValueError(f"unknown solver {solver!r}")
    return x_o + q


#: the stencils run with spacing 1: the powers of dt are in the row weights (_row_weights)
_UNIT_DT = 1.0


def _betas(n: int, betas) -> np.ndarray:
    """The weights β_1..β_n of eq. 15/16 (default: only β_n = 1)."""
    w = np.zeros(n)
    if betas is None:
        w[-1] = 1.0
    else:
        w[:] = np.asarray(betas, float)
        if np.any(w < 0) or w[-1] <= 0:
            raise ValueError("betas must be >= 0 with beta_n > 0")
    return w


def _row_weights(w: np.ndarray, dt: float) -> np.ndarray:
    """The weights β_i as row weights √(β_i Δt) of the residual (the Riemann sum of eq. 15) on
    unit spacing; a common factor does not move the minimiser, so it is normalised away to
    keep the matrix entries near 1."""
    n = w.size
    w = w * dt / dt ** (2 * np.arange(1, n + 1))
    return w / w.max()


def _solve_banded(q: np.ndarray, w: np.ndarray, idx: np.ndarray) -> None:
    """Fill the free samples of ``q`` (pinned ones at ``idx``): eliminate the pinned samples
    from the normal equations and solve them by banded Cholesky."""
    ab = _normal_matrix_banded(q.shape[0], w, _UNIT_DT)
    free = np.setdiff1d(np.arange(q.shape[0]), idx, assume_unique=False)
    if free.size:
        rhs = -_banded_matvec(ab, q)[free]
        q[free] = solveh_banded(_restrict_banded(ab, free), rhs, lower=False, check_finite=False)


def _solve_kkt(q: np.ndarray, w: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """The minimiser with the pinned samples ``q[idx]`` as equality constraints: the sparse
    KKT system, by SuperLU."""
    n_samples = q.shape[0]
    a = sp.vstack(
        [np.sqrt(wi) * difference_operator(n_samples, i, _UNIT_DT) for i, wi in enumerate(w, start=1) if wi > 0]
    ).tocsr()
    c = sp.csr_matrix((np.ones(idx.size), (np.arange(idx.size), idx)), shape=(idx.size, n_samples))
    kkt = sp.bmat([[a.T @ a, c.T], [c, None]], format="csc")
    rhs = np.vstack([np.zeros_like(q), q[idx]])
    sol = spsolve(kkt, rhs)
    return np.asarray(sol).reshape(-1, q.shape[1])[:n_samples]

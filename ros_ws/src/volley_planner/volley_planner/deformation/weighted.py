"""Deformation preserving a weighted sum of derivatives (paper Sec. III-C, eqs. 15-18).

Problem (eq. 15): minimise J = ∫ Σ_{i=1..n} β_i ||x_d^(i) - x_o^(i)||² dt with the state up to
derivative n-1 prescribed at every boundary time. With x_d = x_o + δx_i + x_s (eq. 17) and
i >= 1, J = ∫ Σ β_i ||x_s^(i)||², and, as in deformation.py, the intervals between boundary
times decouple into independent two-point problems.

Three solutions are implemented and compared (test_weighted.py prints the gaps):

* eq. 18, the paper's construction: a polynomial of degree 2n-1 per interval. A polynomial of
  degree 2n-1 has 2n coefficients and must meet 2n end conditions, so the only admissible one
  is the Hermite interpolant of deformation.py, *whatever the β_i*: eq. 18 reduces to the
  single-derivative spline of order n (paper_weighted_deformation). Read literally, as
  Σ β_i p_i with p_i the degree-(2i-1) spline of the i-th problem (literal_weighted_sum,
  weights normalised to sum 1), it meets the positions but not the derivative conditions for
  n >= 2, so it is not admissible.
* eq. 16, the discrete least squares: lte.lte_deform(..., betas=...).
* the exact continuous optimum (weighted_optimum): the Euler-Lagrange equation of eq. 15,
  Σ_i (-1)^i β_i x_s^(2i) = 0, has constant coefficients. Its characteristic polynomial
  Σ (-1)^i β_i λ^(2i) = λ^(2 i0) q(λ²) (i0 the lowest weighted derivative) has a 2 i0-fold root
  at 0 (polynomial part) and the roots ±√μ of q, real pairs or complex quadruples (q has no
  negative real roots), so the solution is polynomials plus growing/decaying (possibly
  oscillating) exponentials, fitted to the 2n end conditions per interval.

  Numerics, per interval in normalised time s ∈ [0, 1] (roots Λ = h λ, so stiffness is
  measured in units of the interval): roots closer than 1 form a cluster (the zero roots of
  the polynomial part included); each cluster's basis is the first row of expm((s - a) B),
  B bidiagonal with the cluster's roots on the diagonal and ones above (the exponential
  divided differences, well conditioned for repeated or nearly repeated roots; they tend to
  s^k e^{Λ s}), anchored at a = 1 for growing and a = 0 for decaying clusters so that no
  basis function exceeds ~1 on [0, 1] however stiff. Columns are equilibrated before the
  2n x 2n solve.

Does the gap matter? It is governed by κ = h √(β_{n-1}/β_n), h the interval length: the lower
derivative's weight relative to the highest one, in units of the interval. Measured excess
cost J(eq. 18)/J(exact) - 1, n = 2, random boundary data (median / worst of 20): κ = 0.3:
2e-6 / 1e-5; κ = 1: 2e-4 / 1e-3; κ = 3: 0.8 % / 5 %; κ = 10: 12 % / 53 %; κ = 100: 55 % /
16x. It grows like κ⁴ for small κ. So eq. 18 is as good as exact for κ < ~1, and wrong by a
lot for κ > ~3, where the weights are meant to matter: use weighted_deformation(...,
exact=True) there. (test_weighted.py prints these figures.)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from volley_planner.deformation.deformation import (
    MAX_ORDER,
    BoundaryConditions,
    Deformation,
    OriginalStates,
    boundary_differences,
    deform_trajectory,
    times_in_span,
    hermite_coefficients,
    original_states_at,
)


def _validated_betas(betas: Sequence[float]) -> np.ndarray:
    b = np.asarray(betas, dtype=float)
    if b.ndim != 1 or not 1 <= b.size <= MAX_ORDER:
        raise ValueError(f"betas must be a 1-D sequence of 1..{MAX_ORDER} weights")
    if np.any(~np.isfinite(b)) or np.any(b < 0) or b[-1] <= 0:
        raise ValueError("betas must be finite, >= 0, with beta_n > 0 (the highest derivative)")
    return b


def _conditions_and_states(conditions: BoundaryConditions, original: OriginalStates, n: int):
    if conditions.n_derivs < n:
        raise ValueError(f"{n} weights need boundary states up to derivative {n - 1}")
    x_o = original_states_at(original, conditions.times, n, conditions.dim)
    return boundary_differences(conditions.states[:, :n], x_o)


def paper_weighted_deformation(
    conditions: BoundaryConditions, original: OriginalStates, betas: Sequence[float]
) -> Deformation:
    """Eq. 18: the degree-(2n-1) spline meeting all conditions, i.e. the order-n Hermite spline.

    The β only fix n = len(betas); see the module docstring for why they cannot do more.
    """
    return deform_trajectory(conditions, original, _validated_betas(betas).size)


def literal_weighted_sum(
    conditions: BoundaryConditions, original: OriginalStates, betas: Sequence[float]
) -> Deformation:
    """Eq. 18 read literally: Σ β_i p_i / Σ β_i, p_i the degree-(2i-1) spline of derivative i.

    p_i meets the boundary states up to derivative i-1 only, so for n >= 2 the sum misses the
    derivative conditions (1c). Kept to show that; not for use.
    """
    b = _validated_betas(betas)
    n = b.size
    diff, offset = _conditions_and_states(conditions, original, n)
    coeffs = np.zeros((conditions.n_boundaries - 1, 2 * n, conditions.dim))
    for i in range(1, n + 1):
        coeffs[:, : 2 * i] += b[i - 1] * hermite_coefficients(conditions.times, diff[:, :i])
    return Deformation(conditions.times, coeffs / b.sum(), offset)


def _roots_in_interval_units(betas: np.ndarray, h: float) -> np.ndarray:
    """The 2n roots Λ = h λ of Σ_i (-1)^i β_i λ^(2i) (in normalised time s = t/h)."""
    n = betas.size
    c = betas * h ** (-2.0 * np.arange(1, n + 1)) * (-1.0) ** np.arange(1, n + 1)
    i0 = int(np.flatnonzero(c)[0])  # lowest weighted derivative is i0 + 1
    q = c[i0:] / np.abs(c[i0:]).max()  # q(μ) = Σ q_k μ^k, ascending
    mu = np.roots(q[::-1]) if q.size > 1 else np.zeros(0)
    lam = np.sqrt(mu.astype(complex))
    return np.concatenate((np.zeros(2 * (i0 + 1), complex), lam, -lam))


@dataclass
class _Block:
    """Basis of the solutions e^{Λ s} for one cluster of nearby roots Λ (normalised time).

    φ(s) = first row of expm((s - a) B), B = bidiagonal(roots; ones above): the exponential
    divided differences, well conditioned for clustered/repeated roots. Evaluated as
    e^{c (s-a)} Σ_k (s-a)^k e_0ᵀ (B - cI)^k / k! with c the cluster centre: the series has
    small terms because the roots lie within 7 of c and |s - a| <= 1. d/ds φ = φ B.
    """

    roots: np.ndarray  # (m,) complex
    anchor: float  # 1 if Re(centre) > 0 else 0, so that |e^{c (s-a)}| <= 1 on [0, 1]

    def __post_init__(self):
        m = self.roots.size
        self.b = np.diag(self.roots) + np.diag(np.ones(m - 1), 1)
        self.centre = self.roots.mean()
        shifted = self.b - self.centre * np.eye(m)
        # Terms: ||shifted||^k / k! with |s - a| <= 1; stop when below 1e-18 (1 term for a
        # single root, ~30 for the widest cluster of 8 roots, spacing < 1).
        norm = np.abs(self.roots - self.centre).max() + (1.0 if m > 1 else 0.0)
        terms, bound = 1, 1.0
        while terms < m or bound > 1e-18:
            bound *= norm / terms
            terms += 1
        rows = [np.eye(m)[0].astype(complex)]
        for k in range(1, terms):
            rows.append(rows[-1] @ shifted / k)
        series = np.array(rows)  # (K, m)
        self.series_re, self.series_im = series.real.copy(), series.imag.copy()

    def values(self, s: np.ndarray, derivative: int) -> np.ndarray:
        """(len(s), m) complex: d^derivative/ds^derivative of the block's basis functions."""
        t = np.asarray(s, float) - self.anchor
        v = np.vander(t, self.series_re.shape[0], increasing=True)
        phi = np.exp(self.centre * t)[:, None] * (v @ self.series_re + 1j * (v @ self.series_im))
        return phi @ np.linalg.matrix_power(self.b, derivative)


def _blocks(roots: np.ndarray) -> list[_Block]:
    """Clusters of roots closer than 1 (single linkage), each sorted so neighbours are adjacent."""
    label = np.arange(roots.size)
    for i in range(roots.size):
        for j in range(i):
            if abs(roots[i] - roots[j]) < 1.0:
                label[label == label[i]] = label[j]
    out = []
    for lab in np.unique(label):
        r = roots[label == lab]
        r = r[np.lexsort((r.imag, r.real))]
        out.append(_Block(r, 1.0 if r.mean().real > 0 else 0.0))
    return out


def _basis(blocks: list[_Block], s: np.ndarray, derivative: int) -> np.ndarray:
    return np.concatenate([blk.values(s, derivative) for blk in blocks], axis=1)


@dataclass
class WeightedOptimum:
    """Exact continuous optimum of eq. 15: x_d = x_o + offset + x_s, x_s solving the E-L equation.

    Same evaluate/apply interface as deformation.Deformation (x_s is not polynomial here).
    """

    breakpoints: np.ndarray
    offset: np.ndarray
    betas: np.ndarray
    _blocks: list = field(repr=False)  # per interval: list[_Block]
    _coef: list = field(repr=False)  # per interval: (2n, d) complex

    @property
    def dim(self) -> int:
        return self.offset.size

    def evaluate(self, t, derivative: int = 0) -> np.ndarray:
        """x_s^(derivative)(t), shape (len(t), d) (or (d,) for scalar t); t in [t_0, t_K]."""
        t, scalar = times_in_span(t, self.breakpoints)
        b = self.breakpoints
        j = np.clip(np.searchsorted(b, t, side="right") - 1, 0, b.size - 2)
        out = np.zeros((t.size, self.dim))
        for jj in range(b.size - 1):
            sel = j == jj
            if sel.any():
                h = b[jj + 1] - b[jj]
                s = (t[sel] - b[jj]) / h
                out[sel] = (_basis(self._blocks[jj], s, derivative) @ self._coef[jj]).real / h**derivative
        return out[0] if scalar else out

    def apply(self, x_o_samples: np.ndarray, t_samples, derivative: int = 0) -> np.ndarray:
        x_s = self.evaluate(t_samples, derivative)
        return np.asarray(x_o_samples, float) + x_s + (self.offset if derivative == 0 else 0.0)


def weighted_optimum(
    conditions: BoundaryConditions, original: OriginalStates, betas: Sequence[float]
) -> WeightedOptimum:
    """The exact minimiser of eq. 15 (Euler-Lagrange solution, see module docstring)."""
    b = _validated_betas(betas)
    n = b.size
    diff, offset = _conditions_and_states(conditions, original, n)
    h = np.diff(conditions.times)
    blocks, coefs = [], []
    for j in range(h.size):
        blk = _blocks(_roots_in_interval_units(b, h[j]))
        ends = np.array([0.0, 1.0])
        rows = [_basis(blk, ends, k) for k in range(n)]  # each (2, 2n)
        mat = np.array([r[0] for r in rows] + [r[1] for r in rows])
        scale = h[j] ** np.arange(n)
        rhs = np.concatenate((diff[j] * scale[:, None], diff[j + 1] * scale[:, None]))
        col = np.abs(mat).max(axis=0)  # equilibrate columns
        coef = np.linalg.solve(mat / col, rhs.astype(complex)) / col[:, None]
        blocks.append(blk)
        coefs.append(coef)
    return WeightedOptimum(conditions.times, offset, b, blocks, coefs)


def weighted_deformation(
    conditions: BoundaryConditions, original: OriginalStates, betas: Sequence[float], exact: bool = False
):
    """Weighted-sum deformation: eq. 18 (default, a Deformation) or the exact optimum of eq. 15."""
    if exact:
        return weighted_optimum(conditions, original, betas)
    return paper_weighted_deformation(conditions, original, betas)


def deviation_cost(
    part, breakpoints: Sequence[float], betas: Sequence[float], subintervals: int = 16, nodes: int = 16
) -> float:
    """J of eq. 15 (eq. 1a for betas = e_n): ∫ Σ β_i ||x_s^(i)||² dt, composite Gauss-Legendre.

    part: anything with evaluate(t, derivative) giving x_s^(i) = x_d^(i) - x_o^(i) (i >= 1).
    Exact for the polynomial pieces (degree <= 2 (2n-1) < 2 nodes).
    """
    b = np.asarray(betas, dtype=float)
    x, w = np.polynomial.legendre.leggauss(nodes)
    total = 0.0
    bp = np.asarray(breakpoints, float)
    for lo, hi in zip(bp[:-1], bp[1:]):
        edges = np.linspace(lo, hi, subintervals + 1)
        half = 0.5 * np.diff(edges)
        t = (0.5 * (edges[:-1] + edges[1:])[:, None] + half[:, None] * x[None, :]).ravel()
        wt = (half[:, None] * w[None, :]).ravel()
        for i, beta in enumerate(b, start=1):
            if beta:
                total += beta * float(wt @ np.sum(part.evaluate(t, i) ** 2, axis=1))
    return total

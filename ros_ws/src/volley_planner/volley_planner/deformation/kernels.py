"""Compiled point evaluation of piecewise power-form polynomials and the per-phase cubic
deformation of Algorithm 1 (Sec. III, eqs. 13-14: x_d = x_o + δx + x_s, x_s a two-point
Hermite polynomial per phase).

Why numba: per candidate the numpy code builds a dozen small arrays and frozen dataclasses
(``BoundaryConditions``, ``Deformation``) for what is a few hundred flops; the 1 ms sampling
evaluates two piecewise polynomials at 300-700 times with a Horner loop per order. Loops over
the samples compiled with ``@njit(cache=True)`` do the same arithmetic in the same order as
``bernstein.PiecewisePolynomial.derivatives`` and ``deformation.hermite_coefficients`` (point
values, no intervals: they agree with numpy to rounding). The numpy code stays the reference
(``volley_common.kernels`` selects it).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from volley_planner.deformation.deformation import hermite_matrix

_JIT = {"cache": True, "fastmath": False, "error_model": "numpy"}


@njit(**_JIT)
def _piece(bp, t):
    """``PiecewisePolynomial.piece_index``: searchsorted right - 1, clipped."""
    j = np.searchsorted(bp, t, side="right") - 1
    return min(max(j, 0), bp.size - 2)


@njit(**_JIT)
def _derivative_coefficients(coeffs, n_orders):
    """``dc[r, j, k, m] = c_{k+r} (k+r) ... (k+1)`` of piece ``j``, the products in the order of
    ``PiecewisePolynomial.derivatives`` (so the same floats), zero where ``k + r`` is past the
    degree; computed once per call instead of once per sample."""
    n_p, n_c, d = coeffs.shape
    dc = np.zeros((n_orders, n_p, n_c, d))
    for r in range(n_orders):
        for j in range(n_p):
            for k in range(n_c - r):
                for m in range(d):
                    c = coeffs[j, k + r, m]
                    for q in range(r):
                        c = c * (k + r - q)
                    dc[r, j, k, m] = c
    return dc


@njit(**_JIT)
def eval_into(bp, coeffs, t, pieces, n_orders, out):
    """Adds the derivatives 0 .. n_orders-1 of the piecewise polynomial (``bp (K+1,)``,
    ``coeffs (K, l+1, d)`` in normalised local time) at ``t (N,)`` to ``out (R, N, d)``;
    ``pieces[i] >= 0`` forces that piece (``derivatives(..., piece=)``). The operation order
    of ``PiecewisePolynomial.derivatives``: derivative coefficients c_{k+r} (k+r) ... (k+1),
    a Horner loop over the powers, then / h^r. Its zero-padded leading terms are skipped:
    ``0 * s + 0`` is 0 for the finite local times s in [0, 1]."""
    n_c, d = coeffs.shape[1], coeffs.shape[2]
    dc = _derivative_coefficients(coeffs, n_orders)
    for i in range(t.size):
        j = pieces[i] if pieces[i] >= 0 else _piece(bp, t[i])
        h = bp[j + 1] - bp[j]
        s = (t[i] - bp[j]) / h
        hp = 1.0
        for r in range(n_orders):
            if r == 1:
                hp = h
            elif r > 1:
                hp = hp * h if r > 2 else h * h
            top = n_c - 1 - r
            for m in range(d):
                acc = dc[r, j, top, m] if top >= 0 else 0.0
                for k in range(top - 1, -1, -1):
                    acc = acc * s + dc[r, j, k, m]
                out[r, i, m] += acc / hp


@njit(**_JIT)
def piecewise_derivatives(bp, coeffs, t, pieces, n_orders):
    """``np.stack(PiecewisePolynomial(bp, coeffs).derivatives(t, range(n_orders), pieces))``:
    ``(n_orders, N, d)``."""
    out = np.zeros((n_orders, t.size, coeffs.shape[2]))
    eval_into(bp, coeffs, t, pieces, n_orders, out)
    return out


@njit(**_JIT)
def phase_coefficients(times, original, desired, hermite):
    """The spline x_s of the per-phase deformation (eqs. 13-14, n = ``hermite.shape[0] // 2``)
    on the boundary ``times (P+1,)`` of ``P`` phases, each its own two-point Hermite problem:
    ``original, desired (2P, n, d)`` the states of x_o and x_d at the start and end of each
    phase (x_o one-sided at an interior boundary). Returns the coefficients ``(P, 2n, d)``
    with each phase's translation δx (eq. 13) added to its constant term, and ``size (2,)``:
    max |x_d - x_o| of the boundary positions and velocities (``motions.deform``)."""
    n, d = original.shape[1], original.shape[2]
    m = 2 * n
    p_count = times.size - 1
    coeffs = np.zeros((p_count, m, d))
    size = np.zeros(2)
    ends = np.zeros(m)
    for p in range(p_count):
        h = times[p + 1] - times[p]
        for c in range(d):
            offset = desired[2 * p, 0, c] - original[2 * p, 0, c]
            for side in range(2):
                hk = 1.0
                for k in range(n):
                    diff = desired[2 * p + side, k, c] - original[2 * p + side, k, c]
                    if k < 2:
                        size[k] = max(size[k], abs(diff))
                    if k == 0:
                        diff = 0.0 if side == 0 else diff - offset
                    ends[side * n + k] = diff * hk
                    hk = hk * h  # h**k (exact for the n <= 2 used online)
            for i in range(m):
                acc = 0.0
                for k in range(m):
                    acc += hermite[i, k] * ends[k]
                coeffs[p, i, c] = acc
            coeffs[p, 0, c] += offset
    return coeffs, size


def hermite(order: int) -> np.ndarray:
    """The Hermite matrix of ``order`` as a C-contiguous float64 array (the kernels' type)."""
    return np.ascontiguousarray(hermite_matrix(order))


def warm_up() -> int:
    """Runs each kernel once on tiny inputs (compiles, or loads numba's cache); their count."""
    bp = np.array([0.0, 1.0, 2.0])
    c = np.ones((2, 4, 3))
    t = np.array([0.5, 1.5])
    piecewise_derivatives(bp, c, t, np.array([-1, 1], dtype=np.int64), 3)
    phase_coefficients(bp, np.zeros((4, 2, 3)), np.ones((4, 2, 3)), hermite(2))
    return 2


KERNELS = (piecewise_derivatives, phase_coefficients)  # eval_into: called from kernels only

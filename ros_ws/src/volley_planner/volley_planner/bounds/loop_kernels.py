"""Compiled prediction of the sampled 1 kHz loop's own error (``bounds.sampled_loop``; the
discrete counterpart of the tracking error of eqs. 27-31): the controller's quintic Hermite
reference through the trajectory points, the step residuals with the simulator's implicit
damping, the error recursion and the hull of the predicted offsets per grid interval.

Why numba: the numpy path is a few dozen array calls per candidate on 300-700 samples plus
one ``lfilter`` per joint, its cost the per-call overhead; compiled loops over the samples do
the same arithmetic. The recursion is ``lfilter``'s direct form II transposed step for step
(from ``lfiltic``'s initial state), the 3x3 solves of ``(M + dt D)^-1 D`` are Gaussian
elimination with partial pivoting (as LAPACK's), the hulls are exact. Point values: they agree
with numpy to rounding. The numpy code stays the reference (``volley_common.kernels``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_JIT = {"cache": True, "fastmath": False, "error_model": "numpy"}


@njit(**_JIT)
def _basis_weights(n, basis):
    """``(n - 1, 3, 6)``: the basis and its first two u-derivatives at u = j / n, j = 1 .. n-1
    (``sampled_loop._hermite_weights``, summed in the order of ``hermite_reference``)."""
    w = np.zeros((max(n - 1, 0), 3, 6))
    for jj in range(1, n):
        u = jj / n
        for b in range(6):
            w0 = w1 = w2 = 0.0
            for k in range(6):
                w0 += u**k * basis[b, k]
                w1 += k * u ** max(k - 1, 0) * basis[b, k]
                w2 += k * (k - 1) * u ** max(k - 2, 0) * basis[b, k]
            w[jj - 1, 0, b], w[jj - 1, 1, b], w[jj - 1, 2, b] = w0, w1, w2
    return w


@njit(**_JIT)
def hermite_reference(t, q, qd, qdd, idx, basis):
    """``sampled_loop.hermite_reference``: ``basis (6, 6)`` the quintic Hermite power
    coefficients (``_HERMITE``); returns ``(3, N, 3)`` = q, qd, qdd of the interpolant. The
    weights depend only on a segment's number of steps: computed again only when it changes."""
    out = np.empty((3, t.size, 3))
    out[0], out[1], out[2] = q, qd, qdd
    w = np.zeros((0, 3, 6))  # no segment yet
    ends = np.zeros((6, 3))
    for g in range(idx.size - 1):
        i0, i1 = idx[g], idx[g + 1]
        n = i1 - i0
        if n <= 1:
            continue
        if w.shape[0] != n - 1:
            w = _basis_weights(n, basis)
        h = t[i1] - t[i0]
        for c in range(3):
            ends[0, c], ends[1, c], ends[2, c] = q[i0, c], h * qd[i0, c], h * h * qdd[i0, c]
            ends[3, c], ends[4, c], ends[5, c] = q[i1, c], h * qd[i1, c], h * h * qdd[i1, c]
        for jj in range(1, n):
            for c in range(3):
                a0 = a1 = a2 = 0.0
                for b in range(6):
                    a0 += w[jj - 1, 0, b] * ends[b, c]
                    a1 += w[jj - 1, 1, b] * ends[b, c]
                    a2 += w[jj - 1, 2, b] * ends[b, c]
                out[0, i0 + jj, c], out[1, i0 + jj, c], out[2, i0 + jj, c] = a0, a1 / h, a2 / (h * h)
    return out


@njit(**_JIT)
def _damping_gain(q, dt, mass, out):
    """``(M(q) + dt D)^-1 D`` into ``out (3, 3)``; ``mass (4, 3)``: alpha, beta, armature, D."""
    a1, a2, a3 = mass[0, 0], mass[0, 1], mass[0, 2]
    b12, b23, b13 = mass[1, 0], mass[1, 1], mass[1, 2]
    ar = mass[2]
    c2, c3, c23 = math.cos(q[1]), math.cos(q[2]), math.cos(q[1] + q[2])
    m = np.empty((3, 6))
    m[0, 0] = a1 + a2 + a3 + 2 * b12 * c2 + 2 * b23 * c3 + 2 * b13 * c23 + ar[0]
    m[0, 1] = m[1, 0] = a2 + a3 + b12 * c2 + 2 * b23 * c3 + b13 * c23
    m[0, 2] = m[2, 0] = a3 + b23 * c3 + b13 * c23
    m[1, 1] = a2 + a3 + 2 * b23 * c3 + ar[1]
    m[1, 2] = m[2, 1] = a3 + b23 * c3
    m[2, 2] = a3 + ar[2]
    for i in range(3):
        m[i, i] += dt * mass[3, i]
        for j in range(3):
            m[i, 3 + j] = mass[3, i] if i == j else 0.0
    for col in range(3):  # Gauss-Jordan with partial pivoting on [M + dt D | D]
        piv = col
        for r in range(col + 1, 3):
            if abs(m[r, col]) > abs(m[piv, col]):
                piv = r
        for k in range(6):
            m[col, k], m[piv, k] = m[piv, k], m[col, k]
        for r in range(col + 1, 3):
            f = m[r, col] / m[col, col]
            for k in range(col, 6):
                m[r, k] -= f * m[col, k]
    for j in range(3):
        for i in range(2, -1, -1):
            v = m[i, 3 + j]
            for k in range(i + 1, 3):
                v -= m[i, k] * out[k, j]
            out[i, j] = v / m[i, i]


@njit(**_JIT)
def _implicit_damping(q, qddi, dt, mass, rv):
    """``rv -= dt^2 K_k qddi_k``, ``K = (M + dt D)^-1 D`` at every 5th step (and the last),
    linear in between (``np.interp``), as ``sampled_loop._step_residuals``."""
    steps = rv.shape[0]
    at = np.arange(0, steps, 5)
    if at[-1] != steps - 1:
        at = np.append(at, steps - 1)
    gains = np.empty((at.size, 3, 3))
    for p in range(at.size):
        _damping_gain(q[at[p]], dt, mass, gains[p])
    p = 0
    kk = np.empty((3, 3))
    for k in range(steps):
        while p + 1 < at.size - 1 and at[p + 1] <= k:
            p += 1
        for i in range(3):
            for j in range(3):
                if at.size == 1 or k == at[-1]:
                    kk[i, j] = gains[-1, i, j]
                else:
                    slope = (gains[p + 1, i, j] - gains[p, i, j]) / (at[p + 1] - at[p])
                    kk[i, j] = slope * (k - at[p]) + gains[p, i, j]
        for i in range(3):
            rv[k, i] -= dt * dt * (kk[i, 0] * qddi[k, 0] + kk[i, 1] * qddi[k, 1] + kk[i, 2] * qddi[k, 2])


@njit(**_JIT)
def loop_error(q, qd, qdd, qddi, ff, kp, kv, e0, ed0, dt, mass, implicit):
    """The recursion of ``sampled_loop_error`` on ``n`` samples ``(n, 3)`` from ``(e0, ed0)``:
    the residuals ``rp, rv`` (``implicit``: with the damping term), the IIR filter of
    ``_error_recursion`` and ``u = ff - (K_p e + K_v ė)``. Returns ``(3, n, 3)`` = e, ė, u."""
    n = q.shape[0]
    out = np.zeros((3, n, 3))
    out[0, 0], out[1, 0] = e0, ed0
    if n >= 2:
        rp = np.empty((n - 1, 3))
        rv = np.empty((n - 1, 3))
        for k in range(n - 1):
            for j in range(3):
                rp[k, j] = dt * qd[k + 1, j] - (q[k + 1, j] - q[k, j])
                rv[k, j] = dt * (qdd[k, j] + ff[k, j]) - (qd[k + 1, j] - qd[k, j])
        if implicit:
            _implicit_damping(q, qddi, dt, mass, rv)
        for j in range(3):
            c = 1.0 - dt * kv[j]
            a1, a2 = -(2.0 - dt * kv[j] - dt * dt * kp[j]), c
            y0, y1 = e0[j], e0[j] - dt * ed0[j]
            z0, z1 = -(a1 * y0 + a2 * y1), -(a2 * y0)  # lfiltic
            prev = e0[j]
            for k in range(n - 1):
                x = rp[k, j] + dt * rv[k, j]
                if k:
                    x -= c * rp[k - 1, j]
                y = z0 + x  # lfilter, direct form II transposed
                z0 = z1 - y * a1
                z1 = -(y * a2)
                out[0, k + 1, j] = y
                out[1, k + 1, j] = (y - prev - rp[k, j]) / dt
                prev = y
    for k in range(n):
        for j in range(3):
            out[2, k, j] = ff[k, j] - (kp[j] * out[0, k, j] + kv[j] * out[1, k, j])
    return out


@njit(**_JIT)
def window_hulls(x, a, b, relative, absolute):
    """``LoopError.on_grid`` for one offset ``x (N, 3)``: per interval i the min and max of
    the rows ``a[i] .. b[i+1]``, widened by ``relative`` of their magnitude plus ``absolute``;
    ``(2, K, 3)`` = lo, hi (NaN propagates, as ``np.minimum``)."""
    k_count = a.size - 1
    out = np.empty((2, k_count, 3))
    for i in range(k_count):
        end = max(a[i + 1], b[i + 1])
        for j in range(3):
            lo = hi = x[a[i], j]
            bad = lo != lo
            for r in range(a[i] + 1, end + 1):
                v = x[r, j]
                bad |= v != v
                lo, hi = min(lo, v), max(hi, v)
            pad = relative * max(abs(lo), abs(hi)) + absolute
            if bad:
                lo = hi = pad = math.nan
            out[0, i, j], out[1, i, j] = lo - pad, hi + pad
    return out


def warm_up() -> int:
    """Runs each kernel once on tiny inputs (compiles, or loads numba's cache); their count."""
    t = np.arange(4) * 1e-3
    z = np.zeros((4, 3))
    basis = np.eye(6)
    hermite_reference(t, z, z, z, np.array([0, 3], dtype=np.int64), basis)
    mass = np.ones((4, 3))
    v3 = np.ones(3)
    loop_error(z, z, z, z, z, v3, v3, np.zeros(3), np.zeros(3), 1e-3, mass, True)
    window_hulls(z, np.array([0, 2], dtype=np.int64), np.array([0, 3], dtype=np.int64), 0.05, 1e-9)
    return 3


KERNELS = (hermite_reference, loop_error, window_hulls)

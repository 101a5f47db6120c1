"""Compiled Kalman filter steps of the puck estimator (``puck_estimator``).

What it compiles: ``PuckEstimator._propagate`` (the exact discretisation of the damped,
gravity-driven flight F, u, Q of one frame interval, P = F P Fᵀ + Q, and the board/net
bounces inside the interval: contact time by 30 bisection steps, restitution, the Jacobian
of the reflection on P and the inflation of the velocity and spin variances) and
``PuckEstimator._kalman_update`` (innovation with the wrapped yaw, S, its inverse, the
Mahalanobis distance, the Joseph-form covariance update).

Why numba: the estimator runs on every 250 Hz mocap frame and its numpy code makes some
forty small (6×6, 3×3) array calls per frame, ~0.1 ms, the largest share of the per-frame
path once the strategy is compiled. Loops compiled with ``@njit(cache=True)`` do the same
arithmetic (dense products summed in index order, the 3×3 inverse by LU with partial
pivoting), so they agree with numpy to rounding. The numpy code stays the reference
(``volley_common.kernels`` selects it).

Packed parameters (float64 vector, one signature per kernel): ``filter_vector``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from volley_perception.flight_kernels import wrap

_JIT = {"cache": True, "fastmath": False, "error_model": "numpy"}

# filter_vector layout
C, CW, G, E_BOARD, ACC, ALPHA, MIN_SPEED, B_VEL, B_TAN, B_OMEGA, W, L, R, NET_H, NET_T = range(15)
#: wall codes of ``propagate`` (``TableGeometry.walls`` order)
WALLS = ("left_board", "right_board", "bottom_board", "top_board", "net_left_face", "net_right_face")


def filter_vector(model, table, config) -> np.ndarray:
    """A ``PuckEstimator``'s model, table and config constants in the layout above."""
    m, t, c = model, table, config
    head = [m.linear_damping, m.angular_damping, m.gravity_in_plane, m.restitution_board, c.accel_noise]
    head += [c.alpha_noise, c.bounce_min_speed, c.bounce_velocity_sigma, c.bounce_tangent_sigma, c.bounce_omega_sigma]
    return np.array([*head, t.width, t.length, t.puck_radius, t.net_height, t.net_thickness], float)


@njit(**_JIT)
def decay(c, dt):
    """``puck_estimator._decay_terms``."""
    cd = c * dt
    if abs(cd) < 1e-6:
        return 1.0 - cd, dt - 0.5 * c * dt * dt, 0.5 * dt * dt
    e = math.exp(-cd)
    phi = (1.0 - e) / c
    return e, phi, (dt - phi) / c


@njit(**_JIT)
def flow(s, dt, fv):
    """``PuckEstimator._flow``: F s + u for a flight of ``dt`` (a new array)."""
    e, phi, psi = decay(fv[C], dt)
    ew, phiw, _ = decay(fv[CW], dt)
    out = np.empty(6)
    out[0] = s[0] + phi * s[3] + 0.0
    out[1] = s[1] + phi * s[4] + -fv[G] * psi
    out[2] = s[2] + phiw * s[5] + 0.0
    out[3] = e * s[3] + 0.0
    out[4] = e * s[4] + -fv[G] * phi
    out[5] = ew * s[5] + 0.0
    return out


@njit(**_JIT)
def transition(dt, fv):
    """F and Q of ``PuckEstimator._transition``."""
    e, phi, _ = decay(fv[C], dt)
    ew, phiw, _ = decay(fv[CW], dt)
    F = np.eye(6)
    F[0, 3] = F[1, 4] = phi
    F[3, 3] = F[4, 4] = e
    F[2, 5], F[5, 5] = phiw, ew
    Q = np.zeros((6, 6))
    for i in range(3):
        q = fv[ALPHA] ** 2 if i == 2 else fv[ACC] ** 2
        Q[i, i] = q * math.pow(dt, 3.0) / 3
        Q[i, i + 3] = Q[i + 3, i] = q * math.pow(dt, 2.0) / 2
        Q[i + 3, i + 3] = q * dt
    return F, Q


@njit(**_JIT)
def matmul(A, B):
    """A B, each entry summed in index order (no BLAS)."""
    out = np.zeros((A.shape[0], B.shape[1]))
    for i in range(A.shape[0]):
        for k in range(A.shape[1]):
            a = A[i, k]
            for j in range(B.shape[1]):
                out[i, j] += a * B[k, j]
    return out


@njit(**_JIT)
def sandwich(A, P):
    """(A P) Aᵀ, as numpy's ``A @ P @ A.T``."""
    return matmul(matmul(A, P), A.T.copy())


@njit(**_JIT)
def walls(y, fv):
    """``TableGeometry.walls``: rows (axis, sign, limit) and how many apply at height ``y``."""
    r = fv[R]
    out = np.array(
        [
            [0.0, 1.0, -fv[W] / 2 + r],
            [0.0, -1.0, fv[W] / 2 - r],
            [1.0, 1.0, r],
            [1.0, -1.0, fv[L] - r],
            [0.0, -1.0, -(fv[NET_T] / 2 + r)],
            [0.0, 1.0, fv[NET_T] / 2 + r],
        ]
    )
    return out, 6 if y < fv[NET_H] else 4


@njit(**_JIT)
def first_wall(s, end, remaining, fv):
    """The first wall the flight from ``s`` to ``end`` crosses: (tau, wall) or (0, -1)."""
    ws, n = walls(s[1], fv)
    best_tau, best = 0.0, -1
    for k in range(n):
        axis, sign, lim = int(ws[k, 0]), ws[k, 1], ws[k, 2]
        g0, g1 = sign * (s[axis] - lim), sign * (end[axis] - lim)
        if g1 >= 0 or sign * s[axis + 3] >= 0 and g0 < 0:
            continue
        tau = 0.0
        if g0 > 0:  # bisection for the contact time
            lo, hi = 0.0, remaining
            for _ in range(30):
                mid = 0.5 * (lo + hi)
                if sign * (flow(s, mid, fv)[axis] - lim) > 0:
                    lo = mid
                else:
                    hi = mid
            tau = hi
        if best < 0 or tau < best_tau:
            best_tau, best = tau, k
    return best_tau, best


@njit(**_JIT)
def propagate(s, P, dt, fv):
    """``PuckEstimator._propagate``: (s, P, wall codes (4,), how many bounces)."""
    F, Q = transition(dt, fv)
    P = sandwich(F, P) + Q
    codes, nb = np.full(4, -1, np.int64), 0
    remaining = dt
    s = s.copy()
    for _ in range(4):
        end = flow(s, remaining, fv)
        tau, k = first_wall(s, end, remaining, fv)
        if k < 0:
            return end, P, codes, nb
        ws, _ = walls(s[1], fv)
        axis, sign = int(ws[k, 0]), ws[k, 1]
        s = flow(s, tau, fv)
        remaining -= tau
        vn = sign * s[axis + 3]
        if -vn < fv[MIN_SPEED]:  # resting contact: stop the normal motion
            s[axis + 3] = 0.0
            continue
        s[axis + 3] = -fv[E_BOARD] * s[axis + 3]
        J = np.eye(6)
        J[axis, axis], J[axis + 3, axis + 3] = -1.0, -fv[E_BOARD]
        P = sandwich(J, P)
        speed, other = abs(vn), 1 - axis
        P[axis + 3, axis + 3] += (fv[B_VEL] * speed) ** 2
        P[other + 3, other + 3] += (fv[B_TAN] * speed) ** 2
        P[5, 5] += fv[B_OMEGA] ** 2
        codes[nb] = k
        nb += 1
    return flow(s, remaining, fv), P, codes, nb


@njit(**_JIT)
def inv3(S):
    """S⁻¹ (3×3) by LU with partial pivoting, as LAPACK's dgesv on the identity."""
    A, X = S.copy(), np.eye(3)
    for k in range(3):
        p = k
        for i in range(k + 1, 3):
            if abs(A[i, k]) > abs(A[p, k]):
                p = i
        if p != k:
            for j in range(3):
                A[k, j], A[p, j] = A[p, j], A[k, j]
                X[k, j], X[p, j] = X[p, j], X[k, j]
        for i in range(k + 1, 3):
            f = A[i, k] / A[k, k]
            for j in range(3):
                X[i, j] -= f * X[k, j]
            for j in range(k + 1, 3):
                A[i, j] -= f * A[k, j]
    for k in range(2, -1, -1):
        for j in range(3):
            for m in range(k + 1, 3):
                X[k, j] -= A[k, m] * X[m, j]
            X[k, j] /= A[k, k]
    return X


@njit(**_JIT)
def kalman_update(s, P, z, Rm):
    """``PuckEstimator._kalman_update``: (s, P (Joseph form), squared Mahalanobis distance)."""
    yv = z - s[:3]
    yv[2] = wrap(yv[2])
    Sinv = inv3(P[:3, :3] + Rm)
    w = matmul(yv.reshape(1, 3), Sinv)
    d2 = w[0, 0] * yv[0] + w[0, 1] * yv[1] + w[0, 2] * yv[2]
    K = matmul(P[:, :3].copy(), Sinv)
    s_new = s + matmul(K, yv.reshape(3, 1))[:, 0]
    IKH = np.eye(6)
    IKH[:, :3] -= K
    return s_new, sandwich(IKH, P) + sandwich(K, Rm), d2


def warm_up() -> int:
    """Runs each kernel once on tiny inputs (compiles, or loads numba's cache); their count."""
    fv = np.array([0.05, 0.05, 2.5, 0.8, 0.02, 2.0, 0.03, 0.1, 0.05, 10.0, 2.4, 1.6, 0.035, 0.35, 0.02])
    s, P = np.array([-1.1, 0.5, 0.0, -2.0, 0.0, 1.0]), np.eye(6) * 1e-4
    propagate(s, P, 0.05, fv)
    kalman_update(s, P, np.array([-1.1, 0.5, 0.0]), np.eye(3) * 1e-6)
    return 2


KERNELS = (propagate, kalman_update)

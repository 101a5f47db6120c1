"""Compiled 1 ms sampling of a deformed motion (Algorithm 1, step c).

Per sample: x_d = x_o + x_s and its first two derivatives (eq. 13; the Horner loop of
``deformation.kernels.eval_into``), the closed-form inverse kinematics of the elbow branch,
``qd = J^-1 xd``, ``qdd = J^-1 (xdd - Jdot qd)`` (eq. 26) and the nominal torques
``tau = M(q) qdd + C(q, qd) qd + G(q) + F(qd)`` (eq. 21). The necessary check of the samples
stays numpy (``violations.sample_violations``): compiled it measured slower, its cost being
the Reason objects it builds.

Why numba: the numpy path (``motions.sample``) is ~150
small array operations on 300-700 samples, its cost the per-call overhead; one compiled loop
over the samples does the same arithmetic in the same order as ``arm_model`` and
``arm_dynamics.ArmDynamics`` (point values: they agree with numpy to rounding; NaN where
out of reach, as there). The numpy code stays the reference (``volley_common.kernels``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from volley_planner.deformation.kernels import eval_into

_JIT = {"cache": True, "fastmath": False, "error_model": "numpy"}


@njit(**_JIT)
def _inverse_kinematics(x, l, elbow, q):
    """``arm_model.inverse_kinematics`` of one task sample into ``q (3,)``."""
    l1, l2, l3 = l[0], l[1], l[2]
    wx, wy = x[0] - l3 * math.cos(x[2]), x[1] - l3 * math.sin(x[2])
    c2 = (wx * wx + wy * wy - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    q2 = elbow * math.acos(c2) if abs(c2) <= 1.0 else math.nan
    q1 = math.atan2(wy, wx) - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2))
    q[0], q[1], q[2] = q1, q2, x[2] - q1 - q2


@njit(**_JIT)
def _jacobian_inverse_times(l, q, v0, v1, v2, out):
    """``arm_model.jacobian_inverse_times`` into ``out (3,)``."""
    l1, l2, l3 = l[0], l[1], l[2]
    c1, s1 = math.cos(q[0]), math.sin(q[0])
    c12, s12 = math.cos(q[0] + q[1]), math.sin(q[0] + q[1])
    s2, s3, s23 = math.sin(q[1]), math.sin(q[2]), math.sin(q[1] + q[2])
    out[0] = (c12 * v0 + s12 * v1 + l3 * s3 * v2) / (l1 * s2)
    out[1] = -((l1 * c1 + l2 * c12) * v0 + (l1 * s1 + l2 * s12) * v1 + l3 * (l1 * s23 + l2 * s3) * v2) / (l1 * l2 * s2)
    out[2] = (c1 * v0 + s1 * v1 + (l2 * s2 + l3 * s23) * v2) / (l2 * s2)


@njit(**_JIT)
def _task_to_joint(l, q, xd, xdd, qd, qdd):
    """``arm_model.task_to_joint`` (with ``jdot_qd``) of one sample into ``qd, qdd (3,)``."""
    _jacobian_inverse_times(l, q, xd[0], xd[1], xd[2], qd)
    th0, th1 = q[0], q[0] + q[1]
    th2 = th1 + q[2]
    w0 = qd[0]
    w1 = qd[0] + qd[1]
    w2 = w1 + qd[2]
    ax = -(l[0] * math.cos(th0) * (w0 * w0) + l[1] * math.cos(th1) * (w1 * w1) + l[2] * math.cos(th2) * (w2 * w2))
    ay = -(l[0] * math.sin(th0) * (w0 * w0) + l[1] * math.sin(th1) * (w1 * w1) + l[2] * math.sin(th2) * (w2 * w2))
    _jacobian_inverse_times(l, q, xdd[0] - ax, xdd[1] - ay, xdd[2] - 0.0 * w0, qdd)


@njit(**_JIT)
def _inverse_dynamics(q, qd, qdd, dyn, tau):
    """``ArmDynamics.inverse_dynamics`` (eq. 21) into ``tau (3,)``; ``dyn (7, 3)``: alpha,
    beta, gamma, armature, viscous and Coulomb friction, (g_x, g_y, 0)."""
    a1, a2, a3 = dyn[0, 0], dyn[0, 1], dyn[0, 2]
    b12, b23, b13 = dyn[1, 0], dyn[1, 1], dyn[1, 2]
    ar = dyn[3]
    c2, c3, c23 = math.cos(q[1]), math.cos(q[2]), math.cos(q[1] + q[2])
    s2, s3, s23 = math.sin(q[1]), math.sin(q[2]), math.sin(q[1] + q[2])
    m33 = a3 + ar[2]
    m23 = a3 + b23 * c3
    m22 = a2 + a3 + 2 * b23 * c3 + ar[1]
    m13 = a3 + b23 * c3 + b13 * c23
    m12 = a2 + a3 + b12 * c2 + 2 * b23 * c3 + b13 * c23
    m11 = a1 + a2 + a3 + 2 * b12 * c2 + 2 * b23 * c3 + 2 * b13 * c23 + ar[0]
    w1 = qd[0]
    w2 = w1 + qd[1]
    w3 = w2 + qd[2]
    t3 = b23 * s3 * qd[2] * (w2 + w3)
    h1 = -b12 * s2 * qd[1] * (w1 + w2) - t3 - b13 * s23 * (qd[1] + qd[2]) * (w1 + w3)
    h2 = (b12 * s2 + b13 * s23) * w1 * w1 - t3
    h3 = b13 * s23 * w1 * w1 + b23 * s3 * w2 * w2
    gx, gy = dyn[6, 0], dyn[6, 1]
    th1 = q[0]
    th2 = th1 + q[1]
    th3 = th2 + q[2]
    p3 = dyn[2, 2] * (gx * math.sin(th3) - gy * math.cos(th3))
    p2 = dyn[2, 1] * (gx * math.sin(th2) - gy * math.cos(th2))
    p1 = dyn[2, 0] * (gx * math.sin(th1) - gy * math.cos(th1))
    g = (p3 + p2 + p1, p3 + p2, p3)
    h = (h1, h2, h3)
    mq = (
        m11 * qdd[0] + m12 * qdd[1] + m13 * qdd[2],
        m12 * qdd[0] + m22 * qdd[1] + m23 * qdd[2],
        m13 * qdd[0] + m23 * qdd[1] + m33 * qdd[2],
    )
    for i in range(3):
        v = qd[i]
        sign = math.nan if v != v else (1.0 if v > 0 else -1.0 if v < 0 else 0.0)
        tau[i] = mq[i] + (h[i] + g[i] + (dyn[4, i] * v + dyn[5, i] * sign))


@njit(**_JIT)
def sample_motion(t, bp_o, c_o, bp_s, c_s, link, elbow, dyn):
    """The samples of ``motions.sample`` at ``t (N,)``: ``(7, N, 3)`` = x, xd, xdd (x_o +
    x_s, pieces ``bp_o, c_o`` and ``bp_s, c_s``), q, qd, qdd, tau."""
    out = np.zeros((7, t.size, 3))
    free = np.full(t.size, -1, dtype=np.int64)
    eval_into(bp_o, c_o, t, free, np.int64(3), out)  # int64, not a literal: one signature
    eval_into(bp_s, c_s, t, free, np.int64(3), out)
    for i in range(t.size):
        _inverse_kinematics(out[0, i], link, elbow, out[3, i])
        _task_to_joint(link, out[3, i], out[1, i], out[2, i], out[4, i], out[5, i])
        _inverse_dynamics(out[3, i], out[4, i], out[5, i], dyn, out[6, i])
    return out


def dynamics_table(dyn) -> np.ndarray:
    """``dyn``'s constants as the ``(7, 3)`` float64 table of :func:`sample_motion`: alpha,
    beta, gamma, armature, viscous and Coulomb friction, (g_x, g_y, 0), read from
    ``ArmDynamics.kernel_parameters`` (the one packing of the model, cached on it)."""
    p = dyn.kernel_parameters
    table = np.zeros((7, 3))
    table[:6] = p[:18].reshape(6, 3)
    table[6, :2] = p[18:20]
    return table


def warm_up() -> int:
    """Runs each kernel once on tiny inputs (compiles, or loads numba's cache); their count."""
    bp = np.array([0.0, 1.0])
    c = np.zeros((1, 4, 3))
    c[0, 0] = (0.5, 0.3, 0.2)
    table = np.ones((7, 3))
    sample_motion(np.array([0.0, 0.5]), bp, c, bp, c, np.array([0.3, 0.3, 0.1]), 1.0, table)
    return 1


KERNELS = (sample_motion,)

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
def _joint_sample(x, xd, xdd, l, elbow, dyn, q, qd, qdd, tau):
    """One sample: ``arm_model.inverse_kinematics``, ``task_to_joint`` (with ``jdot_qd``) and
    ``ArmDynamics.inverse_dynamics`` (eq. 21) into ``q, qd, qdd, tau (3,)``. Each sine and
    cosine is evaluated once and shared by the three steps (they were 39 calls, now 9, the sums by addition theorems)."""
    l1, l2, l3 = l[0], l[1], l[2]
    cp, sp = math.cos(x[2]), math.sin(x[2])
    wx, wy = x[0] - l3 * cp, x[1] - l3 * sp
    c2 = (wx * wx + wy * wy - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    q2 = elbow * math.acos(c2) if abs(c2) <= 1.0 else math.nan
    cq2, sq2 = math.cos(q2), math.sin(q2)
    q1 = math.atan2(wy, wx) - math.atan2(l2 * sq2, l1 + l2 * cq2)
    q3 = x[2] - q1 - q2
    q[0], q[1], q[2] = q1, q2, q3
    c1, s1, c3, s3 = math.cos(q1), math.sin(q1), math.cos(q3), math.sin(q3)
    # the sums of angles by the addition theorems: agree with cos/sin of the sums to rounding
    c12, s12 = c1 * cq2 - s1 * sq2, s1 * cq2 + c1 * sq2
    c23, s23 = cq2 * c3 - sq2 * s3, sq2 * c3 + cq2 * s3
    c123, s123 = c12 * c3 - s12 * s3, s12 * c3 + c12 * s3
    # J^-1 rows (arm_model.jacobian_inverse_times), applied to xd, then to xdd - Jdot qd
    d1, d12, d2 = l1 * sq2, l1 * l2 * sq2, l2 * sq2
    r1 = (c12, s12, l3 * s3)
    r2 = (l1 * c1 + l2 * c12, l1 * s1 + l2 * s12, l3 * (l1 * s23 + l2 * s3))
    r3 = (c1, s1, l2 * sq2 + l3 * s23)
    qd[0] = (r1[0] * xd[0] + r1[1] * xd[1] + r1[2] * xd[2]) / d1
    qd[1] = -(r2[0] * xd[0] + r2[1] * xd[1] + r2[2] * xd[2]) / d12
    qd[2] = (r3[0] * xd[0] + r3[1] * xd[1] + r3[2] * xd[2]) / d2
    w0 = qd[0]
    w1 = qd[0] + qd[1]
    w2 = w1 + qd[2]
    ax = -(l1 * c1 * (w0 * w0) + l2 * c12 * (w1 * w1) + l3 * c123 * (w2 * w2))
    ay = -(l1 * s1 * (w0 * w0) + l2 * s12 * (w1 * w1) + l3 * s123 * (w2 * w2))
    v0, v1, v2 = xdd[0] - ax, xdd[1] - ay, xdd[2] - 0.0 * w0
    qdd[0] = (r1[0] * v0 + r1[1] * v1 + r1[2] * v2) / d1
    qdd[1] = -(r2[0] * v0 + r2[1] * v1 + r2[2] * v2) / d12
    qdd[2] = (r3[0] * v0 + r3[1] * v1 + r3[2] * v2) / d2
    _inverse_dynamics(qd, qdd, dyn, (cq2, c3, c23, sq2, s3, s23), (s1, s12, s123, c1, c12, c123), tau)


@njit(**_JIT)
def _inverse_dynamics(qd, qdd, dyn, trig, theta_trig, tau):
    """``ArmDynamics.inverse_dynamics`` (eq. 21) into ``tau (3,)``; ``trig``: cos, sin of q2,
    q3, q2 + q3; ``theta_trig``: sin, cos of the absolute angles; ``dyn (7, 3)``: alpha, beta,
    gamma, armature, viscous and Coulomb friction, (g_x, g_y, 0)."""
    c2, c3, c23, s2, s3, s23 = trig
    st1, st2, st3, ct1, ct2, ct3 = theta_trig
    a1, a2, a3 = dyn[0, 0], dyn[0, 1], dyn[0, 2]
    b12, b23, b13 = dyn[1, 0], dyn[1, 1], dyn[1, 2]
    ar = dyn[3]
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
    p3 = dyn[2, 2] * (gx * st3 - gy * ct3)
    p2 = dyn[2, 1] * (gx * st2 - gy * ct2)
    p1 = dyn[2, 0] * (gx * st1 - gy * ct1)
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
        _joint_sample(out[0, i], out[1, i], out[2, i], link, elbow, dyn, out[3, i], out[4, i], out[5, i], out[6, i])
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

"""The planar 3R arm in closed form: forward and inverse kinematics, J^-1 and Jdot qd, and the
inverse dynamics of eq. 21, for the motion database and Algorithm 1's samples.

The same formulas serve numpy (vectorised over leading axes) and CasADi SX (scalars): ``m`` is
the math namespace (numpy or casadi) providing cos/sin, so the optimisation of
:mod:`optimal_motion` and the 1 ms samples use one model.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING

import numpy as np

from volley_planner.bounds.samples import Samples

if TYPE_CHECKING:
    from volley_planner.database.optimal_motion import MotionSpec


@dataclass(frozen=True)
class ArmParameters:
    """The numbers of one arm the optimisation uses (cell.yaml ``arm``, gravity rotated into
    the robot base frame). Both arms are mirror images: the same numbers in their own frames."""

    link_lengths: np.ndarray
    link_masses: np.ndarray
    link_com: np.ndarray
    link_izz: np.ndarray
    armature: np.ndarray
    viscous_friction: np.ndarray
    gravity: np.ndarray  # in-plane (g_x, g_y) in the base frame
    joint_range: np.ndarray  # (3, 2)
    tau_nom: float
    elbow_sign: int

    @classmethod
    def from_cell(cls, cell, robot: str = "left") -> "ArmParameters":
        a = cell.params["arm"]
        _, rot = cell.base_pose(robot)
        g_table = np.asarray(cell.model.opt.gravity, float)
        g_base = rot.T @ g_table
        return cls(
            link_lengths=np.asarray(a["link_lengths"], float),
            link_masses=np.asarray(a["link_masses"], float),
            link_com=np.asarray(a["link_com"], float),
            link_izz=np.asarray(a["link_izz"], float),
            armature=np.asarray(a.get("armature", [0, 0, 0]), float),
            viscous_friction=np.asarray(a.get("viscous_friction", [0, 0, 0]), float),
            gravity=np.array([g_base[0], g_base[1]]),
            joint_range=np.asarray(a["joint_range"], float),
            tau_nom=float(a["tau_nom"]),
            elbow_sign=int(a["elbow_sign"]),
        )

    def to_dict(self) -> dict:
        return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> "ArmParameters":
        return cls(**{k: (np.asarray(v, float) if isinstance(v, list) else v) for k, v in d.items()})

    def q2_bounds(self, spec: MotionSpec) -> tuple[float, float]:
        lo, hi = self.joint_range[1] + np.array([spec.joint_margin, -spec.joint_margin])
        if self.elbow_sign > 0:
            return max(lo, spec.elbow_margin), hi
        return lo, min(hi, -spec.elbow_margin)

    def joint_bounds(self, spec: MotionSpec) -> np.ndarray:
        b = self.joint_range + np.array([spec.joint_margin, -spec.joint_margin])
        b[1] = self.q2_bounds(spec)
        return b


# ---------------------------------------------------------------------- closed-form model
def _constants(p: ArmParameters):
    l, ms, r, i = p.link_lengths, p.link_masses, p.link_com, p.link_izz
    alpha = (
        i[0] + ms[0] * r[0] ** 2 + (ms[1] + ms[2]) * l[0] ** 2,
        i[1] + ms[1] * r[1] ** 2 + ms[2] * l[1] ** 2,
        i[2] + ms[2] * r[2] ** 2,
    )
    beta = ((ms[1] * r[1] + ms[2] * l[1]) * l[0], ms[2] * r[2] * l[1], ms[2] * r[2] * l[0])
    gamma = (ms[0] * r[0] + (ms[1] + ms[2]) * l[0], ms[1] * r[1] + ms[2] * l[1], ms[2] * r[2])
    return [float(v) for v in alpha], [float(v) for v in beta], [float(v) for v in gamma]


def forward_kinematics(l, q, m=np):
    """(x, y, phi) of the paddle centre; ``q`` a sequence of the three joint angles."""
    a1, a12 = q[0], q[0] + q[1]
    a123 = a12 + q[2]
    return (
        l[0] * m.cos(a1) + l[1] * m.cos(a12) + l[2] * m.cos(a123),
        l[0] * m.sin(a1) + l[1] * m.sin(a12) + l[2] * m.sin(a123),
        a123,
    )


def jacobian_inverse_times(l, q, v, m=np):
    """``J(q)^-1 v`` in closed form (rows as in ``kinematic_bounds.jacobian_inverse_interval``):

    row 1 = [c12, s12, l3 s3] / (l1 s2)
    row 2 = -[l1 c1 + l2 c12, l1 s1 + l2 s12, l3 (l1 s23 + l2 s3)] / (l1 l2 s2)
    row 3 = [c1, s1, l2 s2 + l3 s23] / (l2 s2)"""
    l1, l2, l3 = l
    c1, s1 = m.cos(q[0]), m.sin(q[0])
    c12, s12 = m.cos(q[0] + q[1]), m.sin(q[0] + q[1])
    s2, s3, s23 = m.sin(q[1]), m.sin(q[2]), m.sin(q[1] + q[2])
    r1 = (c12 * v[0] + s12 * v[1] + l3 * s3 * v[2]) / (l1 * s2)
    r2 = -((l1 * c1 + l2 * c12) * v[0] + (l1 * s1 + l2 * s12) * v[1] + l3 * (l1 * s23 + l2 * s3) * v[2]) / (
        l1 * l2 * s2
    )
    r3 = (c1 * v[0] + s1 * v[1] + (l2 * s2 + l3 * s23) * v[2]) / (l2 * s2)
    return r1, r2, r3


def jdot_qd(l, q, qd, m=np):
    """``Jdot(q, qd) qd`` = (-sum l_i cos(theta_i) w_i^2, -sum l_i sin(theta_i) w_i^2, 0),
    theta_i / w_i the absolute link angles / angular velocities."""
    th = (q[0], q[0] + q[1], q[0] + q[1] + q[2])
    w = (qd[0], qd[0] + qd[1], qd[0] + qd[1] + qd[2])
    ax = -(l[0] * m.cos(th[0]) * w[0] ** 2 + l[1] * m.cos(th[1]) * w[1] ** 2 + l[2] * m.cos(th[2]) * w[2] ** 2)
    ay = -(l[0] * m.sin(th[0]) * w[0] ** 2 + l[1] * m.sin(th[1]) * w[1] ** 2 + l[2] * m.sin(th[2]) * w[2] ** 2)
    return ax, ay, 0.0 * w[0]


def task_to_joint(l, q, xd, xdd, m=np):
    """(qd, qdd) of the joint motion through ``q`` with task velocity/acceleration xd, xdd:
    ``qd = J^-1 xd``, ``qdd = J^-1 (xdd - Jdot qd)`` (the arm is square, eq. 26)."""
    qd = jacobian_inverse_times(l, q, xd, m)
    a = jdot_qd(l, q, qd, m)
    qdd = jacobian_inverse_times(l, q, (xdd[0] - a[0], xdd[1] - a[1], xdd[2] - a[2]), m)
    return qd, qdd


def inverse_dynamics(p: ArmParameters, q, qd, qdd, m=np):
    """``tau = M(q) qdd + C(q, qd) qd + G(q) + B qd`` (eq. 21) of the planar 3R arm in closed
    form -- the formulas of :mod:`volley_planner.bounds.arm_dynamics` (see its docstring), written
    once more for CasADi symbols; armature on the diagonal of M, viscous friction B."""
    (a1, a2, a3), (b12, b23, b13), gam = _constants(p)
    ar, bv = p.armature, p.viscous_friction
    gx, gy = float(p.gravity[0]), float(p.gravity[1])
    c2, c3, c23 = m.cos(q[1]), m.cos(q[2]), m.cos(q[1] + q[2])
    s2, s3, s23 = m.sin(q[1]), m.sin(q[2]), m.sin(q[1] + q[2])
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
    th1, th2, th3 = q[0], q[0] + q[1], q[0] + q[1] + q[2]
    p3 = gam[2] * (gx * m.sin(th3) - gy * m.cos(th3))
    p2 = gam[1] * (gx * m.sin(th2) - gy * m.cos(th2))
    p1 = gam[0] * (gx * m.sin(th1) - gy * m.cos(th1))
    g3 = p3
    g2 = p2 + g3
    g1 = p1 + g2
    return (
        m11 * qdd[0] + m12 * qdd[1] + m13 * qdd[2] + h1 + g1 + bv[0] * qd[0],
        m12 * qdd[0] + m22 * qdd[1] + m23 * qdd[2] + h2 + g2 + bv[1] * qd[1],
        m13 * qdd[0] + m23 * qdd[1] + m33 * qdd[2] + h3 + g3 + bv[2] * qd[2],
    )


def columns(a):
    """The three columns of ``(..., 3)`` samples."""
    a = np.asarray(a, float)
    return a[..., 0], a[..., 1], a[..., 2]


def inverse_kinematics(p: ArmParameters, x) -> np.ndarray:
    """Vectorised closed-form IK (``PlanarArm.inverse``) on the configured elbow branch,
    ``(n, 3)`` task samples -> ``(n, 3)`` joint angles. NaN where out of reach."""
    l1, l2, l3 = p.link_lengths
    x = np.atleast_2d(np.asarray(x, float))
    wx, wy = x[:, 0] - l3 * np.cos(x[:, 2]), x[:, 1] - l3 * np.sin(x[:, 2])
    c2 = (wx * wx + wy * wy - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    with np.errstate(invalid="ignore"):
        q2 = p.elbow_sign * np.arccos(np.where(np.abs(c2) <= 1.0, c2, np.nan))
    q1 = np.arctan2(wy, wx) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
    return np.stack([q1, q2, x[:, 2] - q1 - q2], -1)


def joint_samples(p: ArmParameters, t, x, xd, xdd) -> Samples:
    """The joint motion and torques of the task motion (x, xd, xdd) sampled at ``t``."""
    q = inverse_kinematics(p, x)
    qd, qdd = task_to_joint(p.link_lengths, columns(q), columns(xd), columns(xdd))
    qd, qdd = np.stack(qd, -1), np.stack(qdd, -1)
    tau = np.stack(inverse_dynamics(p, columns(q), columns(qd), columns(qdd)), -1)
    return Samples(
        np.asarray(t, float), np.asarray(x, float), np.asarray(xd, float), np.asarray(xdd, float), q, qd, qdd, tau
    )


def jacobian_times(l, q, v, m=np):
    """``J(q) v``: task velocity of the joint velocity ``v``."""
    a1, a12 = q[0], q[0] + q[1]
    a123 = a12 + q[2]
    s1, s12, s123 = l[0] * m.sin(a1), l[1] * m.sin(a12), l[2] * m.sin(a123)
    c1, c12, c123 = l[0] * m.cos(a1), l[1] * m.cos(a12), l[2] * m.cos(a123)
    return (
        -(s1 + s12 + s123) * v[0] - (s12 + s123) * v[1] - s123 * v[2],
        (c1 + c12 + c123) * v[0] + (c12 + c123) * v[1] + c123 * v[2],
        v[0] + v[1] + v[2],
    )

"""Computed torque with an outer PD loop (CT + PD, Sec. IV-C of the paper), no ROS.

    tau = M(q) (q̈_d - K_p e - K_v ė) + N(q, q̇),   e = q - q_d,
    N(q, q̇) = C(q, q̇) q̇ + G(q) + F(q̇)            (eq. 21; F = B q̇ viscous friction)

With an exact model the closed loop obeys ë + K_v ė + K_p e = M⁻¹ τ_dist (the error
dynamics under Sec. IV-C); critically damped for K_v = 2 sqrt(K_p). M and C q̇ + G come
from Pinocchio (crba, nonLinearEffects) on the arm model built from volley_description.
"""

from __future__ import annotations

import numpy as np

#: The paper's gains (Sec. V-D): critically damped, K_v = 2 sqrt(K_p).
PAPER_KP = (1369.0, 1089.0, 841.0)
PAPER_KV = (74.0, 66.0, 58.0)


class ComputedTorquePD:
    """The control law for one arm. ``arm`` is a volley_description.arm_model.ArmModel
    (possibly built with a mass_scale to emulate model mismatch, eq. 28)."""

    def __init__(self, arm, kp=PAPER_KP, kv=PAPER_KV):
        import pinocchio as pin

        self._pin = pin
        self.model = arm.model
        self.data = arm.model.createData()
        self.friction = np.asarray(arm.viscous_friction, float)
        self.kp = np.asarray(kp, float)
        self.kv = np.asarray(kv, float)
        if self.kp.shape != (3,) or self.kv.shape != (3,) or np.any(self.kp <= 0) or np.any(self.kv <= 0):
            raise ValueError(f"gains must be three positive numbers each, got kp={kp}, kv={kv}")

    def mass_matrix(self, q) -> np.ndarray:
        m = self._pin.crba(self.model, self.data, np.asarray(q, float))
        return np.triu(m) + np.triu(m, 1).T  # crba fills the upper triangle

    def nonlinear(self, q, qd) -> np.ndarray:
        """N(q, q̇) = C q̇ + G + B q̇ (eq. 21)."""
        qd = np.asarray(qd, float)
        return self._pin.nonLinearEffects(self.model, self.data, np.asarray(q, float), qd) + self.friction * qd

    def torque(self, q, qd, q_des, qd_des, qdd_des) -> np.ndarray:
        e = np.asarray(q, float) - q_des
        ed = np.asarray(qd, float) - qd_des
        u = -self.kp * e - self.kv * ed
        return self.mass_matrix(q) @ (np.asarray(qdd_des, float) + u) + self.nonlinear(q, qd)

    def feed_forward(self, q_des, qd_des, qdd_des) -> np.ndarray:
        """The torque the reference needs with zero error: M(q_d) q̈_d + N(q_d, q̇_d)."""
        return self.mass_matrix(q_des) @ np.asarray(qdd_des, float) + self.nonlinear(q_des, qd_des)

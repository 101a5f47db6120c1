"""Closed-form kinematics of the planar 3R arm in its base frame (pure numpy).

Task space x = (x, y, phi): the paddle centre and the paddle angle phi = q1 + q2 + q3
(the angle of link 3, along which the flat paddle lies). These are the coordinates of the
paper's example motion (Sec. V-D) and of every hit request.
"""

from __future__ import annotations

import math

import numpy as np


def wrap_angle(a):
    """``a`` (rad) wrapped into [-π, π): a float for a float, an array for an array."""
    if isinstance(a, (float, int)):
        return (a + math.pi) % (2 * math.pi) - math.pi
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


class PlanarArm:
    """Planar 3R arm with link lengths ``(l1, l2, l3)``; ``l3`` reaches the paddle centre."""

    def __init__(self, link_lengths, elbow_sign: int = 1):
        self.l = np.asarray(link_lengths, dtype=float)
        if self.l.shape != (3,) or np.any(self.l <= 0):
            raise ValueError(f"link_lengths must be three positive numbers, got {link_lengths!r}")
        if elbow_sign not in (1, -1):
            raise ValueError("elbow_sign must be +1 or -1")
        self.elbow_sign = elbow_sign

    def forward(self, q) -> np.ndarray:
        """(x, y, phi) of the paddle for joint angles ``q``."""
        q = np.asarray(q, float)
        a1, a12, a123 = q[0], q[0] + q[1], q[0] + q[1] + q[2]
        l1, l2, l3 = self.l
        return np.array(
            [
                l1 * np.cos(a1) + l2 * np.cos(a12) + l3 * np.cos(a123),
                l1 * np.sin(a1) + l2 * np.sin(a12) + l3 * np.sin(a123),
                a123,
            ]
        )

    def jacobian(self, q) -> np.ndarray:
        """d(x, y, phi)/dq, 3x3."""
        q = np.asarray(q, float)
        a1, a12, a123 = q[0], q[0] + q[1], q[0] + q[1] + q[2]
        l1, l2, l3 = self.l
        s1, s12, s123 = l1 * np.sin(a1), l2 * np.sin(a12), l3 * np.sin(a123)
        c1, c12, c123 = l1 * np.cos(a1), l2 * np.cos(a12), l3 * np.cos(a123)
        return np.array([[-s1 - s12 - s123, -s12 - s123, -s123], [c1 + c12 + c123, c12 + c123, c123], [1.0, 1.0, 1.0]])

    def inverse(self, x) -> np.ndarray:
        """Joint angles reaching task pose ``x`` on the configured elbow branch.

        Raises ValueError when the wrist point is out of reach."""
        x = np.asarray(x, float)
        l1, l2, l3 = self.l
        wx, wy = x[0] - l3 * np.cos(x[2]), x[1] - l3 * np.sin(x[2])
        c2 = (wx * wx + wy * wy - l1 * l1 - l2 * l2) / (2 * l1 * l2)
        if not -1.0 <= c2 <= 1.0:
            raise ValueError(f"task pose {x.tolist()} is out of reach (cos q2 = {c2:.4f})")
        q2 = self.elbow_sign * np.arccos(c2)
        q1 = np.arctan2(wy, wx) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
        return np.array([q1, q2, x[2] - q1 - q2])

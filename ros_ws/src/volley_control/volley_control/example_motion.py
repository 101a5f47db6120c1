"""A smooth two-phase joint motion for controller tests and benchmarks: rest → the paper's
hit state (Sec. V-D: x_h = (1.1, 0.5, 0.64), ẋ_h = (−1, 0.7, 0) at t_h = 0.375 s) → rest.

Each phase is a joint-space quintic (q̈ = 0 at the hit), not the optimal motion of the
motion database (issue #3): it exercises the same states and speeds, which is what a
tracking test needs.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .reference import quintic_hermite_coefficients

PAPER_HIT = np.array([1.1, 0.5, 0.64])
PAPER_HIT_VELOCITY = np.array([-1.0, 0.7, 0.0])
PAPER_T_HIT = 0.375


@dataclass
class SampledMotion:
    t: np.ndarray      # s from the start, (n,)
    q: np.ndarray      # (n, 3)
    qd: np.ndarray
    qdd: np.ndarray


def _phase(c: np.ndarray, s: np.ndarray):
    q = sum(c[k] * s[:, None] ** k for k in range(6))
    qd = sum(k * c[k] * s[:, None] ** (k - 1) for k in range(1, 6))
    qdd = sum(k * (k - 1) * c[k] * s[:, None] ** (k - 2) for k in range(2, 6))
    return q, qd, qdd


def rest_hit_rest(cell, robot: str, t_hit: float = PAPER_T_HIT, t_end: float = 0.9, dt: float = 0.001,
                  hit=PAPER_HIT, hit_velocity=PAPER_HIT_VELOCITY) -> SampledMotion:
    """The two-phase motion sampled every ``dt`` (both ends included)."""
    kin = cell.kinematics()
    q_rest = cell.rest_q(robot)
    q_hit = kin.inverse(hit)
    qd_hit = np.linalg.solve(kin.jacobian(q_hit), hit_velocity)
    z = np.zeros(3)
    c1 = quintic_hermite_coefficients(t_hit, q_rest, z, z, q_hit, qd_hit, z)
    c2 = quintic_hermite_coefficients(t_end - t_hit, q_hit, qd_hit, z, q_rest, z, z)
    t = np.round(np.arange(0.0, t_end + dt / 2, dt), 9)
    first = t < t_hit
    a = _phase(c1, t[first])
    b = _phase(c2, t[~first] - t_hit)
    return SampledMotion(t, *(np.vstack([x, y]) for x, y in zip(a, b)))

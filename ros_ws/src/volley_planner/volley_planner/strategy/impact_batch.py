"""Vectorised flight and impact pieces of the eq. 40 search (numpy, the reference).

The damped flight of the puck in closed form (release velocities, positions), the batch
inverse impact (``impact_model.solve_hit`` for many rows at once: ω_h = 0, contact at the
paddle centre) and ``ManipulabilityMap``, the lookup of ω_max,opp over a half field (its
lookup compiled in ``search_kernels`` unless ``volley_common.kernels`` selects numpy).
"""

from __future__ import annotations

import math

import numpy as np

from volley_perception.flight_predictor import HittingRegion
from volley_common import kernels
from volley_planner.strategy import search_kernels
from volley_planner.strategy.impact_model import ImpactParams


def release_velocities(p0, p1, T, g: float, c: float) -> np.ndarray:
    """(N, 2) velocities at p0 (N, 2) that reach p1 (N, 2) after T (N,) s under gravity (0, -g)
    and linear damping c: the closed-form damped flight solved for v0."""
    p0, p1, T = np.asarray(p0, float), np.asarray(p1, float), np.asarray(T, float)
    a = np.array([0.0, -g])
    if c <= 1e-9:
        return (p1 - p0 - 0.5 * a * T[:, None] ** 2) / T[:, None]
    f = (1.0 - np.exp(-c * T))[:, None] / c
    return a / c + (p1 - p0 - (a / c) * T[:, None]) / f


def damped_flight(p0, v0, t, g: float, c: float) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities (..., 2) at times t (broadcast against p0/v0 rows)."""
    a = np.array([0.0, -g])
    t = np.asarray(t, float)[..., None]
    if c <= 1e-9:
        return p0 + v0 * t + 0.5 * a * t * t, v0 + a * t
    e = np.exp(-c * t)
    return p0 + (v0 - a / c) * (1.0 - e) / c + (a / c) * t, (v0 - a / c) * e + a / c


def hit_normal_batch(v_in, w_in, v_out, p: ImpactParams, omega_d: float = 0.0):
    """The geometric half of the vectorised ``impact_model.solve_hit`` (ω_h = 0, contact at the
    paddle centre): the face normal n (N, 2) that turns incoming (v_in, w_in) into v_out with
    φ_h minimising (ω' - ω_d)², the outgoing spin ω' (N,) and whether friction slides (N,).
    None of it depends on how the paddle yields. Rows with Δv = 0 get NaN."""
    v_in, v_out = np.atleast_2d(v_in), np.atleast_2d(v_out)
    w_in = np.broadcast_to(np.asarray(w_in, float), v_in.shape[:1])
    dv = v_out - v_in
    mag = np.linalg.norm(dv, axis=1)
    mag = np.where(mag < 1e-9, np.nan, mag)
    beta_max = math.atan(p.mu)
    s = np.clip((w_in - omega_d) * p.radius / (2.0 * mag), -1.0, 1.0)
    beta = np.arcsin(s)
    sliding = np.abs(beta) >= beta_max
    beta = np.clip(beta, -beta_max, beta_max)
    theta = np.arctan2(dv[:, 1], dv[:, 0]) - beta
    n = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    j_t = dv[:, 1] * n[:, 0] - dv[:, 0] * n[:, 1]  # dv . t, t = z x n
    return n, w_in - 2.0 * j_t / p.radius, sliding


def paddle_velocity_batch(v_in, w_in, v_out, n, p: ImpactParams, mass_ratio=1.0) -> np.ndarray:
    """The contact-point (= paddle) velocity u (N, 2) that, with face normal ``n`` from
    :func:`hit_normal_batch`, gives the impulse v_out - v_in. ``mass_ratio`` (scalar or (N,)):
    μ = m_eff / (m_eff + m_puck) of a paddle that yields (1: immovable, the impact model of
    ``impact_model``); it scales the impulse the same relative paddle velocity produces, in the
    normal and the tangential direction alike (the tangential effective mass is taken equal to
    the normal one)."""
    v_in, v_out = np.atleast_2d(v_in), np.atleast_2d(v_out)
    w_in = np.broadcast_to(np.asarray(w_in, float), v_in.shape[:1])
    dv = v_out - v_in
    t = np.stack([-n[:, 1], n[:, 0]], axis=1)
    j_n, j_t = np.sum(dv * n, axis=1), np.sum(dv * t, axis=1)
    mu = np.broadcast_to(np.asarray(mass_ratio, float), j_n.shape)
    u_n = np.sum(v_in * n, axis=1) + j_n / ((1.0 + p.e) * mu)
    u_t = np.sum(v_in * t, axis=1) - w_in * p.radius + 3.0 * j_t / (p.stick * mu)
    return u_n[:, None] * n + u_t[:, None] * t


def solve_hit_batch(v_in, w_in, v_out, p: ImpactParams, omega_d: float = 0.0, mass_ratio=1.0):
    """Vectorised ``impact_model.solve_hit`` with ω_h = 0 and the contact at the paddle
    centre: the face normal n (N, 2), the contact-point (= paddle) velocity u (N, 2), the
    outgoing spin ω' (N,) and whether friction slides (N,) -- :func:`hit_normal_batch` then
    :func:`paddle_velocity_batch`."""
    n, w_out, sliding = hit_normal_batch(v_in, w_in, v_out, p, omega_d)
    return n, paddle_velocity_batch(v_in, w_in, v_out, n, p, mass_ratio), w_out, sliding


class ManipulabilityMap:
    """Best normalised manipulability |sin q2| = √det(J Jᵀ)/(l1 l2) over paddle angles and
    faces for puck-centre positions in ``robot``'s hitting region, on a ``cell_size`` grid of
    the table (0 where the region does not reach)."""

    def __init__(self, region: HittingRegion, width: float, length: float, cell_size: float = 0.02):
        self.cell = float(cell_size)
        self.x0, self.y0 = -width / 2, 0.0
        nx, ny = int(math.ceil(width / cell_size)), int(math.ceil(length / cell_size))
        xs = self.x0 + (np.arange(nx) + 0.5) * cell_size
        ys = self.y0 + (np.arange(ny) + 0.5) * cell_size
        X, Y = np.meshgrid(xs, ys, indexing="ij")
        pts = np.column_stack([X.ravel(), Y.ravel()])
        inside = region.contains(pts)
        best = np.zeros(pts.shape[0])
        idx = np.nonzero(inside)[0]
        if idx.size:
            b = region.to_base(pts[idx])
            face_n = np.stack([-np.sin(region.phis), np.cos(region.phis)], axis=-1)
            for side in (1.0, -1.0):
                p = b[:, None, :] - region.standoff * side * face_n[None, :, :]
                task = np.concatenate([p, np.broadcast_to(region.phis[None, :, None], p.shape[:2] + (1,))], axis=-1)
                q, ok = region.ik(task)
                m = np.where(ok, np.abs(np.sin(q[..., 1])), 0.0).max(axis=1)
                best[idx] = np.maximum(best[idx], m)
        self.values = best.reshape(nx, ny)

    def __call__(self, xy) -> np.ndarray:
        xy = np.asarray(xy, float)
        if kernels.compiled() and xy.ndim == 2:
            xy = np.ascontiguousarray(xy)
            return search_kernels.map_values(self.values, xy, float(self.x0), float(self.y0), self.cell)
        i = np.floor((xy[..., 0] - self.x0) / self.cell).astype(int)
        j = np.floor((xy[..., 1] - self.y0) / self.cell).astype(int)
        ok = (i >= 0) & (i < self.values.shape[0]) & (j >= 0) & (j < self.values.shape[1])
        out = np.zeros(xy.shape[:-1])
        out[ok] = self.values[i[ok], j[ok]]
        return out

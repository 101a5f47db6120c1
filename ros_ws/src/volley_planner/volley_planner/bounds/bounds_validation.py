"""Reference evaluation for the feasibility bounds: a paper-like example motion, the true
(densely sampled) joint motion and torques of a task-space trajectory, and a closed-loop
simulation of the CT + PD controller on the exact arm model with bounded disturbances.

Used by the soundness tests, ``bench/bounds.py`` and ``bench/torque_bound_figures.py``: the
bounds of :mod:`kinematic_bounds` / :mod:`torque_bounds` must contain everything computed
here, and tightness is reported against it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from volley_planner.bounds.arm_dynamics import ArmDynamics
from volley_planner.bounds.bernstein import PiecewisePolynomial
from volley_planner.bounds.kinematic_bounds import equitemporal_grid
from volley_planner.bounds.samples import Samples
from volley_planner.bounds.torque_bounds import PDGains

PAPER_REST = np.array([1.3, 0.3, np.pi / 4])
PAPER_HIT = np.array([1.1, 0.5, 0.64])
PAPER_HIT_VELOCITY = np.array([-1.0, 0.7, 0.0])
PAPER_T_HIT = 0.375


@dataclass
class ExampleMotion:
    """Original motion x_o (piecewise cubic on its own grid), the spline part x_s of a
    deformation to a new hit state, and the equitemporal deformation grid."""

    original: PiecewisePolynomial
    spline: PiecewisePolynomial
    deformation_grid: np.ndarray
    t_hit: float
    t_final: float

    @property
    def deformed(self) -> PiecewisePolynomial:
        return self.original + self.spline


def two_phase_hermite(rest, hit, hit_velocity, t_hit, t_final) -> PiecewisePolynomial:
    """Cubic Hermite rest -> hit (with velocity) at ``t_hit`` -> rest at ``t_final``."""
    z = np.zeros(3)
    return PiecewisePolynomial.hermite(
        [0.0, t_hit, t_final], [rest, hit, rest], [z, np.asarray(hit_velocity, float), z]
    )


def paper_like_motion(
    t_hit: float = PAPER_T_HIT,
    t_final: float = 1.0,
    new_hit=(1.05, 0.55, 0.70),
    new_hit_velocity=(-1.1, 0.8, 0.1),
    n_original_per_phase: int = 17,
    n_deformation: int = 35,
) -> ExampleMotion:
    """The paper's Sec. V-D example as a two-phase motion: original rest (1.3, 0.3, pi/4) ->
    hit (1.1, 0.5, 0.64) with velocity (-1, 0.7, 0) at t_h = 0.375 s -> rest, on an original
    grid of ``n_original_per_phase`` intervals per phase; deformed (cubic spline part, n = 2)
    to ``new_hit`` / ``new_hit_velocity`` at the same time, with an equitemporal deformation
    grid of ``n_deformation`` intervals. Defaults give 68 superimposed intervals (Fig. 17)."""
    xo = two_phase_hermite(PAPER_REST, PAPER_HIT, PAPER_HIT_VELOCITY, t_hit, t_final)
    grid = np.r_[
        np.linspace(0.0, t_hit, n_original_per_phase + 1), np.linspace(t_hit, t_final, n_original_per_phase + 1)[1:]
    ]
    xo = xo.restricted(grid)
    dx = np.asarray(new_hit, float) - PAPER_HIT
    dv = np.asarray(new_hit_velocity, float) - PAPER_HIT_VELOCITY
    z = np.zeros(3)
    xs = PiecewisePolynomial.hermite([0.0, t_hit, t_final], [z, dx, z], [z, dv, z])
    return ExampleMotion(xo, xs, equitemporal_grid(0.0, t_final, n_deformation), t_hit, t_final)


def random_example_motion(rng, spline_degree: int = 3, offset_scale: float = 0.0) -> ExampleMotion:
    """A random admissible two-phase motion near the paper's example (for property tests):
    original rest -> hit -> rest (cubic Hermite) on a random uneven grid; a spline part of
    ``spline_degree`` (1: piecewise linear, 3: cubic Hermite, 5: quintic Hermite with random hit
    acceleration, 7: quintic plus a random septic term per phase) moving the hit state and
    velocity; a random equitemporal deformation grid. ``offset_scale``: the constant shift
    delta_x_i is folded into the spline part (a random constant up to that size)."""
    t_hit = rng.uniform(0.30, 0.45)
    t_final = t_hit + rng.uniform(0.45, 0.6)
    rest = PAPER_REST + rng.uniform(-1, 1, 3) * [0.03, 0.03, 0.05]
    hit = PAPER_HIT + rng.uniform(-1, 1, 3) * [0.05, 0.05, 0.1]
    vel = PAPER_HIT_VELOCITY + rng.uniform(-1, 1, 3) * [0.3, 0.3, 0.3]
    xo = two_phase_hermite(rest, hit, vel, t_hit, t_final)
    n1, n2 = rng.integers(4, 20, 2)
    g1 = np.sort(np.r_[0.0, rng.uniform(0, t_hit, n1 - 1), t_hit])
    g2 = np.sort(np.r_[rng.uniform(t_hit, t_final, n2 - 1), t_final])
    xo = xo.restricted(np.unique(np.r_[g1, g2]))
    dx = rng.uniform(-1, 1, 3) * [0.05, 0.05, 0.08]
    dv = rng.uniform(-1, 1, 3) * [0.2, 0.2, 0.2]
    z = np.zeros(3)
    knots = [0.0, t_hit, t_final]
    if spline_degree == 1:
        xs = PiecewisePolynomial(knots, np.stack([np.stack([z, dx]), np.stack([dx, -dx])]))
    elif spline_degree == 3:
        xs = PiecewisePolynomial.hermite(knots, [z, dx, z], [z, dv, z])
    elif spline_degree in (5, 7):
        da = rng.uniform(-1, 1, 3) * 2.0
        xs = PiecewisePolynomial.hermite(knots, [z, dx, z], [z, dv, z], [z, da, z])
        if spline_degree == 7:
            # s^4 (1 - s)^3 bumps keep the boundary values and velocities
            bump = np.zeros((2, 8, 3))
            for k, cf in enumerate([1.0, -3.0, 3.0, -1.0]):
                bump[:, 4 + k, :] = cf
            bump *= rng.uniform(-1, 1, (2, 1, 3)) * 0.5
            xs = PiecewisePolynomial(knots, np.pad(xs.coeffs, ((0, 0), (0, 2), (0, 0))) + bump)
    else:
        raise ValueError("spline_degree must be 1, 3, 5 or 7")
    if offset_scale:
        c = xs.coeffs.copy()
        c[:, 0, :] += rng.uniform(-1, 1, 3) * offset_scale
        xs = PiecewisePolynomial(xs.breakpoints, c)
    n_def = int(rng.integers(8, 40))
    return ExampleMotion(xo, xs, equitemporal_grid(0.0, t_final, n_def), t_hit, t_final)


# ---------------------------------------------------------------------- true joint motion
def inverse_kinematics(arm, x) -> np.ndarray:
    """Vectorised ``PlanarArm.inverse`` for ``(n, 3)`` task samples."""
    x = np.asarray(x, float)
    l1, l2, l3 = arm.l
    wx = x[:, 0] - l3 * np.cos(x[:, 2])
    wy = x[:, 1] - l3 * np.sin(x[:, 2])
    c2 = (wx * wx + wy * wy - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    if np.any(np.abs(c2) > 1.0):
        raise ValueError("task samples out of reach")
    q2 = arm.elbow_sign * np.arccos(c2)
    q1 = np.arctan2(wy, wx) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
    return np.stack([q1, q2, x[:, 2] - q1 - q2], -1)


def jacobian(arm, q) -> np.ndarray:
    l1, l2, l3 = arm.l
    th = np.cumsum(q, axis=-1)
    s, c = np.sin(th) * arm.l, np.cos(th) * arm.l
    one = np.ones(q.shape[:-1])
    return np.stack(
        [
            np.stack([-(s[..., 0] + s[..., 1] + s[..., 2]), -(s[..., 1] + s[..., 2]), -s[..., 2]], -1),
            np.stack([c[..., 0] + c[..., 1] + c[..., 2], c[..., 1] + c[..., 2], c[..., 2]], -1),
            np.stack([one, one, one], -1),
        ],
        -2,
    )


def joint_motion(arm, x, xd, xdd):
    """True ``(q, qd, qdd)`` of task samples: IK, ``J^-1 xd``, ``J^-1 (xdd - Jdot qd)``."""
    q = inverse_kinematics(arm, x)
    j = jacobian(arm, q)
    qd = np.linalg.solve(j, np.asarray(xd, float)[..., None])[..., 0]
    th = np.cumsum(q, axis=-1)
    w = np.cumsum(qd, axis=-1)
    l = np.asarray(arm.l, float)
    jdqd = np.stack([-(l * np.cos(th) * w**2).sum(-1), -(l * np.sin(th) * w**2).sum(-1), np.zeros(len(q))], -1)
    qdd = np.linalg.solve(j, (np.asarray(xdd, float) - jdqd)[..., None])[..., 0]
    return q, qd, qdd


def sample_true_motion(arm, dyn: ArmDynamics, trajectory: PiecewisePolynomial, t) -> Samples:
    """The true joint motion and nominal torques of ``trajectory`` sampled at ``t``."""
    t = np.asarray(t, float)
    x, xd, xdd = trajectory(t), trajectory(t, 1), trajectory(t, 2)
    q, qd, qdd = joint_motion(arm, x, xd, xdd)
    return Samples(t, x, xd, xdd, q, qd, qdd, dyn.inverse_dynamics(q, qd, qdd))


# ---------------------------------------------------------------------- closed loop
@dataclass
class ClosedLoopResult:
    """Batch of closed-loop runs, arrays ``(n_steps + 1, batch, 3)`` at times ``t``."""

    t: np.ndarray
    e: np.ndarray
    ed: np.ndarray
    tau: np.ndarray


@dataclass
class _CtPdLoop:
    """The CT + PD controller on the exact model and the plant it drives (:func:`simulate_ct_pd`),
    on the reference ``ref`` sampled at the RK4 half steps."""

    dyn: ArmDynamics
    ref: Samples
    gains: PDGains
    disturbance: object
    contact: tuple | None
    dm: np.ndarray | None

    def external(self, t):
        """(fed-forward contact torque, true external torque) at ``t``."""
        contact = self.contact
        if contact is None or not (contact[0] <= t <= contact[1]):
            return 0.0, 0.0
        return np.asarray(contact[2], float), contact[3](t)

    def control(self, i, t, q, qd):
        ref, dyn = self.ref, self.dyn
        e = q - ref.q[i]
        ed = qd - ref.qd[i]
        m = dyn.mass_matrix(q)
        n_ = dyn.nonlinear(q, qd)
        v = ref.qdd[i] - self.gains.kv * ed - self.gains.kp * e
        tau_c, tau_ext = self.external(t)
        tau = np.einsum("bij,bj->bi", m, v) + n_ + tau_c
        return e, ed, m, n_, v, tau, tau_ext

    def accel(self, i, t, q, qd):
        e, ed, m, n_, v, tau, tau_ext = self.control(i, t, q, qd)
        mp = m if self.dm is None else m + self.dm
        rhs = tau + self.disturbance(t, q, m) - n_ - tau_ext
        return np.linalg.solve(mp, rhs[..., None])[..., 0]


def _rk4_step(accel, i, t, q, qd, dt):
    """One classical RK4 step of ``(q, qd)``; ``accel(i, t, q, qd)`` at half-step index i."""
    k1q, k1v = qd, accel(i, t, q, qd)
    k2q, k2v = qd + 0.5 * dt * k1v, accel(i + 1, t + 0.5 * dt, q + 0.5 * dt * k1q, qd + 0.5 * dt * k1v)
    k3q, k3v = qd + 0.5 * dt * k2v, accel(i + 1, t + 0.5 * dt, q + 0.5 * dt * k2q, qd + 0.5 * dt * k2v)
    k4q, k4v = qd + dt * k3v, accel(i + 2, t + dt, q + dt * k3q, qd + dt * k3v)
    return q + dt / 6 * (k1q + 2 * k2q + 2 * k3q + k4q), qd + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)


def simulate_ct_pd(
    arm,
    dyn: ArmDynamics,
    trajectory: PiecewisePolynomial,
    disturbance,
    batch: int,
    gains: PDGains = PDGains(),
    dt: float = 5e-4,
    t_final=None,
    contact=None,
    delta_m=None,
    initial_error=None,
) -> ClosedLoopResult:
    """RK4 simulation of the plant ``(M + Delta M) qdd + N + tau_ext = tau + tau_d`` under the
    CT + PD controller ``tau = M (qdd_d - K_v ed - K_p e) + N + tau_ext_c`` (the exact model;
    with ``delta_m = None`` the error dynamics are exactly ``edd + K_v ed + K_p e =
    M^-1 tau_dist``), starting on the trajectory (zero error) unless ``initial_error =
    (e0, ed0)`` (each ``(3,)`` or ``(batch, 3)``) is given.

    ``disturbance(t, q, m) -> (batch, 3)``: the disturbance torque ``tau_d`` at time t given the
    configurations and mass matrices of the batch. ``contact``: ``(t_start, t_end, tau_center,
    tau_ext_fn)`` with ``tau_ext_fn(t) -> (batch, 3)`` the true external torque inside the window
    (the controller feeds ``tau_center`` forward there). ``delta_m``: constant ``(3, 3)`` or
    ``(batch, 3, 3)`` plant mass-matrix error."""
    t0, t1 = trajectory.span
    t1 = t1 if t_final is None else t_final
    n = int(round((t1 - t0) / dt))
    th = t0 + 0.5 * dt * np.arange(2 * n + 1)  # half steps for RK4
    ref = sample_true_motion(arm, dyn, trajectory, th)
    dm = None if delta_m is None else np.broadcast_to(np.asarray(delta_m, float), (batch, 3, 3))
    loop = _CtPdLoop(dyn, ref, gains, disturbance, contact, dm)
    q = np.repeat(ref.q[:1], batch, axis=0)
    qd = np.repeat(ref.qd[:1], batch, axis=0)
    if initial_error is not None:
        q = q + np.asarray(initial_error[0], float)
        qd = qd + np.asarray(initial_error[1], float)
    out_e, out_ed, out_tau = [], [], []
    for step in range(n + 1):
        i = 2 * step
        t = th[i]
        e, ed, _m, _n, _v, tau, _ = loop.control(i, t, q, qd)
        out_e.append(e)
        out_ed.append(ed)
        out_tau.append(tau)
        if step == n:
            break
        q, qd = _rk4_step(loop.accel, i, t, q, qd, dt)
    return ClosedLoopResult(th[::2], np.array(out_e), np.array(out_ed), np.array(out_tau))


def disturbance_laws(tau_dist, batch: int = 6, seed: int = 0, switch_period: float = 0.01):
    """A batch of disturbance laws inside ``|tau_d,i| <= tau_dist[i]``, cycling through six
    kinds: none; for joint i = 1..3 the sign pattern of row i of M^-1 (drives e_i towards its
    worst case ``W / k_p``); random values held for ``switch_period``; a bang-bang law at
    5 Hz with random signs. Returns ``law(t, q, m) -> (batch, 3)``."""
    d = np.asarray(tau_dist, float) * np.ones(3)
    rng = np.random.default_rng(seed)
    n_rand = 400
    levels = rng.uniform(-1, 1, (n_rand, batch, 3))
    signs = rng.choice([-1.0, 1.0], (batch, 3))
    phase = rng.uniform(0, 2 * np.pi, batch)
    kind = np.arange(batch) % 6

    def law(t, q, m):
        minv = np.linalg.inv(m)
        row = np.clip(kind - 1, 0, 2)
        worst = np.sign(minv[np.arange(len(kind)), row])  # (batch, 3)
        rand = levels[int(t / switch_period) % n_rand]
        bang = signs * np.sign(np.sin(2 * np.pi * 5.0 * t + phase))[:, None]
        out = np.where(
            ((kind >= 1) & (kind <= 3))[:, None],
            worst,
            np.where((kind == 4)[:, None], rand, np.where((kind == 5)[:, None], bang, 0.0)),
        )
        return d * out

    return law

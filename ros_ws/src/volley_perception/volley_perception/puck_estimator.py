"""Puck state estimation from the mocap pose stream (pure numpy; no ROS).

State ``s = (x, y, yaw, vx, vy, omega)`` in the ``table`` frame. The flight between contacts
is known exactly: on the air cushion

    v' = -c v + (0, -g sin(alpha)),   omega' = -c_w omega

(cell.yaml: puck.linear_damping c, puck.angular_damping c_w, table tilt), so one frame
interval is an affine map with the gravity as a known input, discretised exactly.

Choice: a Kalman filter (not a windowed least-squares parabola fit).

* The model is linear with a known input, so with a diffuse prior the KF *is* the weighted
  least-squares fit of that model over every frame since the last (re)initialisation - the
  parabola fit over a growing window - at O(1) cost per frame (6x6 algebra, tens of µs)
  instead of a refit per frame; the whole estimation + prediction + strategy chain has one
  4 ms frame (goal p99 <= 1 ms).
* Dropped and burst-lost frames are just a longer ``dt``; the innovation covariance S that
  the Mahalanobis gate needs comes for free and widens correctly across a gap (a window fit
  would need its own residual statistics and a minimum sample count).
* Board bounces: the prediction step propagates through a bounce with the restitution law
  (like the Robot Air Hockey Challenge's puck tracker, a KF with rim bounces), so the
  post-bounce velocity is known at once and only its uncertainty is inflated (restitution
  scatter, board friction, spin coupling). A window fit would have to restart after the
  bounce and know nothing until three new frames arrived.
* The small white-acceleration process noise (``accel_noise``) stands for unmodelled
  effects (uneven air cushion, drag from spin) and bounds the filter's memory.

Gating and faults:

* A frame whose 3-dof innovation (x, y, wrapped yaw) has a squared Mahalanobis distance above
  ``gate_chi2`` is rejected (outcome REJECTED) and buffered.
* A rejected frame near a board (within ``bounce_zone`` of where the puck centre touches it)
  is a bounce the prediction missed (restitution far from the model, a bounce inside a burst):
  the filter restarts at the measurement with the predicted velocity reflected off that board
  and a wide velocity covariance (BOUNCE_REINIT).
* ``max_consecutive_rejections`` mutually consistent rejected frames away from the boards mean
  the puck really moved elsewhere (a paddle hit, a throw, a reset): re-initialise from the
  buffered frames (REINITIALISED). A gap longer than ``max_gap`` also re-initialises.
* Compiled path: the prediction and update steps (``_propagate``, ``_kalman_update``) run
  as numba kernels (``estimator_kernels``) unless ``volley_common.kernels`` selects this
  numpy code, the reference.
* Invalid input raises, leaving the state untouched: NonFiniteError, TimeReversalError
  (capture time not after the previous frame's), OutOfTableError (pose off the playing
  surface). All are EstimatorError (a ValueError) with the offending ``field``.
"""

from __future__ import annotations

import enum
import math
from collections import Counter
from dataclasses import dataclass

import numpy as np

from volley_description.kinematics import wrap_angle

from volley_common import kernels
from volley_perception import estimator_kernels


# --- errors ------------------------------------------------------------------------------
class EstimatorError(ValueError):
    """A pose the estimator refuses; ``field`` names the offending input."""

    def __init__(self, field: str, problem: str):
        super().__init__(f"{field}: {problem}")
        self.field = field
        self.problem = problem


class NonFiniteError(EstimatorError):
    pass


class TimeReversalError(EstimatorError):
    pass


class OutOfTableError(EstimatorError):
    pass


class Outcome(str, enum.Enum):
    INITIALISED = "initialised"  # first frame (or after reset()): position only
    ACCEPTED = "accepted"
    BOUNCE = "bounce"  # accepted; the prediction went through a board bounce
    BOUNCE_REINIT = "bounce_reinit"  # gated out next to a board: velocity re-initialised
    REJECTED = "rejected"  # gated out (outlier); state unchanged
    REINITIALISED = "reinitialised"  # track lost (jump away from boards, long gap): restarted


# --- the cell ----------------------------------------------------------------------------
def _cell_floats(p: dict, *keys: str) -> list[float]:
    """The cell parameters (cell.yaml) named by dotted keys such as ``"puck.radius"``."""
    out = []
    for key in keys:
        section, name = key.split(".")
        out.append(float(p[section][name]))
    return out


@dataclass(frozen=True)
class PuckModel:
    gravity_in_plane: float = 9.81 * math.sin(math.radians(15.0))
    linear_damping: float = 0.05
    angular_damping: float = 0.05
    restitution_board: float = 0.8

    @classmethod
    def from_cell_params(cls, p: dict) -> "PuckModel":
        t = p["table"]
        g = float(t["gravity"] * math.sin(math.radians(t["tilt_deg"])))
        return cls(g, *_cell_floats(p, "puck.linear_damping", "puck.angular_damping", "restitution.board"))


@dataclass(frozen=True)
class TableGeometry:
    """Where the puck centre can be: x in [-(w/2 - r), w/2 - r], y in [r, length - r], and
    not inside the net (|x| < net_thickness/2 + r for y < net_height + r)."""

    width: float = 2.4
    length: float = 1.6
    puck_radius: float = 0.035
    net_height: float = 0.35
    net_thickness: float = 0.02

    @classmethod
    def from_cell_params(cls, p: dict) -> "TableGeometry":
        keys = ("table.width", "table.length", "puck.radius", "table.net_height", "table.net_thickness")
        return cls(*_cell_floats(p, *keys))

    def walls(self, y: float):
        """(name, axis, sign, limit): a constraint sign * (s[axis] - limit) >= 0 on the centre."""
        r = self.puck_radius
        w = [
            ("left_board", 0, +1, -self.width / 2 + r),
            ("right_board", 0, -1, self.width / 2 - r),
            ("bottom_board", 1, +1, r),
            ("top_board", 1, -1, self.length - r),
        ]
        if y < self.net_height:
            w += [
                ("net_left_face", 0, -1, -(self.net_thickness / 2 + r)),
                ("net_right_face", 0, +1, self.net_thickness / 2 + r),
            ]
        return w


@dataclass(frozen=True)
class EstimatorConfig:
    position_sigma: float = 0.0003  # m, per axis, of a fit with ``reference_markers`` markers
    yaw_sigma: float = 0.015  # rad, same
    reference_markers: int = 4  # sigma scales with sqrt(reference_markers / n_markers)
    accel_noise: float = 0.02  # m/s^2/sqrt(Hz): white-acceleration process noise
    alpha_noise: float = 2.0  # rad/s^2/sqrt(Hz): same for the spin
    initial_velocity_sigma: float = 5.0  # m/s: diffuse prior of a (re)initialisation
    initial_omega_sigma: float = 60.0  # rad/s
    gate_chi2: float = 16.27  # 3 dof, 0.999
    bounce_min_speed: float = 0.03  # m/s: slower normal contact is resting, not a bounce
    bounce_velocity_sigma: float = 0.1  # m/s added to the normal velocity at a bounce (of 1 m/s)
    bounce_tangent_sigma: float = 0.05  # m/s per m/s of normal speed: board friction
    bounce_omega_sigma: float = 10.0  # rad/s: spin change at a bounce
    bounce_zone: float = 0.02  # m beyond the contact line: a gated-out frame here is a bounce
    max_consecutive_rejections: int = 2
    max_speed: float = 20.0  # m/s: rejected frames implying more are not one track
    max_gap: float = 0.25  # s without frames before the track restarts
    out_of_table_margin: float = 0.02  # m beyond the contact lines still accepted (contact penetration)


@dataclass(frozen=True)
class PuckEstimate:
    t_ns: int
    x: float
    y: float
    yaw: float  # unwrapped
    vx: float
    vy: float
    omega: float
    covariance: np.ndarray  # 6x6, order (x, y, yaw, vx, vy, omega)
    frames: int  # frames fused since the last (re)initialisation

    @property
    def state(self) -> np.ndarray:
        return np.array([self.x, self.y, self.yaw, self.vx, self.vy, self.omega])


# --- the filter --------------------------------------------------------------------------
def _decay_terms(c: float, dt: float) -> tuple[float, float, float]:
    """e^{-c dt}, (1 - e^{-c dt})/c, (dt - (1 - e^{-c dt})/c)/c, stable as c -> 0."""
    cd = c * dt
    if abs(cd) < 1e-6:
        return 1.0 - cd, dt - 0.5 * c * dt * dt, 0.5 * dt * dt
    e = math.exp(-cd)
    phi = (1.0 - e) / c
    return e, phi, (dt - phi) / c


class PuckEstimator:
    def __init__(
        self,
        model: PuckModel = PuckModel(),
        table: TableGeometry = TableGeometry(),
        config: EstimatorConfig = EstimatorConfig(),
    ):
        self.model, self.table, self.config = model, table, config
        self._fv = estimator_kernels.filter_vector(model, table, config)  # for the compiled steps
        self.counters: Counter = Counter()
        self.reset()

    @classmethod
    def from_cell_params(cls, params: dict, config: EstimatorConfig = EstimatorConfig()) -> "PuckEstimator":
        return cls(PuckModel.from_cell_params(params), TableGeometry.from_cell_params(params), config)

    def reset(self) -> None:
        self.s: np.ndarray | None = None
        self.P: np.ndarray | None = None
        self.t_ns: int | None = None  # time of the state
        self.last_frame_ns: int | None = None  # time of the last frame seen (accepted or not)
        self.frames = 0
        self._rejected: list[tuple[int, np.ndarray, int]] = []
        self.last_bounces: list[str] = []

    @property
    def state(self) -> PuckEstimate | None:
        if self.s is None:
            return None
        return PuckEstimate(self.t_ns, *(float(v) for v in self.s), self.P.copy(), self.frames)

    # --- model ---------------------------------------------------------------------------
    def _transition(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """F, input u (the gravity contribution) and Q for a flight of ``dt`` seconds."""
        m, cfg = self.model, self.config
        e, phi, psi = _decay_terms(m.linear_damping, dt)
        ew, phiw, _ = _decay_terms(m.angular_damping, dt)
        F = np.eye(6)
        F[0, 3] = F[1, 4] = phi
        F[3, 3] = F[4, 4] = e
        F[2, 5], F[5, 5] = phiw, ew
        u = np.array([0.0, -m.gravity_in_plane * psi, 0.0, 0.0, -m.gravity_in_plane * phi, 0.0])
        Q = np.zeros((6, 6))
        for i, q in ((0, cfg.accel_noise**2), (1, cfg.accel_noise**2), (2, cfg.alpha_noise**2)):
            Q[i, i] = q * dt**3 / 3
            Q[i, i + 3] = Q[i + 3, i] = q * dt**2 / 2
            Q[i + 3, i + 3] = q * dt
        return F, u, Q

    def _flow(self, s: np.ndarray, dt: float) -> np.ndarray:
        F, u, _ = self._transition(dt)
        return F @ s + u

    def _propagate(self, s: np.ndarray, P: np.ndarray, dt: float):
        """Mean and covariance after ``dt`` of flight, reflecting off boards and net.
        Returns (s, P, names of the boards bounced off)."""
        if kernels.compiled():
            s, P, codes, n = estimator_kernels.propagate(
                np.asarray(s, float), np.asarray(P, float), float(dt), self._fv
            )
            return s, P, [estimator_kernels.WALLS[c] for c in codes[:n]]
        F, _, Q = self._transition(dt)
        P = F @ P @ F.T + Q
        bounces = []
        remaining = dt
        cfg, e_board = self.config, self.model.restitution_board
        for _ in range(4):
            end = self._flow(s, remaining)
            hit = None
            for name, axis, sign, lim in self.table.walls(s[1]):
                g0, g1 = sign * (s[axis] - lim), sign * (end[axis] - lim)
                if g1 >= 0 or sign * s[axis + 3] >= 0 and g0 < 0:
                    continue
                if g0 <= 0:
                    tau = 0.0
                else:  # bisection for the contact time (the flight is monotone enough in 4 ms)
                    lo, hi = 0.0, remaining
                    for _ in range(30):
                        mid = 0.5 * (lo + hi)
                        if sign * (self._flow(s, mid)[axis] - lim) > 0:
                            lo = mid
                        else:
                            hi = mid
                    tau = hi
                if hit is None or tau < hit[0]:
                    hit = (tau, name, axis, sign)
            if hit is None:
                return end, P, bounces
            tau, name, axis, sign = hit
            s = self._flow(s, tau)
            remaining -= tau
            vn = sign * s[axis + 3]  # < 0: into the wall
            if -vn < cfg.bounce_min_speed:  # resting contact: stop the normal motion
                s[axis + 3] = 0.0
                continue
            s[axis + 3] = -e_board * s[axis + 3]
            J = np.eye(6)
            J[axis, axis], J[axis + 3, axis + 3] = -1.0, -e_board
            P = J @ P @ J.T
            speed = abs(vn)
            other = 1 - axis
            P[axis + 3, axis + 3] += (cfg.bounce_velocity_sigma * speed) ** 2
            P[other + 3, other + 3] += (cfg.bounce_tangent_sigma * speed) ** 2
            P[5, 5] += cfg.bounce_omega_sigma**2
            bounces.append(name)
        return self._flow(s, remaining), P, bounces

    def predict(self, t_ns: int) -> PuckEstimate:
        """The estimate propagated (with bounces) to ``t_ns`` >= the state's time; no update."""
        if self.s is None:
            raise RuntimeError("no estimate yet")
        dt = (t_ns - self.t_ns) * 1e-9
        if dt < 0:
            raise TimeReversalError("t_ns", f"{t_ns} is before the estimate at {self.t_ns}")
        s, P, _ = self._propagate(self.s.copy(), self.P, dt)
        return PuckEstimate(int(t_ns), *(float(v) for v in s), P, self.frames)

    # --- measurements ----------------------------------------------------------------------
    def _R(self, n_markers: int) -> np.ndarray:
        cfg = self.config
        k = cfg.reference_markers / max(int(n_markers), 1)
        return np.diag([cfg.position_sigma**2 * k, cfg.position_sigma**2 * k, cfg.yaw_sigma**2 * k])

    def _check(self, t_ns: int, z: np.ndarray) -> None:
        if not np.all(np.isfinite(z)):
            bad = [n for n, v in zip(("x", "y", "yaw"), z) if not math.isfinite(v)]
            raise NonFiniteError("pose." + ",".join(bad), "NaN or inf")
        if self.last_frame_ns is not None and t_ns <= self.last_frame_ns:
            raise TimeReversalError(
                "capture_time",
                f"{t_ns * 1e-9:.6f} s is not after the previous frame at {self.last_frame_ns * 1e-9:.6f} s",
            )
        tb, m = self.table, self.config.out_of_table_margin
        xl, yl, yh = tb.width / 2 - tb.puck_radius + m, tb.puck_radius - m, tb.length - tb.puck_radius + m
        if not (abs(z[0]) <= xl and yl <= z[1] <= yh):
            raise OutOfTableError(
                "pose.position",
                f"({z[0]:.3f}, {z[1]:.3f}) m is off the table (|x| <= {xl:.3f}, {yl:.3f} <= y <= {yh:.3f})",
            )

    def _initialise(self, t_ns: int, z: np.ndarray, n_markers: int, velocity=None, vel_sigma=None) -> None:
        cfg = self.config
        R = self._R(n_markers)
        self.s = np.zeros(6)
        self.s[:3] = z
        self.P = np.zeros((6, 6))
        self.P[:3, :3] = R
        if velocity is not None:
            self.s[3:] = velocity
        vs = vel_sigma if vel_sigma is not None else cfg.initial_velocity_sigma
        self.P[3, 3] = self.P[4, 4] = vs**2
        self.P[5, 5] = cfg.initial_omega_sigma**2
        self.t_ns = int(t_ns)
        self.frames = 1
        self._rejected.clear()

    def _kalman_update(self, s, P, z, R):
        if kernels.compiled():
            s_new, P_new, d2 = estimator_kernels.kalman_update(s, P, np.asarray(z, float), R)
            return s_new, P_new, float(d2)
        yv = z - s[:3]
        yv[2] = wrap_angle(yv[2])
        S = P[:3, :3] + R
        Sinv = np.linalg.inv(S)
        d2 = float(yv @ Sinv @ yv)
        K = P[:, :3] @ Sinv
        s_new = s + K @ yv
        IKH = np.eye(6)
        IKH[:, :3] -= K
        P_new = IKH @ P @ IKH.T + K @ R @ K.T  # Joseph form
        return s_new, P_new, d2

    def update(self, t_ns: int, x: float, y: float, yaw: float, n_markers: int = 4) -> Outcome:
        """Fuse one pose captured at ``t_ns`` (sim ns). Raises EstimatorError on invalid input."""
        z = np.array([x, y, yaw], float)
        self._check(t_ns, z)
        self.last_frame_ns = int(t_ns)
        cfg = self.config
        self.last_bounces = []
        if self.s is None:
            self._initialise(t_ns, z, n_markers)
            return self._count(Outcome.INITIALISED)
        dt = (t_ns - self.t_ns) * 1e-9
        if dt > cfg.max_gap:
            self._initialise(t_ns, z, n_markers)
            return self._count(Outcome.REINITIALISED)
        z[2] = self.s[2] + wrap_angle(z[2] - self.s[2] - self.s[5] * dt) + self.s[5] * dt  # unwrap
        s_pred, P_pred, bounces = self._propagate(self.s.copy(), self.P, dt)
        s_new, P_new, d2 = self._kalman_update(s_pred, P_pred, z, self._R(n_markers))
        if d2 <= cfg.gate_chi2:
            self.s, self.P, self.t_ns = s_new, P_new, int(t_ns)
            self.frames += 1
            self._rejected.clear()
            self.last_bounces = bounces
            return self._count(Outcome.BOUNCE if bounces else Outcome.ACCEPTED)
        # Gated out. A bounce the prediction missed?
        wall = self._near_wall(z, s_pred)
        if wall is not None:
            _, axis, sign, _ = wall
            v = s_pred[3:].copy()
            if sign * v[axis] < 0:
                v[axis] = -self.model.restitution_board * v[axis]
            self._initialise(
                t_ns,
                z,
                n_markers,
                velocity=v,
                vel_sigma=max(1.0, cfg.bounce_velocity_sigma * 10) * max(abs(v[axis]), 0.1),
            )
            self.P[5, 5] = cfg.initial_omega_sigma**2
            self.last_bounces = [wall[0]]
            return self._count(Outcome.BOUNCE_REINIT)
        # An outlier - or the puck went elsewhere (paddle hit, throw): buffer and decide.
        self._rejected.append((int(t_ns), z, int(n_markers)))
        if len(self._rejected) >= 2:
            (ta, za, _), (tb, zb, _) = self._rejected[-2], self._rejected[-1]
            if np.hypot(*(zb[:2] - za[:2])) > cfg.max_speed * (tb - ta) * 1e-9:
                self._rejected = self._rejected[-1:]  # not one track: the older one was an outlier
        if len(self._rejected) >= cfg.max_consecutive_rejections:
            frames = list(self._rejected)
            t0, z0, n0 = frames[0]
            self._initialise(t0, z0, n0)
            for tk, zk, nk in frames[1:]:
                s_pred, P_pred, _ = self._propagate(self.s.copy(), self.P, (tk - self.t_ns) * 1e-9)
                self.s, self.P, _ = self._kalman_update(s_pred, P_pred, zk, self._R(nk))
                self.t_ns = tk
                self.frames += 1
            return self._count(Outcome.REINITIALISED)
        return self._count(Outcome.REJECTED)

    def _near_wall(self, z: np.ndarray, s_pred: np.ndarray):
        zone = self.config.bounce_zone
        best = None
        for wall in self.table.walls(min(z[1], s_pred[1])):
            _, axis, sign, lim = wall
            g = min(sign * (z[axis] - lim), sign * (s_pred[axis] - lim))
            into = min(sign * self.s[axis + 3], sign * s_pred[axis + 3]) < -self.config.bounce_min_speed
            if into and g < zone and (best is None or g < best[0]):
                best = (g, wall)
        return None if best is None else best[1]

    def _count(self, outcome: Outcome) -> Outcome:
        self.counters[outcome.value] += 1
        return outcome

"""Free-flight prediction of the puck on the tilted air table (paper Sec. V-A; pure numpy).

Between contacts each axis follows the damped, gravity-driven motion of the air cushion
(linear damping c, in-plane gravity a = (0, -g sin α)), in closed form:

    v(t) = (v0 - a/c) e^{-ct} + a/c,    p(t) = p0 + (v0 - a/c)(1 - e^{-ct})/c + (a/c) t,
    ω(t) = ω0 e^{-c_ω t}.

Boards (x = ±W/2, y = 0, y = L) and the net (the box x ∈ ±t/2, y ∈ [0, h]) are walls for
the puck centre, inflated by the puck radius (rounded corners for the net's top end). A
contact is found by sampling the signed distance and bisecting the first crossing; the
response is the rigid disc impact with restitution e_board and Coulomb friction μ_board
(``disc_wall_impulse``, with the soft contact's partial sticking κ, see
``impact_model``), and the soft MuJoCo contact's duration is modelled
as a dwell: the normal coordinate stays at the wall for ``contact_dwell`` seconds (the
half period of the calibrated spring-damper, ~9 ms for the board), the tangential one moves
on at the mean of the in/out tangential velocities. Without the dwell the post-bounce
position would lead the simulated one by e·v_n·τ (≈1 cm at 1.5 m/s).

Hitting region (``HittingRegion``): puck-centre positions in the robot's half field (with
margins to boards and net) at which the paddle, with either ±y face against the puck, can
be placed by the elbow-branch IK of ``volley_description.kinematics.PlanarArm`` inside the
joint limits and away from the elbow singularity, for at least one of a set of sampled
paddle angles. ``FlightPredictor.hit_candidates`` returns the samples (every 5 ms by
default) of the first in-region stretch of the predicted flight.

Compiled path: ``predict``, ``FlightPrediction.states_at`` / ``in_contact`` and
``HittingRegion.contains`` run as numba loops (``flight_kernels``) unless
``volley_common.kernels`` selects this numpy code, the reference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from volley_description.kinematics import wrap_angle

from volley_common import kernels
from volley_perception import flight_kernels

ROBOTS = ("left", "right")


# --- small types --------------------------------------------------------------------------
@dataclass(frozen=True)
class PuckState:
    """Planar puck state in the table frame: position (m), velocity (m/s), spin ω (rad/s
    about the table z axis)."""

    x: float
    y: float
    vx: float
    vy: float
    omega: float = 0.0

    def as_array(self) -> np.ndarray:
        return np.array([self.x, self.y, self.vx, self.vy, self.omega])

    @staticmethod
    def from_array(a) -> "PuckState":
        return PuckState(*(float(v) for v in a[:5]))

    @property
    def position(self) -> np.ndarray:
        return np.array([self.x, self.y])

    @property
    def velocity(self) -> np.ndarray:
        return np.array([self.vx, self.vy])


@dataclass(frozen=True)
class Bounce:
    """A board or net contact: time of first touch, where (puck centre), which obstacle,
    the outward normal n, and the state just before / just after the (rigid) impact."""

    t: float
    obstacle: str
    normal: tuple
    before: PuckState
    after: PuckState


@dataclass(frozen=True)
class HitCandidate:
    """A possible hit time t_h (s, same clock as the predicted initial state) with the
    predicted puck state at t_h."""

    t: float
    state: PuckState


@dataclass(frozen=True)
class _Segment:
    t0: float
    t1: float  # end of the segment (next contact time or horizon)
    s0: np.ndarray  # (x, y, vx, vy, ω) at t0
    kind: str = "flight"  # "flight" or "contact" (dwell at a wall)
    normal: np.ndarray | None = None
    v_t_mean: float = 0.0  # contact segments: tangential speed during the dwell


@dataclass
class FlightPrediction:
    """Piecewise closed-form trajectory from ``t0`` to ``t_end``."""

    t0: float
    t_end: float
    segments: list
    bounces: list = field(default_factory=list)
    settled: bool = False  # stopped early: the puck came to rest on a board (bounce limit)
    _model: "FlightModel" = None
    _segs: np.ndarray | None = None  # the segments as ``flight_kernels`` rows (compiled path)

    def segment_array(self) -> np.ndarray:
        """The segments as ``flight_kernels.predict_flight`` rows (built once)."""
        if self._segs is None:
            rows = np.zeros((len(self.segments), 11))
            for row, seg in zip(rows, self.segments):
                row[:7] = seg.t0, seg.t1, *seg.s0[:5]
                if seg.kind != "flight":
                    row[7:] = flight_kernels.CONTACT, *seg.normal[:2], seg.v_t_mean
            self._segs = rows
        return self._segs

    def state_at(self, t: float) -> PuckState:
        return PuckState.from_array(self.states_at(np.array([t]))[0])

    def in_contact(self, times) -> np.ndarray:
        times = np.atleast_1d(np.asarray(times, float))
        if kernels.compiled() and times.ndim == 1:
            return flight_kernels.in_contact(self.segment_array(), np.ascontiguousarray(times))
        out = np.zeros(times.shape, bool)
        for seg in self.segments:
            if seg.kind == "contact":
                out |= (times >= seg.t0) & (times < seg.t1)
        return out

    def states_at(self, times) -> np.ndarray:
        """(N, 5) states at ``times`` (clipped to [t0, t_end])."""
        if kernels.compiled() and self.segments:
            times = np.ascontiguousarray(np.atleast_1d(np.asarray(times, float)).ravel())
            return flight_kernels.states_at(
                self.segment_array(), float(self.t0), float(self.t_end), times, self._model.vector
            )
        times = np.clip(np.atleast_1d(np.asarray(times, float)), self.t0, self.t_end)
        out = np.empty((times.size, 5))
        starts = np.array([s.t0 for s in self.segments])
        idx = np.clip(np.searchsorted(starts, times, side="right") - 1, 0, len(self.segments) - 1)
        for k in np.unique(idx):
            sel = idx == k
            seg = self.segments[k]
            dt = times[sel] - seg.t0
            if seg.kind == "flight":
                out[sel] = self._model.propagate(seg.s0, dt)
            else:  # dwell at the wall: tangential drift only, outgoing velocity
                n = seg.normal
                tang = np.array([-n[1], n[0]])
                out[sel, :2] = seg.s0[:2] + np.outer(dt, tang) * seg.v_t_mean
                out[sel, 2:] = seg.s0[2:]
        return out


# --- dynamics -----------------------------------------------------------------------------
def contact_dwell(params: dict, kind: str = "board") -> float:
    """Duration of a soft MuJoCo contact (s): half the damped period of the spring-damper
    that solref = (timeconst, dampratio) with impedance d = solimp[0] defines (k = d/(d² tc²
    ζ²), b = 2/(d tc), both multiplied by d in the constraint). ~9.3 ms board, ~15 ms paddle
    (measured in MuJoCo: 9.1 ms, 15.0 ms)."""
    c = params["contact"]
    tc, zeta, d = float(c["timeconst"]), float(c[f"{kind}_dampratio"]), float(c["solimp"][1])
    w0 = 1.0 / (math.sqrt(d) * tc * zeta)
    damp = 1.0 / tc  # = d * b / 2
    wd = math.sqrt(max(w0 * w0 - damp * damp, 1e-12))
    return math.pi / wd


def stick_fraction(params: dict, kind: str = "board") -> float:
    """κ = 1 - exp(-2τ/timeconst): the fraction of the contact slip MuJoCo's regularised
    friction removes during a contact of duration τ (see ``impact_model``); 1 is rigid."""
    return 1.0 - math.exp(-2.0 * contact_dwell(params, kind) / float(params["contact"]["timeconst"]))


def disc_wall_impulse(v, omega, n, e, mu, radius, stick=1.0):
    """Disc (I = m r²/2) hitting a *fixed* wall of outward normal ``n`` with restitution e
    and Coulomb friction μ: returns (v', ω'). The friction impulse removes the fraction
    ``stick`` (κ) of the contact point's slip if the cone allows it (κ = 1: rigid sticking),
    else slides with |J_t| = μ J_n."""
    n = np.asarray(n, float)
    t = np.array([-n[1], n[0]])  # z x n
    v = np.asarray(v, float)
    vn, vt = float(v @ n), float(v @ t)
    if vn >= 0.0:
        return v.copy(), float(omega)
    jn = -(1.0 + e) * vn  # per unit mass
    slip = vt - omega * radius  # contact-point velocity along t
    jt = -math.copysign(min(mu * jn, stick * abs(slip) / 3.0), slip) if mu > 0 else 0.0
    v_out = v + jn * n + jt * t
    return v_out, float(omega - 2.0 * jt / radius)


class FlightModel:
    """Table geometry and puck dynamics from cell.yaml parameters (``cell.params``)."""

    def __init__(self, params: dict, friction: bool = True, dwell: bool = True, soft: bool = True):
        t, p = params["table"], params["puck"]
        self.params = params
        self.g = float(t["gravity"] * math.sin(math.radians(t["tilt_deg"])))
        self.acc = np.array([0.0, -self.g])
        self.c = float(p["linear_damping"])
        self.c_w = float(p["angular_damping"])
        self.r = float(p["radius"])
        self.half_w = float(t["width"]) / 2
        self.length = float(t["length"])
        self.net_h = float(t["net_height"])
        self.net_t = float(t["net_thickness"])
        self.e = float(params["restitution"]["board"])
        self.mu = float(params["friction"]["board"]) if friction else 0.0
        self.dwell = contact_dwell(params, "board") if dwell else 0.0
        self.stick = stick_fraction(params, "board") if soft else 1.0
        self.vector = flight_kernels.model_vector(self)  # the constants for flight_kernels

    # closed-form propagation, vectorised over dt
    def propagate(self, s0, dt) -> np.ndarray:
        s0 = np.asarray(s0, float)
        dt = np.atleast_1d(np.asarray(dt, float))[:, None]
        p0, v0, a, c = s0[:2], s0[2:4], self.acc, self.c
        out = np.empty((dt.shape[0], 5))
        if c > 1e-9:
            ect = np.exp(-c * dt)
            vinf = a / c
            out[:, 2:4] = (v0 - vinf) * ect + vinf
            out[:, :2] = p0 + (v0 - vinf) * (1.0 - ect) / c + vinf * dt
        else:
            out[:, 2:4] = v0 + a * dt
            out[:, :2] = p0 + v0 * dt + 0.5 * a * dt * dt
        out[:, 4] = s0[4] * np.exp(-self.c_w * dt[:, 0])
        return out

    # obstacles as signed distances of the puck centre (> 0: free)
    def obstacle_names(self):
        return ("board_left", "board_right", "board_bottom", "board_top", "net")

    def distances(self, xy) -> np.ndarray:
        """(N, 5) signed distances of puck centres ``xy`` (N, 2) to each obstacle."""
        xy = np.atleast_2d(xy)
        x, y, r = xy[:, 0], xy[:, 1], self.r
        qx = np.abs(x) - self.net_t / 2
        qy = np.abs(y - self.net_h / 2) - self.net_h / 2
        outside = np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0))
        net = outside + np.minimum(np.maximum(qx, qy), 0.0) - r
        return np.stack([x + self.half_w - r, self.half_w - r - x, y - r, self.length - r - y, net], axis=1)

    def normal(self, k: int, xy) -> np.ndarray:
        if k == 0:
            return np.array([1.0, 0.0])
        if k == 1:
            return np.array([-1.0, 0.0])
        if k == 2:
            return np.array([0.0, 1.0])
        if k == 3:
            return np.array([0.0, -1.0])
        x, y = xy
        qx, qy = abs(x) - self.net_t / 2, abs(y - self.net_h / 2) - self.net_h / 2
        if qx > 0 and qy > 0:  # rounded corner of the net's top end
            n = np.array([math.copysign(qx, x), qy])
            return n / np.linalg.norm(n)
        if qx >= qy:
            return np.array([math.copysign(1.0, x), 0.0])
        return np.array([0.0, 1.0])


class FlightPredictor:
    """Predict puck flights and the candidate hit times for each robot.

    ``cell``: a ``volley_description.Cell`` (only ``params`` and ``kinematics()`` are used)."""

    def __init__(
        self,
        cell,
        *,
        friction: bool = True,
        dwell: bool = True,
        sample_dt: float = 0.002,
        max_bounces: int = 30,
        region_kw: dict | None = None,
    ):
        self.cell = cell
        self.model = FlightModel(cell.params, friction=friction, dwell=dwell)
        self.sample_dt = float(sample_dt)
        self.max_bounces = int(max_bounces)
        self.regions = {r: HittingRegion(cell, r, **(region_kw or {})) for r in ROBOTS}

    def predict(self, state: PuckState, horizon: float = 2.0, t0: float = 0.0) -> FlightPrediction:
        """Trajectory from ``state`` at time ``t0`` up to ``t0 + horizon``."""
        if kernels.compiled():
            return self._predict_compiled(state, horizon, t0)
        m = self.model
        s = state.as_array().astype(float)
        t, t_end = float(t0), float(t0) + float(horizon)
        segments, bounces, last = [], [], None
        settled = False
        while t < t_end:
            hit = self._first_contact(s, t_end - t, skip=last)
            if hit is None:
                segments.append(_Segment(t, t_end, s))
                break
            dt_c, k = hit
            before = m.propagate(s, dt_c)[0]
            tc = t + dt_c
            segments.append(_Segment(t, tc, s))
            n = m.normal(k, before[:2])
            v_out, w_out = disc_wall_impulse(before[2:4], before[4], n, m.e, m.mu, m.r, m.stick)
            after = np.array([*before[:2], *v_out, w_out])
            tang = np.array([-n[1], n[0]])
            bounces.append(
                Bounce(tc, m.obstacle_names()[k], tuple(n), PuckState.from_array(before), PuckState.from_array(after))
            )
            if len(bounces) >= self.max_bounces or (v_out @ n) < 0.02:
                settled = True
                segments.append(_Segment(tc, t_end, after, kind="contact", normal=n, v_t_mean=0.0))
                t_end = max(tc, t_end)
                break
            if m.dwell > 0:
                v_t_mean = 0.5 * (before[2:4] @ tang + v_out @ tang)
                t1 = min(tc + m.dwell, t_end)
                segments.append(_Segment(tc, t1, after, kind="contact", normal=n, v_t_mean=v_t_mean))
                after = after.copy()
                after[:2] += tang * v_t_mean * (t1 - tc)
                tc = t1
            s, t, last = after, tc, k
        pred = FlightPrediction(float(t0), t_end, segments, bounces, settled)
        pred._model = m
        return pred

    def _predict_compiled(self, state: PuckState, horizon: float, t0: float) -> FlightPrediction:
        """``predict`` by ``flight_kernels.predict_flight``, as the same objects."""
        m = self.model
        s0 = np.ascontiguousarray(state.as_array(), dtype=float)
        segs, bnc, settled, t_end = flight_kernels.predict_flight(
            s0, float(t0), float(horizon), m.vector, self.sample_dt, self.max_bounces
        )
        segments = [
            _Segment(r[0], r[1], r[2:7].copy())
            if r[7] == flight_kernels.FLIGHT
            else _Segment(r[0], r[1], r[2:7].copy(), "contact", r[8:10].copy(), r[10])
            for r in segs
        ]
        names = m.obstacle_names()
        bounces = [
            Bounce(b[0], names[int(b[1])], (b[2], b[3]), PuckState.from_array(b[4:9]), PuckState.from_array(b[9:14]))
            for b in bnc
        ]
        return FlightPrediction(float(t0), float(t_end), segments, bounces, bool(settled), m, segs)

    def _first_contact(self, s, horizon, skip=None):
        """(dt, obstacle index) of the first wall contact within ``horizon``, or None."""
        m, h = self.model, self.sample_dt
        n = max(2, int(math.ceil(horizon / h)) + 1)
        ts = np.linspace(0.0, horizon, n)
        d = m.distances(m.propagate(s, ts)[:, :2])
        first = {}
        for k in range(d.shape[1]):
            dk = d[:, k]
            if dk[0] < 0.0:
                # starting inside (estimate in the wall, or just after a bounce): a contact now
                # only if moving further in, else ignore until it is out
                if k != skip:
                    if m.distances(m.propagate(s, [1e-6])[:, :2])[0, k] < dk[0]:
                        return 0.0, k
                free = np.nonzero(dk >= 0.0)[0]
                if free.size == 0:
                    continue
                dk = dk.copy()
                dk[: free[0]] = 1.0
            below = np.nonzero(dk < 0.0)[0]
            if below.size:
                first[k] = int(below[0])
        if not first:
            return None
        j_min = min(first.values())
        best = None
        for k, j in first.items():
            if j != j_min:
                continue
            lo, hi = ts[j - 1], ts[j]
            while hi - lo > 1e-7:
                mid = 0.5 * (lo + hi)
                if m.distances(m.propagate(s, [mid])[:, :2])[0, k] < 0.0:
                    hi = mid
                else:
                    lo = mid
            if best is None or hi < best[0]:
                best = (hi, k)
        return best

    def hit_candidates(
        self, state_or_prediction, robot: str, horizon: float = 2.0, t0: float = 0.0, dt: float = 0.005
    ) -> list:
        """Samples (every ``dt``) of the first stretch of the flight inside ``robot``'s hitting
        region, each a ``HitCandidate``. Empty if the puck does not get there in time."""
        pred = (
            state_or_prediction
            if isinstance(state_or_prediction, FlightPrediction)
            else self.predict(state_or_prediction, horizon, t0)
        )
        times = np.arange(pred.t0, pred.t_end + 1e-12, dt)
        states = pred.states_at(times)
        inside = self.regions[robot].contains(states[:, :2]) & ~pred.in_contact(times)
        idx = np.nonzero(inside)[0]
        if idx.size == 0:
            return []
        stop = np.nonzero(~inside[idx[0] :])[0]
        last = idx[0] + (stop[0] if stop.size else inside.size - idx[0])
        return [HitCandidate(float(times[i]), PuckState.from_array(states[i])) for i in range(idx[0], last)]


# --- hitting region -----------------------------------------------------------------------
class HittingRegion:
    """Where ``robot`` can hit the puck (puck-centre positions, table frame).

    A point c is inside when it lies in the robot's half field, ``board_margin`` from the
    boards and ``net_margin`` from the net, and for some sampled paddle angle φ (``n_phi``
    angles over 2π, base frame) and either face, the paddle centre p = c - (r + h_y) n_face
    is reached by the elbow-branch IK with every joint ``joint_margin`` inside its range and
    |sin q2| ≥ ``min_sin_q2`` (away from the stretched/folded singularities)."""

    def __init__(
        self,
        cell,
        robot: str,
        *,
        board_margin: float = 0.03,
        net_margin: float = 0.05,
        joint_margin: float = 0.05,
        min_sin_q2: float = 0.2,
        n_phi: int = 24,
    ):
        if robot not in ROBOTS:
            raise ValueError(f"unknown robot {robot!r}")
        prm = cell.params
        self.robot = robot
        self.arm = cell.kinematics()
        self.base, rot = cell.base_pose(robot)
        self.base = np.asarray(self.base[:2], float)
        self.rot = np.asarray(rot)[:2, :2]  # base xy -> table xy
        self.r = float(prm["puck"]["radius"])
        self.standoff = self.r + float(prm["arm"]["paddle_half_size"][1])
        t = prm["table"]
        hw, L = t["width"] / 2, t["length"]
        inner = t["net_thickness"] / 2 + self.r + net_margin
        outer = hw - self.r - board_margin
        self.x_range = (-outer, -inner) if robot == "left" else (inner, outer)
        self.y_range = (self.r + board_margin, L - self.r - board_margin)
        rng = np.asarray(prm["arm"]["joint_range"], float)
        self.q_lo, self.q_hi = rng[:, 0] + joint_margin, rng[:, 1] - joint_margin
        self.min_sin_q2 = float(min_sin_q2)
        self.phis = np.linspace(-np.pi, np.pi, n_phi, endpoint=False)
        self.vector = flight_kernels.region_vector(self)  # the constants for flight_kernels

    def to_base(self, xy) -> np.ndarray:
        return (np.atleast_2d(xy) - self.base) @ self.rot  # R^T (p - b) row-wise

    def ik(self, task) -> tuple[np.ndarray, np.ndarray]:
        """Vectorised ``PlanarArm.inverse`` on (..., 3) task poses: (q, ok), ok False where out
        of reach, outside the joint margins or near the elbow singularity."""
        l1, l2, l3 = self.arm.l
        x, y, phi = task[..., 0], task[..., 1], task[..., 2]
        wx, wy = x - l3 * np.cos(phi), y - l3 * np.sin(phi)
        c2 = (wx * wx + wy * wy - l1 * l1 - l2 * l2) / (2 * l1 * l2)
        reach = np.abs(c2) <= 1.0
        q2 = self.arm.elbow_sign * np.arccos(np.clip(c2, -1.0, 1.0))
        q1 = np.arctan2(wy, wx) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
        q3 = phi - q1 - q2
        q3 = wrap_angle(q3)
        q = np.stack([q1, q2, q3], axis=-1)
        ok = reach & np.all((q >= self.q_lo) & (q <= self.q_hi), axis=-1) & (np.abs(np.sin(q2)) >= self.min_sin_q2)
        return q, ok

    def contains(self, xy) -> np.ndarray:
        xy = np.atleast_2d(np.asarray(xy, float))
        if kernels.compiled() and xy.ndim == 2:
            return flight_kernels.contains(np.ascontiguousarray(xy), self.vector, self.phis)
        inside = (
            (xy[:, 0] >= self.x_range[0])
            & (xy[:, 0] <= self.x_range[1])
            & (xy[:, 1] >= self.y_range[0])
            & (xy[:, 1] <= self.y_range[1])
        )
        if not inside.any():
            return inside
        b = self.to_base(xy[inside])  # (M, 2)
        face_n = np.stack([-np.sin(self.phis), np.cos(self.phis)], axis=-1)  # (P, 2), +y face
        ok_any = np.zeros(b.shape[0], bool)
        for side in (1.0, -1.0):
            p = b[:, None, :] - self.standoff * side * face_n[None, :, :]  # (M, P, 2)
            task = np.concatenate([p, np.broadcast_to(self.phis[None, :, None], p.shape[:2] + (1,))], axis=-1)
            ok_any |= self.ik(task)[1].any(axis=1)
        out = inside.copy()
        out[inside] = ok_any
        return out

    def hit_pose(self, xy, phi: float, side: float = 1.0):
        """Base-frame paddle task pose (x, y, φ) that touches a puck at table point ``xy`` with
        face ``side`` (+1: the link's +y face) at paddle angle φ, and whether IK accepts it."""
        b = self.to_base(xy)[0]
        n = side * np.array([-np.sin(phi), np.cos(phi)])
        task = np.array([*(b - self.standoff * n), phi])
        return task, bool(self.ik(task[None, :])[1][0])

"""Hit-state strategy (paper Sec. V-A/V-B, eq. 40; pure numpy).

Given the predicted flight of the incoming puck, choose the hit time t_h (t_{n_d} of eq. 40)
and the return parabola (v'_x, v'_y, ω'), and from them, with the inverse impact model, the
paddle's hit state x_h = (x_h, y_h, φ_h), ẋ_h = (v_xh, v_yh, ω_h) in the robot's base frame:

    minimise   ẋ_{h,opp}^T R ẋ_{h,opp}  -  K ω_max,opp                           (eq. 40)
    over       t_h ∈ candidate hit times, return parabola ∈ family
    subject to the return clears the net and the top board and lands in the opponent's
               field; the paddle pose is reachable (joint range, away from the elbow
               singularity); |v_paddle| ≤ max_paddle_speed; t_h - now ≥ min_lead (the time
               left, Δt_comp ≥ 0 and the swing from rest).

Modes (``weights_for_mode``): cooperative R > 0, K > 0 (gentle balls at a well-conditioned
hit point of the partner); competitive R < 0, K < 0 (the opposite); human K = 0 (R > 0: a
returnable ball).

What the terms are here (the paper leaves the details open):

* Return family: the return is fixed by the point where it reaches the bottom board
  (centre at y = r) in the opponent's field and the flight time T to it (the paper: "a
  single waypoint with the corresponding velocity"); v' follows in closed form from the
  damped flight p(T) = p_h + (v' - a/c)(1 - e^{-cT})/c + (a/c) T. A grid of landing points
  × flight times × candidate t_h is evaluated at once (vectorised).
* ω_max,opp: manipulability √det(J Jᵀ) = l1 l2 |sin q2| of the opponent arm (3×3 task
  Jacobian of (x, y, φ)), maximised over its paddle angles and faces, at the best point of the
  return inside the opponent's hitting region. A lookup map over its half field (2 cm cells,
  built once) makes this O(1) per sample; normalised by l1 l2 to [0, 1].
* ẋ_{h,opp}: the contact-point velocity the opponent's paddle needs to send the ball back on
  the mirror image of this return (inverse impact with the spin-free choice β = 0), and the
  spin it receives: (u_x, u_y, ω_in).
* φ_h minimises (ω' - ω_d)² (Sec. V-A), closed form in ``impact_model.solve_hit``; ω_d = 0
  cooperative/human, ω_d = omega_max competitive.
* Additions, documented as such: ``database_weight`` × the smallest eq. 41 distance of the
  hit state to a stored motion's hit state, with hit positions at most
  ``max_database_distance`` from a stored one (a request Algorithm 1 can certify: large
  deformations of these fast motions break the torque limits), ``max_wrist_distance`` (the
  wrist, the joint-3 axis, at most that far from the base while some admissible hit keeps it:
  near the stretched arm joint 1 carries the most inertia and the swings there need the most
  torque), and ``own_speed_weight`` × |v_paddle|² as a tie-break.

Contact centring (``contact_shift``, an addition): the soft paddle contact lasts ~15 ms from
the touch at t_c, and the planned motion brakes right after its hit time (phase 2 of the
stored motions), so a request for ẋ_h at t_c leaves the paddle slower for most of the contact
(measured in closed loop: the return 15-35 % short). The request is therefore for the
middle of the contact, t_h = t_c + τ/2, at the contact pose advanced by ẋ_h τ/2
(``HitPlan.request_t_hit`` / ``request_x``); ``t_hit``/``x_base`` stay the contact's.

The hysteresis that keeps the request stable while frames arrive (``RequestFilter``) lives
here too: once a hit is requested, t_h is kept and only the state at that t_h is re-planned;
a new request is issued when it moves by more than the tolerances, never in the last
``freeze_lead`` before the hit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np

from volley_common.feasibility import StopKind
from volley_description.kinematics import wrap_angle

from volley_perception.flight_predictor import (
    FlightPrediction,
    FlightPredictor,
    HittingRegion,
    PuckState,
    contact_dwell,
)
from volley_planner.bounds.arm_dynamics import ArmDynamics
from volley_planner.strategy.impact_model import ImpactParams

ROBOTS = ("left", "right")
MODES = ("cooperative", "competitive", "human")


def other(robot: str) -> str:
    return "right" if robot == "left" else "left"


@dataclass(frozen=True)
class StrategyWeights:
    """R (diagonal, on (u_x, u_y, ω) of the opponent's hit) and K of eq. 40."""

    R: tuple = (1.0, 1.0, 0.001)
    K: float = 1.0


def weights_for_mode(mode: str) -> StrategyWeights:
    if mode == "cooperative":
        return StrategyWeights((1.0, 1.0, 0.001), 1.0)
    if mode == "competitive":
        return StrategyWeights((-1.0, -1.0, -0.001), -1.0)
    if mode == "human":
        return StrategyWeights((1.0, 1.0, 0.001), 0.0)
    raise ValueError(f"unknown strategy mode {mode!r}; expected one of {', '.join(MODES)}")


@dataclass(frozen=True)
class StrategyConfig:
    mode: str = "cooperative"
    weights: StrategyWeights | None = None  # None: weights_for_mode(mode)
    omega_max: float = 15.0  # rad/s: ω_d of the competitive mode
    hit_time_step: float = 0.02  # s between evaluated hit times (fresh plans)
    min_lead: float = 0.3  # s: t_h - now at least (swing + Δt_comp)
    max_lead: float = 1.5  # s: do not plan hits further ahead
    landing_fraction: tuple = (0.25, 0.75)  # landing x in the opponent half, net → board
    n_landing: int = 4
    flight_time: tuple = (0.6, 1.2)  # s from the hit to the bottom board
    n_flight: int = 5
    apex_band: tuple | None = None  # (y_min, y_max) of the apex; None: net/top board only
    net_clearance: float = 0.03  # m above the net (puck edge)
    top_clearance: float = 0.05  # m below the top board (puck edge)
    max_paddle_speed: float = 2.5  # m/s of the contact point
    require_opponent_reach: bool | None = None  # None: when K > 0 (cooperative)
    database_weight: float = 1.0
    max_database_distance: float = 0.2  # m: hit position at most this far from a stored one
    max_wrist_distance: float = 0.0  # m from the base to the wrist (joint 3) while some
    # admissible hit keeps it; 0: off
    own_speed_weight: float = 0.01
    opponent_samples: int = 16
    arm_inertia: bool = True  # the paddle yields: task-space inertia (see plan)
    contact_shift: float | None = None  # s; None: half the soft paddle contact (centring)
    avoid_position: float = 0.03  # m: around a hit the planner could not certify ...
    avoid_velocity: float = 0.3  # m/s: ... no new request (plan(avoid=...))
    puck_clearance: float = 0.0  # m between the return's centre and another puck's
    # predicted centre (HitStrategy.traffic); 0: off
    clearance_samples: int = 24  # samples of the return flight for that check
    hit_spacing: float = 0.0  # s from the robot's planned hits of other pucks
    # (HitStrategy.other_hits, juggling; else as far
    # from them as the flight allows); 0: off
    opponent_spacing: float = 0.0  # s between the return's arrival at the opponent
    # and the other pucks' time in its hitting
    # region (HitStrategy.traffic, juggling); 0: off

    def resolved_weights(self) -> StrategyWeights:
        return self.weights if self.weights is not None else weights_for_mode(self.mode)


@dataclass(frozen=True)
class HitPlan:
    """The chosen hit. Table frame unless named ``*_base``."""

    robot: str
    t_hit: float
    puck_in: PuckState  # predicted puck state at t_h (before the hit)
    v_out: np.ndarray  # outgoing puck velocity (2,)
    omega_out: float
    x_base: np.ndarray  # paddle (x, y, φ) in <robot>_base
    xd_base: np.ndarray  # paddle (ẋ, ẏ, ω)
    q: np.ndarray  # joint angles at the hit (elbow-branch IK)
    landing: np.ndarray  # where the return reaches the bottom board (table)
    flight_time: float  # hit → landing (s)
    apex: float  # apex height y of the return
    opponent_manipulability: float
    opponent_velocity: np.ndarray  # (u_x, u_y, ω_in) of eq. 40
    cost: float
    cost_terms: dict = field(default_factory=dict)
    shift: float = 0.0  # s: the request is for t_hit + shift (contact centring)
    t_partner: float = math.nan  # when the partner would best hit the return (its best
    # manipulability along the flight; opponent_spacing)

    @property
    def request_t_hit(self) -> float:
        """Hit time to request from the planner: the middle of the soft contact."""
        return self.t_hit + self.shift

    @property
    def request_x(self) -> np.ndarray:
        """Paddle pose to request: the contact pose advanced along ẋ_h by ``shift``."""
        return self.x_base + self.xd_base * self.shift

    def return_state(self) -> PuckState:
        return PuckState(
            self.puck_in.x, self.puck_in.y, float(self.v_out[0]), float(self.v_out[1]), float(self.omega_out)
        )


@dataclass(frozen=True)
class StrategyResult:
    plan: HitPlan | None
    reason: str = ""  # why there is no plan
    evaluated: int = 0  # (t_h, return) combinations evaluated
    admissible: int = 0  # of which met every constraint


# --------------------------------------------------------------------------- helpers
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
        i = np.floor((xy[..., 0] - self.x0) / self.cell).astype(int)
        j = np.floor((xy[..., 1] - self.y0) / self.cell).astype(int)
        ok = (i >= 0) & (i < self.values.shape[0]) & (j >= 0) & (j < self.values.shape[1])
        out = np.zeros(xy.shape[:-1])
        out[ok] = self.values[i[ok], j[ok]]
        return out


# --------------------------------------------------------------------------- the strategy
class PuckTraffic:
    """The predicted flights of the other pucks on the table (juggling), for keeping a return
    clear of them.

    Each source (a hit_strategy's ``puck_prediction``: the incoming flight up to its hit, then
    the return it planned) gives sampled centres ``xy`` at increasing times ``t``, stamped with
    the time it was predicted. ``positions(times)`` interpolates, for each time, the newest
    prediction (by stamp) of each puck that covers it; times no prediction covers are NaN.
    A newer prediction of a puck replaces the older ones from its own start on: a prediction
    that ended with a hit that did not happen (a fault) is not followed past a newer one."""

    def __init__(self):
        self._paths: dict[str, dict[str, tuple[float, np.ndarray, np.ndarray]]] = {}

    def update(self, puck: str, source: str, stamp: float, t, xy) -> None:
        t, xy = np.asarray(t, float), np.asarray(xy, float)
        if t.ndim != 1 or xy.shape != (t.size, 2):
            raise ValueError(f"need times (N,) and centres (N, 2), got {t.shape} and {xy.shape}")
        if t.size and np.all(np.diff(t) >= 0):  # repeated stamps: the first sample of each
            keep = np.r_[True, np.diff(t) > 0]
            t, xy = t[keep], xy[keep]
        if t.size < 2 or np.any(np.diff(t) <= 0) or not (np.all(np.isfinite(t)) and np.all(np.isfinite(xy))):
            raise ValueError("need at least two finite samples at increasing times")
        self._paths.setdefault(puck, {})[source] = (float(stamp), t, xy)

    def forget_before(self, t: float) -> None:
        """Drop predictions that ended before ``t``."""
        for paths in self._paths.values():
            for src in [k for k, (_, ts, _) in paths.items() if ts[-1] < t]:
                del paths[src]

    def positions(self, times) -> np.ndarray:
        """``(P, N, 2)`` predicted centres of the P pucks at ``times`` (N,); NaN where unknown."""
        times = np.asarray(times, float).ravel()
        out = np.full((len(self._paths), times.size, 2), np.nan)
        for i, paths in enumerate(self._paths.values()):
            cut = np.inf  # newer predictions own the times from their start on
            for _, ts, xy in sorted(paths.values(), key=lambda v: -v[0]):
                m = (times >= ts[0]) & (times <= min(ts[-1], cut)) & np.isnan(out[i, :, 0])
                if m.any():
                    out[i, m, 0] = np.interp(times[m], ts, xy[:, 0])
                    out[i, m, 1] = np.interp(times[m], ts, xy[:, 1])
                cut = min(cut, ts[0])
        return out


class HitStrategy:
    """Eq. 40 for one robot of the cell. ``database_hits``: optional (x_h, ẋ_h) pairs (base
    frame) of the stored motions for the eq. 41 proximity term; ``predictor``: share one
    FlightPredictor (its hitting regions are reused)."""

    def __init__(
        self,
        cell,
        robot: str,
        config: StrategyConfig = StrategyConfig(),
        predictor: FlightPredictor | None = None,
        database_hits=None,
        selection_weights=(1.0, 10.0),
    ):
        if robot not in ROBOTS:
            raise ValueError(f"unknown robot {robot!r}")
        weights_for_mode(config.mode)  # validates the mode
        self.cell, self.robot, self.config = cell, robot, config
        self.predictor = predictor or FlightPredictor(cell)
        prm = cell.params
        t = prm["table"]
        self.g = float(t["gravity"] * math.sin(math.radians(t["tilt_deg"])))
        self.c = float(prm["puck"]["linear_damping"])
        self.c_w = float(prm["puck"]["angular_damping"])
        self.r = float(prm["puck"]["radius"])
        self.half_w, self.length = float(t["width"]) / 2, float(t["length"])
        self.net_h, self.net_t = float(t["net_height"]), float(t["net_thickness"])
        self.impact = ImpactParams.from_cell(prm, "paddle")
        self.dynamics = ArmDynamics.from_cell(cell)
        self.shift = contact_dwell(prm, "paddle") / 2 if config.contact_shift is None else float(config.contact_shift)
        self.puck_mass = float(prm["puck"]["mass"])
        self._link_lengths = np.asarray(prm["arm"]["link_lengths"], float)
        self.region = self.predictor.regions[robot]
        self.opp_region = self.predictor.regions[other(robot)]
        self.opp_map = ManipulabilityMap(self.opp_region, 2 * self.half_w, self.length)
        self.own_map = ManipulabilityMap(self.region, 2 * self.half_w, self.length)
        pos, rot = cell.base_pose(robot)
        self.base = np.asarray(pos, float)[:2]
        self.R = np.asarray(rot)[:2, :2]
        self.zz = math.copysign(1.0, float(np.asarray(rot)[2, 2]))
        self.side = self.zz  # the link's +y face, in the table frame
        self.db = None
        if database_hits is not None and len(database_hits):
            xs = np.array([np.asarray(h[0], float) for h in database_hits])
            xds = np.array([np.asarray(h[1], float) for h in database_hits])
            self.db = (xs, xds)
        self.k_c1, self.k_c2 = selection_weights
        self._sign = -1.0 if robot == "left" else 1.0  # own half: x < 0 for left
        self.traffic: PuckTraffic | None = None  # other pucks (config.puck_clearance)
        self.last_clearance: float | None = None  # closest approach of the last plan, m
        self.other_hits: list[float] = []  # t_h of this robot's plans for other pucks

    # ---- the optimisation ---------------------------------------------------------------
    def plan(
        self,
        prediction: FlightPrediction,
        now: float,
        keep: HitPlan | None = None,
        t_window: float = 0.0,
        min_lead: float | None = None,
        avoid: Sequence[HitPlan] = (),
    ) -> StrategyResult:
        """Best hit for ``prediction`` (table frame, same clock as ``now``). ``keep``: a
        committed plan -- only hit times within ``t_window`` of its t_h and its return (landing
        point, flight time) are considered, so an update refines the state, it does not jump
        (hysteresis); ``min_lead`` then replaces the config's (the swing is under way).
        ``avoid``: hits the planner could not certify for this flight (``RequestFilter``): hit
        states within ``avoid_position`` and ``avoid_velocity`` of one of them are not
        admissible, and each one halves ``max_database_distance`` and doubles
        ``database_weight`` (the stored motions' torques break the limits when deformed far)."""
        cfg = self.config
        if avoid:
            cfg = replace(
                cfg,
                max_database_distance=cfg.max_database_distance * 0.5 ** len(avoid),
                database_weight=cfg.database_weight * 2.0 ** len(avoid),
            )
        fixed_t_hit = None if keep is None else keep.t_hit
        lead = cfg.min_lead if min_lead is None else min_lead
        # candidate hit times: the first stretch of the flight inside the region (own map,
        # then exact IK on the chosen paddle pose below), within the lead window
        lo, hi_t = max(prediction.t0, now + lead), min(prediction.t_end, now + cfg.max_lead)
        if fixed_t_hit is not None:
            lo, hi_t = max(lo, fixed_t_hit - t_window), min(hi_t, fixed_t_hit + t_window)
        ts = np.arange(lo, hi_t + 1e-9, 0.005) if hi_t >= lo else np.empty(0)
        if ts.size == 0:
            if fixed_t_hit is not None:
                return StrategyResult(None, f"t_h = {fixed_t_hit:.3f} s is out of the lead window")
            return StrategyResult(None, f"no hit time with {lead:.2f} s <= t_h - now <= {cfg.max_lead:.2f} s")
        states = prediction.states_at(ts)
        inside = (self.own_map(states[:, :2]) > 0) & ~prediction.in_contact(ts)  # cheap pre-filter
        if inside.any():  # exact at the edges
            inside[inside] = self.region.contains(states[inside, :2])
        idx = np.nonzero(inside)[0]
        if idx.size == 0:
            if fixed_t_hit is not None:
                return StrategyResult(
                    None, f"the puck no longer passes the hitting region at t_h = {fixed_t_hit:.3f} s"
                )
            return StrategyResult(None, "the predicted flight does not enter the hitting region in the lead window")
        stop = np.nonzero(~inside[idx[0] :])[0]
        idx = np.arange(idx[0], idx[0] + (stop[0] if stop.size else inside.size - idx[0]))
        if fixed_t_hit is None:
            idx = idx[:: max(1, int(round(cfg.hit_time_step / 0.005)))]
        S = states[idx]
        th = ts[idx]

        # return family: landing x × flight time
        inner = self.net_t / 2 + self.r
        outer = self.half_w - self.r
        if keep is None:
            fr = np.linspace(*cfg.landing_fraction, cfg.n_landing)
            land_x = -self._sign * (inner + fr * (outer - inner))
            T = np.linspace(*cfg.flight_time, cfg.n_flight)
        else:
            land_x, T = np.array([keep.landing[0]]), np.array([keep.flight_time])
        H, Lx, Nt = len(th), len(land_x), len(T)
        hi, li, ti = (a.ravel() for a in np.meshgrid(np.arange(H), np.arange(Lx), np.arange(Nt), indexing="ij"))
        p0 = S[hi, :2]
        p1 = np.column_stack([land_x[li], np.full(hi.size, self.r)])
        Tf = T[ti]
        v_out = release_velocities(p0, p1, Tf, self.g, self.c)
        n_eval = hi.size
        ok = np.ones(n_eval, bool)

        # net: crossing x = 0 (x(t) = x0 + vx (1 - e^{-ct})/c) above net + clearance
        with np.errstate(divide="ignore", invalid="ignore"):
            frac = -p0[:, 0] / v_out[:, 0]  # (1 - e^{-ct})/c at the crossing
            tc = np.where(self.c > 1e-9, -np.log1p(-self.c * frac) / self.c, frac)
        ok &= np.isfinite(tc) & (tc > 0) & (tc < Tf)
        yc, _ = damped_flight(p0, v_out, np.where(ok, tc, 0.0), self.g, self.c)
        ok &= yc[:, 1] - self.r >= self.net_h + cfg.net_clearance
        # apex: vy = 0 at e^{-ct} = (g/c) / (g/c + vy0)
        vy0 = v_out[:, 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            if self.c > 1e-9:
                ta = np.log1p(self.c * np.maximum(vy0, 0.0) / self.g) / self.c
            else:
                ta = np.maximum(vy0, 0.0) / self.g
        ya, _ = damped_flight(p0, v_out, ta, self.g, self.c)
        apex = np.where(vy0 > 0, ya[:, 1], p0[:, 1])
        ok &= apex + self.r <= self.length - cfg.top_clearance
        if cfg.apex_band is not None:
            ok &= (apex >= cfg.apex_band[0]) & (apex <= cfg.apex_band[1])

        # own hit: inverse impact, φ_h minimising (ω' - ω_d)², reach and paddle speed
        omega_d = cfg.omega_max if cfg.mode == "competitive" else 0.0
        n, w_out, _ = hit_normal_batch(S[hi, 2:4], S[hi, 4], v_out, self.impact, omega_d)
        ok &= np.all(np.isfinite(n), axis=1)
        phi = np.arctan2(n[:, 1], n[:, 0]) - self.side * math.pi / 2
        axis = np.stack([np.cos(phi), np.sin(phi)], axis=1)
        centre = p0 - (self.r + self.impact.half_thickness) * n
        # to the base frame (impact_model.task_from_paddle, vectorised)
        xb = (centre - self.base) @ self.R
        ab = axis @ self.R
        x_base = np.column_stack([xb, np.arctan2(ab[:, 1], ab[:, 0])])
        q, reach = self.region.ik(x_base)
        ok &= reach
        if not ok.any():
            return StrategyResult(None, "no reachable paddle pose for any return", n_eval, 0)
        # The paddle is not immovable: during the ~15 ms contact the CT+PD loop (bandwidth
        # ~sqrt(k_p) = 37 rad/s) hardly reacts, so the puck meets the arm's task-space
        # inertia along the normal, m_eff = 1 / (n^T J_v M^-1 J_v^T n). The impulse per unit
        # puck mass shrinks by mu = m_eff / (m_eff + m_puck); the paddle velocity that still
        # gives the desired v' follows from the same solve with (1 + e) mu in place of 1 + e.
        mu = np.ones(n_eval)
        if cfg.arm_inertia:
            sel = np.nonzero(ok)[0]
            mu[sel] = self._mass_ratio(q[sel], n[sel] @ self.R)
        u = paddle_velocity_batch(S[hi, 2:4], S[hi, 4], v_out, n, self.impact, mass_ratio=mu)
        speed = np.linalg.norm(u, axis=1)
        ok &= speed <= cfg.max_paddle_speed
        if not ok.any():
            return StrategyResult(None, "no return over the net within the paddle speed limit", n_eval, 0)
        xd_base = np.column_stack([u @ self.R, np.zeros(n_eval)])

        # opponent: best manipulability along the return inside its region, and its hit speed
        sel = np.nonzero(ok)[0]
        K = cfg.opponent_samples
        frac_t = np.linspace(0.0, 1.0, K + 2)[1:-1]
        tt = tc[sel, None] + frac_t[None, :] * (Tf[sel] - tc[sel])[:, None]  # (M, K)
        pos, vel = damped_flight(p0[sel, None, :], v_out[sel, None, :], tt, self.g, self.c)
        mani = self.opp_map(pos)  # (M, K)
        k_best = np.argmax(mani, axis=1)
        m_best = mani[np.arange(sel.size), k_best]
        v_opp_in = vel[np.arange(sel.size), k_best]
        w_opp_in = w_out[sel] * np.exp(-self.c_w * tt[np.arange(sel.size), k_best])
        mirror = v_out[sel] * np.array([-1.0, 1.0])
        _, u_opp, _, _ = solve_hit_batch(v_opp_in, w_opp_in, mirror, self.impact, 0.0)
        xdot_opp = np.column_stack([u_opp, w_opp_in])
        W = cfg.resolved_weights()
        Rw = np.asarray(W.R, float)
        term_R = np.sum(Rw * xdot_opp**2, axis=1)
        term_K = -W.K * m_best
        require = cfg.require_opponent_reach if cfg.require_opponent_reach is not None else W.K > 0
        adm = np.isfinite(term_R)
        if require:
            adm &= m_best > 0
        term_db = np.zeros(sel.size)
        if self.db is not None and cfg.database_weight:
            dx = x_base[sel, None, :] - self.db[0][None]
            dx[..., 2] = wrap_angle(dx[..., 2])
            dxd = xd_base[sel, None, :] - self.db[1][None]
            term_db = cfg.database_weight * np.min(self.k_c1 * np.sum(dxd**2, -1) + self.k_c2 * np.sum(dx**2, -1), 1)
            if cfg.max_database_distance > 0:
                adm &= np.min(np.linalg.norm(dx[..., :2], axis=-1), axis=1) <= cfg.max_database_distance
        if cfg.max_wrist_distance > 0:
            # Soft, like the spacings below: the stretched arm certifies worst. Of 2704 requests
            # of five recorded juggle runs planned from rest (>= 0.5 s ahead, 23 motions), all
            # 82 that no motion certified had the wrist >= 1.162 m from the base (l1 + l2 =
            # 1.3 m), against 145 of the 2622 certified ones (the outermost stored hit: 1.122 m)
            l3 = self._link_lengths[2]
            wrist = x_base[sel, :2] - l3 * np.column_stack([np.cos(x_base[sel, 2]), np.sin(x_base[sel, 2])])
            inner = np.linalg.norm(wrist, axis=1) <= cfg.max_wrist_distance
            if np.any(adm & inner):
                adm &= inner
        for p in avoid:
            adm &= ~(
                (np.linalg.norm(x_base[sel, :2] - p.x_base[:2], axis=1) < cfg.avoid_position)
                & (np.linalg.norm(xd_base[sel, :2] - p.xd_base[:2], axis=1) < cfg.avoid_velocity)
            )
        clearance = self._clearance(th[hi[sel]], p0[sel], v_out[sel], Tf[sel])
        if cfg.puck_clearance > 0 and np.any(adm & (clearance >= cfg.puck_clearance)):
            # keep clear of the other pucks if any admissible return can; otherwise the
            # closest approach is not a criterion (no hit at all loses the puck for sure)
            adm &= clearance >= cfg.puck_clearance
        if cfg.hit_spacing > 0 and self.other_hits:
            # one arm, two pucks: a swing from rest needs the return of the hit before it
            # done (OnlinePlanner's min_swing_from_rest after the stored motion's t_final);
            # a hit closer to another one re-deforms a returning arm, which rarely certifies.
            # While no admissible hit keeps it, the hits as far as can be from the others: each
            # step further out is time for the return and the swing (a 30 s juggle test: a
            # hit 0.62 s after the other puck's, re-deforming the returning arm, needed 61 Nm).
            gap = np.min(np.abs(th[hi[sel]][:, None] - np.asarray(self.other_hits, float)[None, :]), axis=1)
            if np.any(adm & (gap >= cfg.hit_spacing)):
                adm &= gap >= cfg.hit_spacing
            elif np.any(adm):
                adm &= gap >= np.max(gap[adm])
        t_opp = th[hi[sel]] + tt[np.arange(sel.size), k_best]
        if cfg.opponent_spacing > 0:
            # the partner robot meets one puck at a time: its hit of this return (at the best
            # manipulability point, t_opp) should come apart from the other pucks' visits to
            # its region, or the two arrive together and one is lost. Without this the phase
            # between two juggled pucks drifts: a hit squeezed next to the other puck's (hit
            # spacing not kept) sends both to the partner 0.5 s apart. Soft, like the above.
            gap = self._opponent_gap(t_opp, now)
            if np.any(adm & (gap >= cfg.opponent_spacing)):
                adm &= gap >= cfg.opponent_spacing
        term_own = cfg.own_speed_weight * speed[sel] ** 2
        cost = np.where(adm, term_R + term_K + term_db + term_own, np.inf)
        if not np.isfinite(cost).any():
            return StrategyResult(
                None, "no admissible return (partner reach, distance to the stored motions)", n_eval, 0
            )
        b = int(np.argmin(cost))
        j = sel[b]
        self.last_clearance = float(clearance[b])
        plan = HitPlan(
            robot=self.robot,
            t_hit=float(th[hi[j]]),
            puck_in=PuckState.from_array(S[hi[j]]),
            v_out=v_out[j].copy(),
            omega_out=float(w_out[j]),
            x_base=x_base[j].copy(),
            xd_base=xd_base[j].copy(),
            q=q[j].copy(),
            landing=p1[j].copy(),
            flight_time=float(Tf[j]),
            apex=float(apex[j]),
            opponent_manipulability=float(m_best[b]),
            opponent_velocity=xdot_opp[b].copy(),
            cost=float(cost[b]),
            cost_terms={
                "R": float(term_R[b]),
                "K": float(term_K[b]),
                "database": float(term_db[b]),
                "own_speed": float(term_own[b]),
            },
            shift=self.shift,
            t_partner=float(t_opp[b]),
        )
        return StrategyResult(plan, "", n_eval, int(np.isfinite(cost).sum()))

    def _opponent_gap(self, t_opp, now: float, dt: float = 0.02) -> np.ndarray:
        """For each time ``t_opp`` (the partner's hit of a return): the smallest ``|t_opp - t|``
        over the times ``t`` (every ``dt`` from ``now``) at which another puck is predicted inside
        the partner's hitting region (``traffic``); inf where nothing is known."""
        t_opp = np.asarray(t_opp, float)
        if self.traffic is None or t_opp.size == 0:
            return np.full(t_opp.shape, np.inf)
        grid = np.arange(now, float(t_opp.max()) + self.config.opponent_spacing + dt, dt)
        pos = self.traffic.positions(grid)  # (P, N, 2)
        if pos.shape[0] == 0:
            return np.full(t_opp.shape, np.inf)
        known = ~np.isnan(pos[..., 0])
        inside = np.zeros(known.shape, bool)
        inside[known] = self.opp_map(pos[known]) > 0
        busy = grid[inside.any(axis=0)]
        if busy.size == 0:
            return np.full(t_opp.shape, np.inf)
        return np.min(np.abs(t_opp[:, None] - busy[None, :]), axis=1)

    def _clearance(self, t_hit, p0, v_out, flight_time) -> np.ndarray:
        """Closest approach (m, centre to centre) of each return (released at ``p0`` with
        ``v_out`` at ``t_hit``, sampled over its ``flight_time``) to the other pucks' predicted
        flights (``traffic``); inf where nothing is known."""
        n = len(t_hit)
        if self.traffic is None or self.config.puck_clearance <= 0 or n == 0:
            return np.full(n, np.inf)
        frac = np.linspace(0.0, 1.0, self.config.clearance_samples + 1)[1:]
        tt = frac[None, :] * np.asarray(flight_time)[:, None]  # (M, K)
        pos, _ = damped_flight(p0[:, None, :], v_out[:, None, :], tt, self.g, self.c)
        others = self.traffic.positions(np.asarray(t_hit)[:, None] + tt)  # (P, M*K, 2)
        if others.shape[0] == 0:
            return np.full(n, np.inf)
        d = np.linalg.norm(others.reshape(others.shape[0], n, -1, 2) - pos[None], axis=-1)
        return np.min(np.where(np.isnan(d), np.inf, d), axis=(0, 2))

    def _mass_ratio(self, q, n_base) -> np.ndarray:
        """μ = m_eff / (m_eff + m_puck) per row of joint angles ``q`` (M, 3) and base-frame face
        normals ``n_base`` (M, 2), with the closed-form M(q) of ``arm_dynamics``."""
        M = self.dynamics.mass_matrix(q)
        l = self._link_lengths
        th = np.cumsum(q, axis=1)
        d = np.stack([-np.sin(th), np.cos(th)], axis=1) * l  # (M, 2, 3): l_i (-sin, cos)θ_i
        Jv = np.flip(np.cumsum(np.flip(d, axis=2), axis=2), axis=2)  # column j: sum over i >= j
        a = np.einsum("mi,mij->mj", n_base, Jv)  # n^T J_v   (M, 3)
        inv_m = np.einsum("mj,mj->m", a, np.linalg.solve(M, a[..., None])[..., 0])
        m_eff = 1.0 / inv_m
        return m_eff / (m_eff + self.puck_mass)

    def puck_position_at_hit(self, x_base) -> np.ndarray:
        """Table-frame puck centre touching the paddle face at base-frame pose ``x_base``."""
        x_base = np.asarray(x_base, float)
        c = self.base + self.R @ x_base[:2]
        a = self.R @ np.array([math.cos(x_base[2]), math.sin(x_base[2])])
        phi = math.atan2(a[1], a[0])
        n = self.side * np.array([-math.sin(phi), math.cos(phi)])
        return c + (self.r + self.impact.half_thickness) * n


# --------------------------------------------------------------------------- hysteresis
@dataclass(frozen=True)
class FilterConfig:
    position_tolerance: float = 0.005  # m: re-issue when the hit pose moves more
    angle_tolerance: float = 0.03  # rad
    velocity_tolerance: float = 0.05  # m/s (and rad/s)
    t_window: float = 0.01  # s: t_h may move by this much on an update
    freeze_lead: float = 0.08  # s: no updates closer than this to t_h
    min_interval: float = 0.04  # s between two requests
    release_after: float = 0.15  # s after t_h: the hit is over, plan anew
    evaluate_period: float = 0.02  # s: evaluate (plan or re-plan) at most this often (an
    # update cannot go out faster than min_interval anyway)


@dataclass
class FilterDecision:
    publish: bool
    plan: HitPlan | None
    why: str


#: the planner's stops (feasibility verdict 'stop', its ``stop_kind``) after which the committed
#: hit may be left unserved: 'infeasible' (no motion certified), 'compute_budget' (the budget ran
#: out before one was: the planner does not retry by itself, and the filter sends an update only
#: when the prediction moves, which may be too late for any motion), 'late' (certified, but its
#: start had passed). Not
#: these: 'ignored' and 'queued' (the active or a pending plan serves the request), 'stale' (the
#: hit is nearer than the compute budget; the freeze lead keeps the strategy from sending those).
REPLAN_STOP_KINDS = (StopKind.INFEASIBLE, StopKind.COMPUTE_BUDGET, StopKind.LATE)


class RequestFilter:
    """Hysteresis between strategy and planner: no replanning storm (issue #5).

    ``step(now, prediction)`` returns whether to (re)issue the request. The first plan is
    issued at once; afterwards t_h stays within ``t_window`` of the committed one and a new
    request goes out only when the hit state moved by more than the tolerances, at most every
    ``min_interval``, and never after ``t_h - freeze_lead``; the strategy runs at most every
    ``evaluate_period``. If the puck no longer passes the
    committed hit time, the filter drops the commitment and plans afresh."""

    def __init__(self, strategy: HitStrategy, config: FilterConfig = FilterConfig()):
        self.strategy, self.config = strategy, config
        self.committed: HitPlan | None = None
        self.last_publish = -math.inf
        self.counters = {
            "issued": 0,
            "updated": 0,
            "suppressed": 0,
            "frozen": 0,
            "dropped": 0,
            "no_plan": 0,
            "skipped": 0,
            "refused": 0,
        }
        self.last_evaluation = -math.inf
        self.last_reason = ""
        self.prediction: FlightPrediction | None = None
        self.refused: list[HitPlan] = []  # hits of this flight the planner could not certify
        self.commitment_t_hits: list[float] = []  # request t_h of the committed hit: first + updates
        self.served = False  # the planner executed one of those requests

    def reset(self) -> None:
        self.committed = None
        self.last_evaluation = -math.inf
        self.refused = []

    def planner_executed(self, t_hit: float) -> bool:
        """The planner executed the request for hit time ``t_hit`` (verdict 'execute'). Returns
        whether it is a request of the committed hit (its first or an update): the hit is then
        served, and a later stop for time of an update leaves it so (:meth:`planner_stopped`)."""
        if not any(abs(t_hit - o) < 1e-6 for o in self.commitment_t_hits):
            return False
        self.served = True
        return True

    def planner_stopped(self, t_hit: float, kind: str = StopKind.INFEASIBLE) -> bool:
        """The planner did not execute the request for hit time ``t_hit`` (feasibility verdict
        'stop' of kind ``kind``). If that is the committed request and the stop leaves the hit
        unserved, the hit is dropped and avoided from now on for this flight, so the next
        evaluation chooses another hit time or return instead of re-issuing nearly the same
        state. A stop leaves the hit unserved if its kind is one of :data:`REPLAN_STOP_KINDS`,
        except a stop for time ('compute_budget', 'late') of an update while the plan of an
        earlier request of the hit runs (:meth:`planner_executed`): that plan still serves it;
        a hit state that cannot be certified ('infeasible') is avoided all the same. Returns
        whether the hit was dropped."""
        if kind not in REPLAN_STOP_KINDS or (self.served and kind != StopKind.INFEASIBLE):
            return False
        c = self.committed
        if c is None or abs(c.request_t_hit - t_hit) > 1e-6:
            return False
        self.refused.append(c)
        self.committed = None
        self.last_evaluation = -math.inf  # choose anew at the next frame
        self.counters["refused"] += 1
        return True

    def step(self, now: float, puck: PuckState) -> FilterDecision:
        """One estimate of the puck (table frame, at time ``now``): predict its flight (up to
        the committed t_h only, when there is one) and decide. ``self.prediction`` keeps the
        flight predicted last."""
        cfg, c = self.config, self.committed
        if c is not None and now > c.t_hit + cfg.release_after:
            self.committed = c = None
        self.refused = [p for p in self.refused if now <= p.t_hit + cfg.release_after]
        if c is not None and now >= c.t_hit - cfg.freeze_lead:
            self.counters["frozen"] += 1
            return FilterDecision(False, c, "frozen before the hit")
        predictor, scfg = self.strategy.predictor, self.strategy.config
        if now - self.last_evaluation < cfg.evaluate_period:
            self.counters["skipped"] += 1
            return FilterDecision(False, c, "evaluated recently")
        self.last_evaluation = now
        if c is not None:
            self.prediction = predictor.predict(puck, c.t_hit + cfg.t_window + 0.01 - now, now)
            res = self.strategy.plan(self.prediction, now, keep=c, t_window=cfg.t_window, min_lead=cfg.freeze_lead)
            if res.plan is None:
                # the committed hit time no longer works: plan afresh
                self.prediction = predictor.predict(puck, scfg.max_lead + 0.01, now)
                res = self.strategy.plan(self.prediction, now, avoid=self.refused)
                if res.plan is None:
                    self.counters["no_plan"] += 1
                    self.last_reason = res.reason
                    return FilterDecision(False, c, res.reason)
                self.counters["dropped"] += 1
                return self._publish(now, res.plan, "the committed hit time no longer works", "issued")
            p = res.plan
            moved = (
                np.linalg.norm(p.x_base[:2] - c.x_base[:2]) > cfg.position_tolerance
                or abs(wrap_angle(p.x_base[2] - c.x_base[2])) > cfg.angle_tolerance
                or np.max(np.abs(p.xd_base - c.xd_base)) > cfg.velocity_tolerance
                or abs(p.t_hit - c.t_hit) > cfg.t_window / 2
            )
            if not moved or now - self.last_publish < cfg.min_interval:
                self.counters["suppressed"] += 1
                return FilterDecision(False, c, "within tolerance" if not moved else "too soon")
            return self._publish(now, p, "prediction moved the hit state", "updated")
        self.prediction = predictor.predict(puck, scfg.max_lead + 0.01, now)
        res = self.strategy.plan(self.prediction, now, avoid=self.refused)
        if res.plan is None:
            self.counters["no_plan"] += 1
            self.last_reason = res.reason
            return FilterDecision(False, None, res.reason)
        return self._publish(
            now,
            res.plan,
            "new hit" if not self.refused else f"new hit (the planner could not certify {len(self.refused)} before)",
            "issued",
        )

    def _publish(self, now: float, plan: HitPlan, why: str, counter: str) -> FilterDecision:
        self.committed = plan
        self.last_publish = now
        self.counters[counter] += 1
        if counter == "issued":  # a new commitment, not an update of the committed hit
            self.commitment_t_hits, self.served = [], False
        self.commitment_t_hits.append(plan.request_t_hit)
        return FilterDecision(True, plan, why)

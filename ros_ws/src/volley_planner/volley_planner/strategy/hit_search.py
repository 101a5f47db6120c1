"""Hit-state strategy (paper Sec. V-A/V-B, eq. 40; numpy, with compiled rows).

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

The hysteresis that keeps the request stable while frames arrive is ``request_filter``; the
vectorised flight and impact pieces are ``impact_batch``. The rows of the grid (return, own
hit, eq. 40 terms) run as one compiled loop (``search_kernels``) unless
``volley_common.kernels`` selects the numpy steps, the reference; the flight prediction
(volley_perception) follows the same switch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np

from volley_description.kinematics import wrap_angle

from volley_perception.flight_predictor import FlightPrediction, FlightPredictor, PuckState, contact_dwell
from volley_common import kernels
from volley_planner.bounds.arm_dynamics import ArmDynamics
from volley_planner.strategy import search_kernels
from volley_planner.strategy.impact_batch import (
    ManipulabilityMap,
    damped_flight,
    hit_normal_batch,
    paddle_velocity_batch,
    release_velocities,
    solve_hit_batch,
)
from volley_planner.strategy.impact_model import ImpactParams
from volley_planner.strategy.config import StrategyConfig, weights_for_mode
from volley_planner.strategy.traffic import PuckTraffic

ROBOTS = ("left", "right")
NO_REACH = "no reachable paddle pose for any return"
NO_SPEED = "no return over the net within the paddle speed limit"


def warm_up() -> int:
    """Compile (or load from numba's cache) the strategy's kernels, the flight prediction's
    and the puck estimator's; returns how many ran. ``StrategySession`` calls it at
    construction."""
    from volley_perception import estimator_kernels, flight_kernels

    return search_kernels.warm_up() + flight_kernels.warm_up() + estimator_kernels.warm_up()


def other(robot: str) -> str:
    return "right" if robot == "left" else "left"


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


@dataclass
class CandidateGrid:
    """The rows of one search, one per (t_h, landing x, flight time), filled step by step by
    ``HitStrategy.plan``; ``ok``: the rows still admissible. Table frame unless ``*_base``."""

    t_hit: np.ndarray  # (H,) candidate hit times
    states: np.ndarray  # (H, 5) predicted puck states there
    hi: np.ndarray  # (N,) the row's hit time index
    p0: np.ndarray  # (N, 2) puck centre at the hit
    landing: np.ndarray  # (N, 2) where the return reaches the bottom board
    flight_time: np.ndarray  # (N,) s from the hit to the landing
    v_out: np.ndarray  # (N, 2) return velocity
    ok: np.ndarray  # (N,) bool
    t_net: np.ndarray | None = None  # (N,) s from the hit to the net crossing
    apex: np.ndarray | None = None  # (N,) apex height y of the return
    w_out: np.ndarray | None = None  # (N,) return spin
    x_base: np.ndarray | None = None  # (N, 3) paddle pose
    q: np.ndarray | None = None  # (N, 3) joint angles
    speed: np.ndarray | None = None  # (N,) paddle speed
    xd_base: np.ndarray | None = None  # (N, 3) paddle velocity

    @property
    def size(self) -> int:
        return self.hi.size


@dataclass
class RowTerms:
    """The eq. 40 terms of the grid rows ``sel`` that passed the flight and own-hit checks."""

    sel: np.ndarray  # (M,) grid rows
    m_best: np.ndarray  # (M,) ω_max,opp: the partner's best manipulability along the return
    xdot_opp: np.ndarray  # (M, 3) the partner's hit there (u_x, u_y, ω_in)
    t_partner: np.ndarray  # (M,) when the partner hits
    R: np.ndarray | None = None
    K: np.ndarray | None = None
    database: np.ndarray | None = None  # eq. 41 distance to the stored motions, weighted
    own_speed: np.ndarray | None = None
    db_distance: np.ndarray | None = None  # m to the nearest stored hit position
    clearance: np.ndarray | None = None  # m: closest approach to the other pucks
    adm: np.ndarray | None = None  # admissible

    def total(self) -> np.ndarray:
        return self.R + self.K + self.database + self.own_speed


def _soft(adm: np.ndarray, rule: np.ndarray) -> np.ndarray:
    """``adm`` narrowed by ``rule`` if some admissible row meets it, else ``adm`` (soft rule)."""
    return adm & rule if np.any(adm & rule) else adm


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
        self._static = search_kernels.static_vector(self)  # constants of the compiled rows
        empty = np.zeros((0, 3))
        self._db_rows = tuple(np.ascontiguousarray(a, float) for a in self.db) if self.db else (empty, empty)
        self._axes: dict = {}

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
        ``database_weight`` (the stored motions' torques break the limits when deformed far).

        The steps: candidate hit times, the grid of returns from them (eq. 40's family), the
        return's flight constraints, the own hit (inverse impact), the opponent's terms and the
        admissibility rules, the cheapest admissible row."""
        cfg = self.config
        if avoid:
            cfg = replace(
                cfg,
                max_database_distance=cfg.max_database_distance * 0.5 ** len(avoid),
                database_weight=cfg.database_weight * 2.0 ** len(avoid),
            )
        lead = cfg.min_lead if min_lead is None else min_lead
        hits = self._hit_times(prediction, now, cfg, lead, keep, t_window)
        if isinstance(hits, str):
            return StrategyResult(None, hits)
        if kernels.compiled():
            grid, terms, reason = self._compiled_rows(*hits, cfg, keep)
        else:
            grid = self._return_grid(*hits, cfg, keep)
            self._flight_constraints(grid, cfg)
            reason = self._own_hit(grid, cfg)
            terms = None if reason else self._opponent_terms(grid, cfg)
        if reason:
            return StrategyResult(None, reason, grid.size, 0)
        self._admissibility(grid, terms, cfg, now, avoid)
        cost = np.where(terms.adm, terms.total(), np.inf)
        if not np.isfinite(cost).any():
            return StrategyResult(
                None, "no admissible return (partner reach, distance to the stored motions)", grid.size, 0
            )
        b = int(np.argmin(cost))
        self.last_clearance = float(terms.clearance[b])
        return StrategyResult(
            self._hit_plan(grid, terms, b, float(cost[b])), "", grid.size, int(np.isfinite(cost).sum())
        )

    def _hit_times(self, prediction, now, cfg, lead, keep, t_window):
        """Candidate hit times (and the puck states there): the first stretch of the flight
        inside the hitting region (own map, then exact at the edges) within the lead window,
        within ``t_window`` of a kept plan's t_h; a string says why there is none."""
        fixed_t_hit = None if keep is None else keep.t_hit
        lo, hi_t = max(prediction.t0, now + lead), min(prediction.t_end, now + cfg.max_lead)
        if fixed_t_hit is not None:
            lo, hi_t = max(lo, fixed_t_hit - t_window), min(hi_t, fixed_t_hit + t_window)
        ts = np.arange(lo, hi_t + 1e-9, 0.005) if hi_t >= lo else np.empty(0)
        if ts.size == 0:
            if fixed_t_hit is not None:
                return f"t_h = {fixed_t_hit:.3f} s is out of the lead window"
            return f"no hit time with {lead:.2f} s <= t_h - now <= {cfg.max_lead:.2f} s"
        states = prediction.states_at(ts)
        inside = (self.own_map(states[:, :2]) > 0) & ~prediction.in_contact(ts)  # cheap pre-filter
        if inside.any():  # exact at the edges
            inside[inside] = self.region.contains(states[inside, :2])
        idx = np.nonzero(inside)[0]
        if idx.size == 0:
            if fixed_t_hit is not None:
                return f"the puck no longer passes the hitting region at t_h = {fixed_t_hit:.3f} s"
            return "the predicted flight does not enter the hitting region in the lead window"
        stop = np.nonzero(~inside[idx[0] :])[0]
        idx = np.arange(idx[0], idx[0] + (stop[0] if stop.size else inside.size - idx[0]))
        if fixed_t_hit is None:
            idx = idx[:: max(1, int(round(cfg.hit_time_step / 0.005)))]
        return ts[idx], states[idx]

    def _grid_axes(self, cfg, keep) -> tuple[np.ndarray, np.ndarray]:
        """The landing x and the flight times of the grid (a kept plan: its own)."""
        if keep is not None:
            return np.array([float(keep.landing[0])]), np.array([float(keep.flight_time)])
        key = (cfg.landing_fraction, cfg.n_landing, cfg.flight_time, cfg.n_flight)
        if key not in self._axes:
            inner = self.net_t / 2 + self.r
            outer = self.half_w - self.r
            fr = np.linspace(*cfg.landing_fraction, cfg.n_landing)
            land_x = -self._sign * (inner + fr * (outer - inner))
            self._axes[key] = land_x, np.linspace(*cfg.flight_time, cfg.n_flight)
        return self._axes[key]

    def _compiled_rows(self, th, S, cfg, keep):
        """``_return_grid``, ``_flight_constraints``, ``_own_hit`` and ``_opponent_terms`` by
        ``search_kernels``: (grid, terms, why no row is left or '')."""
        land_x, T = self._grid_axes(cfg, keep)
        use_db = self.db is not None and bool(cfg.database_weight)
        cv = search_kernels.config_vector(cfg, use_db)
        S = np.ascontiguousarray(S, float)
        *rows, status = search_kernels.grid_rows(S, land_x, T, self._static, cv, self.region.vector)
        grid = CandidateGrid(th, S, *rows)
        if status != search_kernels.OK:
            return grid, None, NO_REACH if status == search_kernels.NO_REACH else NO_SPEED
        sel = np.nonzero(grid.ok)[0]
        g = grid
        m_best, xdot, t_partner, Rt, Kt, db, own, db_d = search_kernels.row_terms(
            sel, th[g.hi[sel]], g.p0, g.v_out, g.t_net, g.flight_time, g.w_out, g.speed, g.x_base, g.xd_base,
            self._static, cv, self.opp_map.values, *self._db_rows,
        )  # fmt: skip
        terms = RowTerms(sel, m_best, xdot, t_partner, Rt, Kt, db, own, db_d if use_db else None)
        return grid, terms, ""

    def _return_grid(self, th, S, cfg, keep) -> CandidateGrid:
        """Every hit time × landing x × flight time (a kept plan: its landing and flight time),
        with the release velocity of each return (closed-form damped flight)."""
        land_x, T = self._grid_axes(cfg, keep)
        H, Lx, Nt = len(th), len(land_x), len(T)
        hi, li, ti = (a.ravel() for a in np.meshgrid(np.arange(H), np.arange(Lx), np.arange(Nt), indexing="ij"))
        p0 = S[hi, :2]
        p1 = np.column_stack([land_x[li], np.full(hi.size, self.r)])
        v_out = release_velocities(p0, p1, T[ti], self.g, self.c)
        return CandidateGrid(th, S, hi, p0, p1, T[ti], v_out, np.ones(hi.size, bool))

    def _flight_constraints(self, g: CandidateGrid, cfg: StrategyConfig) -> None:
        """The return crosses the net above it (``t_net``), its apex stays below the top board
        (and inside ``apex_band``)."""
        p0, v_out = g.p0, g.v_out
        # net: crossing x = 0 (x(t) = x0 + vx (1 - e^{-ct})/c) above net + clearance
        with np.errstate(divide="ignore", invalid="ignore"):
            frac = -p0[:, 0] / v_out[:, 0]  # (1 - e^{-ct})/c at the crossing
            tc = np.where(self.c > 1e-9, -np.log1p(-self.c * frac) / self.c, frac)
        g.ok &= np.isfinite(tc) & (tc > 0) & (tc < g.flight_time)
        yc, _ = damped_flight(p0, v_out, np.where(g.ok, tc, 0.0), self.g, self.c)
        g.ok &= yc[:, 1] - self.r >= self.net_h + cfg.net_clearance
        g.t_net = tc
        # apex: vy = 0 at e^{-ct} = (g/c) / (g/c + vy0)
        vy0 = v_out[:, 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            if self.c > 1e-9:
                ta = np.log1p(self.c * np.maximum(vy0, 0.0) / self.g) / self.c
            else:
                ta = np.maximum(vy0, 0.0) / self.g
        ya, _ = damped_flight(p0, v_out, ta, self.g, self.c)
        g.apex = np.where(vy0 > 0, ya[:, 1], p0[:, 1])
        g.ok &= g.apex + self.r <= self.length - cfg.top_clearance
        if cfg.apex_band is not None:
            g.ok &= (g.apex >= cfg.apex_band[0]) & (g.apex <= cfg.apex_band[1])

    def _own_hit(self, g: CandidateGrid, cfg: StrategyConfig) -> str:
        """Inverse impact for every row: φ_h minimising (ω' - ω_d)², the paddle pose (reach) and
        velocity (speed limit) in the base frame. Returns why no row is left, or ''."""
        omega_d = cfg.omega_max if cfg.mode == "competitive" else 0.0
        v_in, w_in = g.states[g.hi, 2:4], g.states[g.hi, 4]
        n, g.w_out, _ = hit_normal_batch(v_in, w_in, g.v_out, self.impact, omega_d)
        g.ok &= np.all(np.isfinite(n), axis=1)
        phi = np.arctan2(n[:, 1], n[:, 0]) - self.side * math.pi / 2
        axis = np.stack([np.cos(phi), np.sin(phi)], axis=1)
        centre = g.p0 - (self.r + self.impact.half_thickness) * n
        # to the base frame (impact_model.task_from_paddle, vectorised)
        xb = (centre - self.base) @ self.R
        ab = axis @ self.R
        g.x_base = np.column_stack([xb, np.arctan2(ab[:, 1], ab[:, 0])])
        g.q, reach = self.region.ik(g.x_base)
        g.ok &= reach
        if not g.ok.any():
            return NO_REACH
        # The paddle is not immovable: during the ~15 ms contact the CT+PD loop (bandwidth
        # ~sqrt(k_p) = 37 rad/s) hardly reacts, so the puck meets the arm's task-space
        # inertia along the normal, m_eff = 1 / (n^T J_v M^-1 J_v^T n). The impulse per unit
        # puck mass shrinks by mu = m_eff / (m_eff + m_puck); the paddle velocity that still
        # gives the desired v' follows from the same solve with (1 + e) mu in place of 1 + e.
        mu = np.ones(g.size)
        if cfg.arm_inertia:
            sel = np.nonzero(g.ok)[0]
            mu[sel] = self._mass_ratio(g.q[sel], n[sel] @ self.R)
        u = paddle_velocity_batch(v_in, w_in, g.v_out, n, self.impact, mass_ratio=mu)
        g.speed = np.linalg.norm(u, axis=1)
        g.ok &= g.speed <= cfg.max_paddle_speed
        if not g.ok.any():
            return NO_SPEED
        g.xd_base = np.column_stack([u @ self.R, np.zeros(g.size)])
        return ""

    def _opponent_terms(self, g: CandidateGrid, cfg: StrategyConfig) -> RowTerms:
        """For the rows left: the best manipulability along the return inside the partner's
        region (ω_max,opp) and the hit it needs there (ẋ_h,opp of the mirrored return): the R
        and K terms of eq. 40, the eq. 41 database term and the own speed tie-break."""
        sel = np.nonzero(g.ok)[0]
        frac_t = np.linspace(0.0, 1.0, cfg.opponent_samples + 2)[1:-1]
        tt = g.t_net[sel, None] + frac_t[None, :] * (g.flight_time[sel] - g.t_net[sel])[:, None]  # (M, K)
        pos, vel = damped_flight(g.p0[sel, None, :], g.v_out[sel, None, :], tt, self.g, self.c)
        mani = self.opp_map(pos)  # (M, K)
        rows = np.arange(sel.size)
        k_best = np.argmax(mani, axis=1)
        m_best = mani[rows, k_best]
        v_opp_in = vel[rows, k_best]
        w_opp_in = g.w_out[sel] * np.exp(-self.c_w * tt[rows, k_best])
        mirror = g.v_out[sel] * np.array([-1.0, 1.0])
        _, u_opp, _, _ = solve_hit_batch(v_opp_in, w_opp_in, mirror, self.impact, 0.0)
        xdot_opp = np.column_stack([u_opp, w_opp_in])
        W = cfg.resolved_weights()
        terms = RowTerms(sel, m_best, xdot_opp, t_partner=g.t_hit[g.hi[sel]] + tt[rows, k_best])
        terms.R = np.sum(np.asarray(W.R, float) * xdot_opp**2, axis=1)
        terms.K = -W.K * m_best
        terms.own_speed = cfg.own_speed_weight * g.speed[sel] ** 2
        terms.database = np.zeros(sel.size)
        if self.db is not None and cfg.database_weight:
            dx = g.x_base[sel, None, :] - self.db[0][None]
            dx[..., 2] = wrap_angle(dx[..., 2])
            dxd = g.xd_base[sel, None, :] - self.db[1][None]
            terms.db_distance = np.min(np.linalg.norm(dx[..., :2], axis=-1), axis=1)
            metric = self.k_c1 * np.sum(dxd**2, -1) + self.k_c2 * np.sum(dx**2, -1)
            terms.database = cfg.database_weight * np.min(metric, 1)
        return terms

    def _admissibility(self, g: CandidateGrid, terms: RowTerms, cfg, now: float, avoid) -> None:
        """``terms.adm``: the hard rules (finite terms, partner reach, database distance, the
        avoided hits), then the soft ones, each kept only while some admissible row meets it
        (wrist distance, clearance of the other pucks, hit spacing, the partner's spacing)."""
        sel = terms.sel
        require = cfg.require_opponent_reach
        if require is None:  # the partner must reach the return when cooperating
            require = cfg.resolved_weights().K > 0
        adm = np.isfinite(terms.R)
        if require:
            adm &= terms.m_best > 0
        if terms.db_distance is not None and cfg.max_database_distance > 0:
            adm &= terms.db_distance <= cfg.max_database_distance
        if cfg.max_wrist_distance > 0:
            # Soft, like the spacings below: the stretched arm certifies worst. Of 2704 requests
            # of five recorded juggle runs planned from rest (>= 0.5 s ahead, 23 motions), all
            # 82 that no motion certified had the wrist >= 1.162 m from the base (l1 + l2 =
            # 1.3 m), against 145 of the 2622 certified ones (the outermost stored hit: 1.122 m)
            x = g.x_base[sel]
            wrist = x[:, :2] - self._link_lengths[2] * np.column_stack([np.cos(x[:, 2]), np.sin(x[:, 2])])
            adm = _soft(adm, np.linalg.norm(wrist, axis=1) <= cfg.max_wrist_distance)
        for p in avoid:
            adm &= ~(
                (np.linalg.norm(g.x_base[sel, :2] - p.x_base[:2], axis=1) < cfg.avoid_position)
                & (np.linalg.norm(g.xd_base[sel, :2] - p.xd_base[:2], axis=1) < cfg.avoid_velocity)
            )
        th = g.t_hit[g.hi[sel]]
        terms.clearance = self._clearance(th, g.p0[sel], g.v_out[sel], g.flight_time[sel])
        if cfg.puck_clearance > 0:
            # keep clear of the other pucks if any admissible return can; otherwise the
            # closest approach is not a criterion (no hit at all loses the puck for sure)
            adm = _soft(adm, terms.clearance >= cfg.puck_clearance)
        if cfg.hit_spacing > 0 and self.other_hits:
            # one arm, two pucks: a swing from rest needs the return of the hit before it
            # done (OnlinePlanner's min_swing_from_rest after the stored motion's t_final);
            # a hit closer to another one re-deforms a returning arm, which rarely certifies.
            # While no admissible hit keeps it, the hits as far as can be from the others: each
            # step further out is time for the return and the swing (a 30 s juggle test: a
            # hit 0.62 s after the other puck's, re-deforming the returning arm, needed 61 Nm).
            gap = np.min(np.abs(th[:, None] - np.asarray(self.other_hits, float)[None, :]), axis=1)
            if np.any(adm & (gap >= cfg.hit_spacing)):
                adm &= gap >= cfg.hit_spacing
            elif np.any(adm):
                adm &= gap >= np.max(gap[adm])
        if cfg.opponent_spacing > 0:
            # the partner robot meets one puck at a time: its hit of this return (at the best
            # manipulability point, t_partner) should come apart from the other pucks' visits to
            # its region, or the two arrive together and one is lost. Without this the phase
            # between two juggled pucks drifts: a hit squeezed next to the other puck's (hit
            # spacing not kept) sends both to the partner 0.5 s apart. Soft, like the above.
            adm = _soft(adm, self._opponent_gap(terms.t_partner, now) >= cfg.opponent_spacing)
        terms.adm = adm

    def _hit_plan(self, g: CandidateGrid, terms: RowTerms, b: int, cost: float) -> HitPlan:
        """The plan of row ``b`` of ``terms`` (row ``terms.sel[b]`` of the grid)."""
        j, h = terms.sel[b], g.hi[terms.sel[b]]
        return HitPlan(
            robot=self.robot,
            t_hit=float(g.t_hit[h]),
            puck_in=PuckState.from_array(g.states[h]),
            v_out=g.v_out[j].copy(),
            omega_out=float(g.w_out[j]),
            x_base=g.x_base[j].copy(),
            xd_base=g.xd_base[j].copy(),
            q=g.q[j].copy(),
            landing=g.landing[j].copy(),
            flight_time=float(g.flight_time[j]),
            apex=float(g.apex[j]),
            opponent_manipulability=float(terms.m_best[b]),
            opponent_velocity=terms.xdot_opp[b].copy(),
            cost=cost,
            cost_terms={k: float(getattr(terms, k)[b]) for k in ("R", "K", "database", "own_speed")},
            shift=self.shift,
            t_partner=float(terms.t_partner[b]),
        )

    def _opponent_gap(self, t_opp, now: float) -> np.ndarray:
        """Time from each partner hit ``t_opp`` to the other pucks' visits to its region."""
        if self.traffic is None:
            return np.full(np.shape(t_opp), np.inf)
        return self.traffic.region_gap(t_opp, now, self.config.opponent_spacing, self.opp_map)

    def _clearance(self, t_hit, p0, v_out, flight_time) -> np.ndarray:
        """Closest approach of each return to the other pucks (``PuckTraffic.clearance``)."""
        if self.traffic is None or self.config.puck_clearance <= 0:
            return np.full(len(t_hit), np.inf)
        cfg = self.config
        return self.traffic.clearance(t_hit, p0, v_out, flight_time, cfg.clearance_samples, self.g, self.c)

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

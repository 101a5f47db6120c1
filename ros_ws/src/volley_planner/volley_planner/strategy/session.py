"""One robot's hit strategy for one puck, as the hit_strategy node runs it (pure; no ROS).

``StrategySession`` owns the state between the node's callbacks: the puck estimator
(volley_perception.puck_estimator), the flight predictor, the eq. 40 search
(``hit_search.HitStrategy``) behind its hysteresis (``request_filter.RequestFilter``), the
other pucks' predicted flights (juggling), the robot's hits of other pucks and this node's
own requests, the planner's verdicts on /feasibility, and the counters of /diagnostics.
The node decodes a message, calls the session with plain values and gets an ``Update``:
what to publish (a ``volley_common.hit_request.HitRequest``, the predicted path), what
input it rejected (and why), and what to log.

Gating: an estimate is used once it has ``min_frames`` frames and its velocity σ is below
``max_velocity_sigma``; after a hit (made or missed) nothing is planned until the puck comes
back towards the robot or reaches the other half, and nothing while it moves away in the
opponent's half.
"""

from __future__ import annotations

import math
import time
from collections import Counter, deque
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from volley_common import feasibility
from volley_common.hit_request import HitRequest
from volley_description import load_cell, validate_pucks

from volley_perception.flight_predictor import FlightPredictor, PuckState
from volley_perception.puck_estimator import EstimatorError, Outcome, PuckEstimator
from volley_planner.strategy.config import MODES, STRATEGY_PARAMETERS, FilterConfig, StrategyConfig
from volley_planner.strategy.hit_search import ROBOTS, HitPlan, HitStrategy, warm_up
from volley_planner.strategy.request_filter import REPLAN_STOP_KINDS, FilterDecision, RequestFilter
from volley_planner.strategy.traffic import PuckTraffic

_P = STRATEGY_PARAMETERS
#: frames the timing statistics keep (halved when full)
TIMING_WINDOW = 5000


def prediction_topic(robot: str, puck: str) -> str:
    """Where /<robot>'s hit_strategy for ``puck`` publishes its prediction: the first puck's
    node runs in the robot's namespace, the others' in /<robot>/<puck> (volley_bringup.cells)."""
    return f"/{robot}/puck_prediction" if puck == "puck" else f"/{robot}/{puck}/puck_prediction"


@dataclass(frozen=True)
class SessionConfig:
    """What the session adds to the search and the filter: whose hits, which puck, the gate
    on the estimate, the spacing of the published path and of the diagnostics."""

    robot: str
    puck: str = _P.default("puck")
    avoid_pucks: tuple[str, ...] = ()  # other pucks whose predicted flights are followed
    min_frames: int = _P.default("min_frames")
    max_velocity_sigma: float = _P.default("max_velocity_sigma")  # m/s
    path_dt: float = _P.default("path_dt")  # s
    diagnostics_period: float = _P.default("diagnostics_period")  # s of sim time

    @property
    def pose_topic(self) -> str:
        return f"/mocap/{self.puck}/pose"


def configs_from_parameters(p: dict, namespace: str = "") -> tuple[SessionConfig, StrategyConfig, FilterConfig]:
    """The node's parameter values (``STRATEGY_PARAMETERS``) as the three configs; ValueError
    (naming the parameter) for a value the ranges do not already exclude. ``namespace``: the
    node's, the robot when the parameter ``robot`` is empty."""
    STRATEGY_PARAMETERS.check(p)
    robot = p["robot"] or namespace.strip("/")
    if robot not in ROBOTS:
        raise ValueError(f"robot: {robot!r} is not one of {ROBOTS} (set the parameter or run in /left or /right)")
    if p["mode"] not in MODES:
        raise ValueError(f"mode: {p['mode']!r} is not one of {MODES}")
    band = (p["apex_min"], p["apex_max"]) if p["apex_max"] > 0.0 else None
    if band and band[0] >= band[1]:
        raise ValueError(f"apex_min/apex_max: need apex_min < apex_max, got {list(band)}")
    for name in ("flight_time", "landing_fraction"):
        v = list(p[name])
        if len(v) != 2 or not v[0] < v[1]:
            raise ValueError(f"{name}: expected [lo, hi] with lo < hi, got {v}")
    validate_pucks([p["puck"]])
    avoid = tuple(a for a in p["avoid_pucks"] if a)
    if avoid:
        validate_pucks(avoid)
    if p["puck"] in avoid:
        raise ValueError(f"avoid_pucks: {list(avoid)} contains this node's own puck {p['puck']!r}")
    search = StrategyConfig(
        mode=p["mode"],
        **{k: p[k] for k in ("min_lead", "max_lead", "net_clearance", "max_paddle_speed", "hit_spacing")},
        **{k: p[k] for k in ("database_weight", "max_database_distance", "max_wrist_distance")},
        flight_time=tuple(p["flight_time"]),
        landing_fraction=tuple(p["landing_fraction"]),
        apex_band=band,
        puck_clearance=p["puck_clearance"] if avoid else 0.0,
        opponent_spacing=p["opponent_spacing"] if avoid else 0.0,
    )
    keys = ("position_tolerance", "velocity_tolerance", "t_window", "freeze_lead", "min_interval", "evaluate_period")
    hysteresis = FilterConfig(**{k: p[k] for k in keys})
    keys = ("min_frames", "max_velocity_sigma", "path_dt", "diagnostics_period")
    session = SessionConfig(robot, p["puck"], avoid, **{k: p[k] for k in keys})
    return session, search, hysteresis


@dataclass(frozen=True)
class Rejection:
    """Input the session refused: ``key`` counts it (the field, prefixed by the topic for
    inputs other than the poses) and throttles its warning; ``message`` follows "rejected "."""

    key: str
    message: str


@dataclass(frozen=True)
class PredictedPath:
    """The predicted incoming flight up to t_h, then the planned return up to its landing:
    centres ``xy`` (N, 2) at ``times`` (N,), predicted at ``stamp`` (s, table frame)."""

    stamp: float
    times: np.ndarray
    xy: np.ndarray


@dataclass
class Update:
    """What one input leads to: publish ``request`` (hit_request) and ``path``
    (puck_prediction); warn about ``rejected``; log ``info`` and ``debug``; publish the
    diagnostics when ``diagnostics_due``."""

    request: HitRequest | None = None
    path: PredictedPath | None = None
    rejected: Rejection | None = None
    info: list[str] = field(default_factory=list)
    debug: list[str] = field(default_factory=list)
    diagnostics_due: bool = False


class StrategySession:
    """The hit strategy of ``config.robot`` for ``config.puck`` (module docstring).

    ``clock()``: the node's clock (sim time, int ns) at the moment of the call; a request is
    stamped with it (never before the frame it answers), and the frame lag is measured
    against it. None: the newest frame's capture time."""

    def __init__(
        self,
        cell,
        config: SessionConfig,
        search: StrategyConfig = StrategyConfig(),
        hysteresis: FilterConfig = FilterConfig(),
        database_hits=None,
        clock: Callable[[], int] | None = None,
    ):
        self.config = config
        self.kernels_warmed = warm_up()  # compile (or load) the kernels before the first frame
        self.predictor = FlightPredictor(cell)
        self.strategy = HitStrategy(cell, config.robot, search, self.predictor, database_hits=database_hits)
        self.filter = RequestFilter(self.strategy, hysteresis)
        if config.avoid_pucks:
            self.strategy.traffic = PuckTraffic()
        self.estimator = PuckEstimator.from_cell_params(cell.params)
        self.clock = clock or (lambda: self.last_frame_ns)
        self.own_dir = -1.0 if config.robot == "left" else 1.0
        self.pending_t_hit: float | None = None  # t_h of the last committed hit
        self.own_t_hits: deque = deque(maxlen=64)  # t_h of this session's requests (vs other pucks')
        self.after_hit, self.after_hit_since = False, -math.inf
        self.rejected: Counter = Counter()
        self.plan_failures: Counter = Counter()
        self.compute_ms: list[float] = []
        self.frame_lag_ms: list[float] = []  # clock when a frame is handled - its capture time
        self.published = 0
        self.frames = 0
        self.last_frame_ns: int | None = None
        self.next_diag_ns = 0

    @classmethod
    def from_parameters(cls, p: dict, namespace: str = "", clock=None) -> StrategySession:
        """A session from the node's parameter values: loads the cell and, with
        ``use_motion_database``, the stored motions' hit states (eq. 41 term)."""
        config, search, hysteresis = configs_from_parameters(p, namespace)
        database_hits = None
        if p["use_motion_database"]:
            from volley_planner.database.motion_database import MotionDatabase

            motions = MotionDatabase.load(p["motion_database"] or None)
            database_hits = [(m.spec.hit, m.spec.hit_velocity) for m in motions]
        return cls(load_cell(p["cell_file"] or None), config, search, hysteresis, database_hits, clock)

    def describe(self) -> str:
        """One line on what this session plans with (the node logs it at start)."""
        c, s = self.config, self.strategy.config
        return (
            f"hit strategy for {c.robot} on {c.pose_topic}: mode {s.mode}, lead {s.min_lead:.2f}-{s.max_lead:.2f} s, "
            f"return flight {s.flight_time[0]:.2f}-{s.flight_time[1]:.2f} s"
            + (f", apex band {list(s.apex_band)}" if s.apex_band else "")
            + f", motion database term {'on' if self.strategy.db is not None else 'off'}"
            + (f", returns keep {s.puck_clearance:.2f} m from {list(c.avoid_pucks)}" if c.avoid_pucks else "")
        )

    # --- inputs --------------------------------------------------------------------------
    def reject(self, key: str, message: str) -> Update:
        """Count input refused while decoding it (or here); the update carries the warning."""
        self.rejected[key] += 1
        return Update(rejected=Rejection(key, message))

    def reject_pose(self, field: str, problem: str) -> Update:
        """A pose refused because of ``field``."""
        return self.reject(field, f"{self.config.pose_topic}: {field}: {problem}")

    def on_pose(self, t_ns: int, x: float, y: float, yaw: float) -> Update:
        """One mocap pose (table frame, capture time ``t_ns``): fuse it and maybe (re)issue
        the hit request."""
        t0 = time.perf_counter()
        try:
            outcome = self.estimator.update(t_ns, x, y, yaw)
        except EstimatorError as err:  # NaN, time reversal, off the table: state untouched
            return self.reject_pose(err.field, err.problem)
        self.frames += 1
        self.last_frame_ns = t_ns
        update = Update()
        if outcome is Outcome.REJECTED:  # routine (mocap outliers): counted in the summary
            update.debug.append(
                f"gated out a pose that jumps from the track at ({x:.3f}, {y:.3f}) m (outlier; the track goes on)"
            )
        elif outcome is Outcome.REINITIALISED:
            self.filter.reset()  # the puck went elsewhere (hit, throw, reset): plan anew
        self._plan(t_ns, update)
        self._note_timing(t0, t_ns)
        if t_ns >= self.next_diag_ns:
            update.diagnostics_due = True
            self.next_diag_ns = t_ns + int(round(self.config.diagnostics_period * 1e9))
        return update

    def on_feasibility(self, values: dict) -> Update:
        """One status of the planner's /feasibility (its key -> value pairs): a 'stop' that
        leaves the committed hit unserved drops it and another hit is chosen for this flight;
        with ``hit_spacing``, an 'execute' for a request not from this session is the robot's
        hit of another puck."""
        update = Update()
        try:
            rec = feasibility.decode(values)
        except feasibility.FeasibilityError as err:
            self.rejected[f"feasibility: {err.field}"] += 1
            update.debug.append(f"rejected a feasibility status: {err}")
            return update
        if not rec.executed and rec.stop_kind not in REPLAN_STOP_KINDS:
            return update
        t_hit = rec.t_hit
        if not math.isfinite(t_hit):
            self.rejected["feasibility: t_hit"] += 1
            return update
        if rec.executed:
            self._note_executed(rec.plan_id, t_hit, update)
        elif self.filter.planner_stopped(t_hit, rec.stop_kind):
            update.info.append(
                f"the planner could not certify the hit at t={t_hit:.3f} s (plan {rec.plan_id}, "
                f"{rec.stop_kind}): choosing another hit for this flight"
            )
        return update

    def _note_executed(self, plan_id, t_hit: float, update: Update) -> None:
        """The committed hit's plan runs (the filter notes it); else, with hit_spacing, it may
        be the robot's plan for another puck's hit (ours are in own_t_hits)."""
        spacing = self.strategy.config.hit_spacing
        if self.filter.planner_executed(t_hit) or spacing <= 0:
            return
        if not any(abs(t_hit - o) < 1e-6 for o in (*self.own_t_hits, *self.strategy.other_hits)):
            self.strategy.other_hits.append(t_hit)
            update.info.append(
                f"the robot's plan {plan_id} for another puck hits at t={t_hit:.3f} s: new "
                f"hits keep {spacing:.2f} s from it while they can"
            )

    def on_other_traffic(self, puck: str, robot: str, stamp: float, t, xy) -> Update:
        """``robot``'s predicted flight of another ``puck`` (centres ``xy`` (N, 2) at ``t``
        (N,), predicted at ``stamp``); a malformed one is rejected and the older one stays."""
        try:
            self.strategy.traffic.update(puck, robot, stamp, t, xy)
        except ValueError as err:  # NaN, unordered or too few poses
            topic = prediction_topic(robot, puck)
            return self.reject(f"{topic}: poses", f"{topic}: poses: {err}")
        return Update()

    def tick(self, now: float) -> None:
        """Forget the other pucks' predictions that ended and the other hits more than
        ``hit_spacing`` ago."""
        if self.strategy.traffic is not None:
            self.strategy.traffic.forget_before(now)
        if self.strategy.other_hits:
            spacing = self.strategy.config.hit_spacing
            self.strategy.other_hits = [t for t in self.strategy.other_hits if t > now - spacing][-32:]

    # --- planning ------------------------------------------------------------------------
    def _plan(self, t_ns: int, update: Update) -> None:
        est = self.estimator.state
        if est is None or est.frames < self.config.min_frames:
            return
        if math.sqrt(max(est.covariance[3, 3], est.covariance[4, 4])) > self.config.max_velocity_sigma:
            return
        now = t_ns * 1e-9
        if not self._may_plan(now, est):
            return
        self.tick(now)
        decision = self.filter.step(now, PuckState(est.x, est.y, est.vx, est.vy, est.omega))
        if not decision.publish:
            if decision.plan is None and self.filter.last_reason:
                self.plan_failures[self.filter.last_reason.split(" (")[0]] += 1
            return
        self._request(now, decision, update)

    def _may_plan(self, now: float, est) -> bool:
        """False after a hit until the puck comes back (or reaches the other half), and while
        it moves away in the opponent's half with nothing committed."""
        c = self.filter.committed
        if c is not None:
            self.pending_t_hit = c.t_hit
        if self.pending_t_hit is not None and now >= self.pending_t_hit + 0.01:
            # The hit is over (made or missed): no second hit on the same pass.
            self.after_hit, self.after_hit_since = True, self.pending_t_hit
            self.pending_t_hit = None
            self.filter.reset()
        towards_us = est.vx * self.own_dir > 0
        in_own_half = est.x * self.own_dir > 0
        if self.after_hit:
            # (judged only once the contact is over and the track has re-converged)
            if now > self.after_hit_since + 0.1 and (towards_us or not in_own_half):
                self.after_hit = False
            else:
                return False
        # Moving away in the opponent's half: nothing to plan (saves the prediction).
        return not (self.filter.committed is None and not in_own_half and not towards_us)

    def _request(self, now: float, decision: FilterDecision, update: Update) -> None:
        plan = decision.plan
        stamp = max(self.clock() * 1e-9, now)
        if plan.request_t_hit <= stamp:
            self.plan_failures["hit time passed while planning"] += 1
            return
        update.request = HitRequest(self.config.robot, stamp, plan.request_t_hit, plan.request_x, plan.xd_base)
        self.own_t_hits.append(plan.request_t_hit)
        update.path = self.predicted_path(now, plan)
        self.published += 1
        clearance = self.strategy.last_clearance
        near = self.strategy.traffic is not None and math.isfinite(clearance or math.inf)
        update.info.append(
            f"{decision.why}: hit at t={plan.t_hit:.3f} s ({plan.t_hit - now:.3f} s ahead), paddle "
            f"({plan.x_base[0]:.3f}, {plan.x_base[1]:.3f}, {plan.x_base[2]:.3f}) moving "
            f"({plan.xd_base[0]:.2f}, {plan.xd_base[1]:.2f}) m/s; return to x={plan.landing[0]:.2f} m in "
            f"{plan.flight_time:.2f} s, apex {plan.apex:.2f} m"
            + (f", {clearance:.2f} m from the other pucks" if near else "")
        )

    def predicted_path(self, now: float, plan: HitPlan) -> PredictedPath:
        """The filter's last prediction from ``now`` up to t_h, then ``plan``'s return up to its
        landing, one centre per ``path_dt``."""
        dt = self.config.path_dt
        t_in = np.arange(now, plan.t_hit, dt)
        t_in = t_in[t_in < plan.t_hit - 1e-6]  # (arange may end a rounding error before t_h)
        xs = [self.filter.prediction.states_at(t_in)[:, :2]] if t_in.size else []
        ret = self.predictor.predict(plan.return_state(), plan.flight_time, plan.t_hit)
        t_out = np.arange(plan.t_hit, plan.t_hit + plan.flight_time + 1e-9, dt)
        xs.append(ret.states_at(t_out)[:, :2])
        return PredictedPath(now, np.concatenate([t_in, t_out]), np.concatenate(xs))

    # --- reporting -----------------------------------------------------------------------
    def _note_timing(self, t0: float, t_ns: int) -> None:
        self.compute_ms.append((time.perf_counter() - t0) * 1e3)
        self.frame_lag_ms.append((self.clock() - t_ns) * 1e-6)
        if len(self.compute_ms) > TIMING_WINDOW:
            del self.compute_ms[: TIMING_WINDOW // 2]
            del self.frame_lag_ms[: TIMING_WINDOW // 2]

    def counter_values(self) -> dict:
        """The /diagnostics values: frames, requests, the estimator's and the filter's
        counters, rejected input by field, frames without a plan by reason, timing."""
        v = {"frames": self.frames, "requests_published": self.published}
        v.update({f"estimator/{k}": n for k, n in sorted(self.estimator.counters.items())})
        v.update({f"filter/{k}": n for k, n in self.filter.counters.items()})
        v.update({f"rejected/{k}": n for k, n in sorted(self.rejected.items())})
        v.update({f"no_plan/{k}": n for k, n in sorted(self.plan_failures.items())})
        if self.compute_ms:
            for name, samples, digits in (("compute_ms", self.compute_ms, 3), ("frame_lag_ms", self.frame_lag_ms, 1)):
                median, p99 = np.percentile(np.array(samples), [50, 99])
                v[f"{name}_median"], v[f"{name}_p99"] = round(float(median), digits), round(float(p99), digits)
        return v

    def summary(self) -> str:
        v = self.counter_values()
        return (
            f"summary: {v['frames']} frames ({self.estimator.counters[Outcome.REJECTED.value]} gated out as "
            f"outliers), {v['requests_published']} hit requests "
            f"(filter {self.filter.counters}), rejected={dict(self.rejected) or 0}, "
            f"frames without a plan by reason {dict(self.plan_failures.most_common(3)) or 0}, "
            f"compute median {v.get('compute_ms_median', 0)} ms p99 {v.get('compute_ms_p99', 0)} ms, "
            f"frame lag (sim clock - capture) median {v.get('frame_lag_ms_median', 0)} ms "
            f"p99 {v.get('frame_lag_ms_p99', 0)} ms"
        )

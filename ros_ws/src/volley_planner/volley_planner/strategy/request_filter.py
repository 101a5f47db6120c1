"""Hysteresis between the hit strategy and the planner (issue #5; plain Python).

Once a hit is requested, t_h is kept and only the state at that t_h is re-planned; a new
request is issued when it moves by more than the tolerances, never in the last
``freeze_lead`` before the hit. A request the planner could not certify is avoided for the
rest of the flight (``RequestFilter.planner_stopped``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from volley_common.feasibility import StopKind
from volley_description.kinematics import wrap_angle

from volley_perception.flight_predictor import FlightPrediction, PuckState
from volley_planner.strategy.hit_search import HitPlan, HitStrategy
from volley_planner.strategy.config import FilterConfig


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
        if now - self.last_evaluation < cfg.evaluate_period:
            self.counters["skipped"] += 1
            return FilterDecision(False, c, "evaluated recently")
        self.last_evaluation = now
        if c is not None:
            return self._refine(now, puck, c)
        res = self._plan_afresh(now, puck)
        if res.plan is None:
            return self._no_plan(res, None)
        why = "new hit" if not self.refused else f"new hit (the planner could not certify {len(self.refused)} before)"
        return self._publish(now, res.plan, why, "issued")

    def _plan_afresh(self, now: float, puck: PuckState):
        """A new hit for the whole lead window, away from the refused ones."""
        self.prediction = self.strategy.predictor.predict(puck, self.strategy.config.max_lead + 0.01, now)
        return self.strategy.plan(self.prediction, now, avoid=self.refused)

    def _no_plan(self, res, committed: HitPlan | None) -> FilterDecision:
        self.counters["no_plan"] += 1
        self.last_reason = res.reason
        return FilterDecision(False, committed, res.reason)

    def _refine(self, now: float, puck: PuckState, c: HitPlan) -> FilterDecision:
        """Re-plan the state at the committed t_h; an update goes out only when it moved."""
        cfg = self.config
        self.prediction = self.strategy.predictor.predict(puck, c.t_hit + cfg.t_window + 0.01 - now, now)
        res = self.strategy.plan(self.prediction, now, keep=c, t_window=cfg.t_window, min_lead=cfg.freeze_lead)
        if res.plan is None:  # the committed hit time no longer works: plan afresh
            res = self._plan_afresh(now, puck)
            if res.plan is None:
                return self._no_plan(res, c)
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

    def _publish(self, now: float, plan: HitPlan, why: str, counter: str) -> FilterDecision:
        self.committed = plan
        self.last_publish = now
        self.counters[counter] += 1
        if counter == "issued":  # a new commitment, not an update of the committed hit
            self.commitment_t_hits, self.served = [], False
        self.commitment_t_hits.append(plan.request_t_hit)
        return FilterDecision(True, plan, why)

"""The records ``volley report`` reads a bag into (:class:`BagData` and its parts), the
figures and the topics each needs, and the names of the bag's pucks. The rules behind them:
``report_data``'s docstring."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROBOTS = ("left", "right")
FIRST_PUCK = "puck"
TRUTH = "/sim/puck/ground_truth"
SET_STATE = "/sim/puck/set_state"
PUCK_TRUTH = re.compile(r"/sim/([a-z][a-z0-9_]*)/ground_truth")
SCORE = "/referee/score"

#: figure -> (global topics needed, per-robot topic kinds needed); see ``report_data``'s docstring.
FIGURES = {
    "hits": ((), ("feasibility", "joint_trajectory")),
    "torques": ((), ("effort_command", "feasibility")),
    "tracking": ((), ("tracking_error", "feasibility")),
    "puck": ((TRUTH,), ("puck_prediction",)),
    "compute": ((), ("feasibility",)),
    "timeline": ((SET_STATE, SCORE), ()),
}
ALL_FIGURE_TOPICS = sorted(
    {t for g, _ in FIGURES.values() for t in g} | {f"/<robot>/{k}" for _, kinds in FIGURES.values() for k in kinds}
)


class ReportError(ValueError):
    """The bag cannot be reported on (not a bag, nothing usable); the message says why."""


def puck_names(topics) -> list[str]:
    """The pucks of a bag: the ``<name>`` of every ``/sim/<name>/ground_truth`` topic,
    ``puck`` first, then the others sorted."""
    names = {m.group(1) for t in topics if (m := PUCK_TRUTH.fullmatch(t))}
    return sorted(names, key=lambda n: (n != FIRST_PUCK, n))


def prediction_topic(robot: str, puck: str) -> str:
    """``/<robot>/puck_prediction`` for the first puck, ``/<robot>/<puck>/puck_prediction`` else."""
    return f"/{robot}/puck_prediction" if puck == FIRST_PUCK else f"/{robot}/{puck}/puck_prediction"


@dataclass
class Series:
    """Samples sorted by stamp: ``t (N,)`` in sim seconds, ``v (N, k)``."""

    t: np.ndarray
    v: np.ndarray

    @staticmethod
    def build(t: list, v: list, width: int) -> "Series":
        t = np.asarray(t, float)
        v = np.asarray(v, float).reshape(len(t), width)
        order = np.argsort(t, kind="stable")
        return Series(t[order], v[order])


@dataclass
class Plan:
    """One /<robot>/feasibility record (key/value strings parsed; ``values`` keeps them all)."""

    robot: str
    stamp: float
    index: int  # order of receipt on the topic
    values: dict
    plan_id: str
    verdict: str
    motion_id: str
    bound_method: str
    compute_time_ms: float
    t_request: float
    t_start: float
    t_hit: float
    t_final: float
    min_margin: list
    reasons: list
    bounds: dict | None  # {"t": (K+1,), "lo", "hi", "e", "ed": (K, 3)} as arrays, execute only
    motion_start: float = math.nan


@dataclass
class Trajectory:
    robot: str
    start: float  # header.stamp (s)
    t: np.ndarray  # absolute point times (s)
    q: np.ndarray  # (N, 3) in joint order 1..3


@dataclass
class Prediction:
    robot: str
    stamp: float
    t: np.ndarray
    xy: np.ndarray
    puck: str = FIRST_PUCK


@dataclass
class BagData:
    path: Path
    topics: dict  # topic -> (msgtype, message count)
    robots: list
    puck: Series | None = None  # x, y, vx, vy (table frame) of the first puck
    pucks: dict = field(default_factory=dict)  # puck name -> Series (x, y, vx, vy), `puck` first
    joints: dict = field(default_factory=dict)  # robot -> Series q1..3, qd1..3
    effort: dict = field(default_factory=dict)  # robot -> Series tau1..3
    tracking: dict = field(default_factory=dict)  # robot -> Series e1..3, ed1..3
    trajectories: dict = field(default_factory=dict)
    plans: dict = field(default_factory=dict)  # robot -> [Plan] in receipt order
    requests: dict = field(default_factory=dict)  # robot -> [HitRequest]
    predictions: dict = field(default_factory=dict)  # robot -> [Prediction] of the first puck
    puck_predictions: dict = field(default_factory=dict)  # (robot, puck) -> [Prediction]
    set_states: list = field(default_factory=list)  # (t, x, y, vx, vy) of the first puck
    puck_set_states: dict = field(default_factory=dict)  # puck name -> [(t, x, y, vx, vy)]
    puck_names: list = field(default_factory=list)  # `puck` + every /sim/<name>/ground_truth (puck_names)
    scores: list = field(default_factory=list)  # (t, {key: value}, message)
    skipped: dict = field(default_factory=dict)  # "topic: field (why)" -> messages not usable
    wrong_type: dict = field(default_factory=dict)  # topic -> recorded type (not read)
    messages: int = 0
    read_seconds: float = 0.0

    def has(self, topic: str) -> bool:
        return topic in self.topics and topic not in self.wrong_type

    def figure_topics(self, name: str) -> tuple[list, dict, list]:
        """(robots that have the figure's per-robot topics, robot -> its missing topics,
        missing global topics) of figure ``name``."""
        glob, kinds = FIGURES[name]
        missing_glob = [t for t in glob if not self.has(t)]
        ok, missing = [], {}
        for r in self.robots:
            m = [f"/{r}/{k}" for k in kinds if not self.has(f"/{r}/{k}")]
            if m:
                missing[r] = m
            else:
                ok.append(r)
        return ok, missing, missing_glob

    def missing_for(self, name: str) -> list | None:
        """None if figure ``name`` can be made, else the topics it lacks."""
        ok, missing, missing_glob = self.figure_topics(name)
        kinds = FIGURES[name][1]
        if missing_glob or (kinds and not ok):
            lacking = list(missing_glob)
            if kinds and not ok:
                lacking += (
                    [t for r in self.robots for t in missing[r]] if self.robots else [f"/<robot>/{k}" for k in kinds]
                )
            return lacking
        return None

"""What the online planner decides per hit request, and the types it keeps per plan.

:class:`Decision` is one request's outcome; its :meth:`Decision.feasibility_record` is the
``/<robot>/feasibility`` record (volley_common.feasibility owns the encoding).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from volley_common.feasibility import CertifiedBounds, FeasibilityRecord, StopKind, Verdict, encode
from volley_common.hit_request import HitRequest

from volley_planner.algorithm1.algorithm1 import EXECUTE, PlanningResult
from volley_planner.bounds.sampled_loop import point_indices

IGNORED = "ignored"
QUEUED = "queued"
HELD = "held"  # kind of a 'queued' verdict: waits for the controller's answer
FEASIBILITY_KEYS = (
    "plan_id",
    "verdict",
    "motion_id",
    "return_scale",
    "bound_method",
    "compute_time_ms",
    "t_request",
    "t_start",
    "t_hit",
    "t_final",
    "min_margin",
    "reasons",
    "stop_kind",
    "initial_error",
    "bounds",
)


@dataclass(frozen=True)
class TrackingError:
    """The controller's tracking error ``e = q - q_d``, ``ed = q̇ - q̇_d`` (rad, rad/s, joint
    order) at sim time ``t`` (s): its ``tracking_error`` topic."""

    t: float
    e: np.ndarray
    ed: np.ndarray


def initial_error_bound(e, ed, omega) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of ``|e|`` and ``|ė|`` at any time after a measured error ``(e, ed)`` under the
    error dynamics ``ë + 2 ω ė + ω² e = 0`` (CT + PD with an exact model, K_v = 2 sqrt(K_p),
    Sec. IV-C; ``omega`` = sqrt(K_p) per joint). The free response is
    ``e(t) = e^{-ωt} (e_0 (1 + ωt) + ė_0 t)``, ``ė(t) = e^{-ωt} (ė_0 (1 - ωt) - ω² e_0 t)``, and
    with ``(1 + ωt) e^{-ωt} <= 1``, ``t e^{-ωt} <= 1 / (e ω)``, ``|1 - ωt| e^{-ωt} <= 1``:
    ``|e(t)| <= |e_0| + |ė_0| / (e ω)``, ``|ė(t)| <= |ė_0| + ω |e_0| / e``."""
    e, ed, w = np.abs(np.asarray(e, float)), np.abs(np.asarray(ed, float)), np.asarray(omega, float)
    return e + ed / (math.e * w), ed + w * e / math.e


@dataclass
class TrajectoryArrays:
    """The points of a ``trajectory_msgs/JointTrajectory``: ``start_ns`` (header.stamp, sim
    time), ``times_from_start_ns (N,)``, ``positions, velocities, accelerations (N, 3)``;
    ``indices``: which certified 1 ms samples they are."""

    start_ns: int
    times_from_start_ns: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    indices: np.ndarray

    @property
    def times(self) -> np.ndarray:
        """Absolute sim times of the points (s)."""
        return (self.start_ns + self.times_from_start_ns) * 1e-9


def certified_bounds(r: PlanningResult) -> CertifiedBounds:
    """The plan's certified intervals, then those of the hold after t_final (``r.hold``):
    the commanded-torque enclosure and the |e|, |ė| bounds of each."""
    parts = [r.bounds] + ([r.hold] if r.hold is not None else [])
    t = np.concatenate([parts[0].grid_times] + [p.grid_times[1:] for p in parts[1:]])
    cat = lambda f: np.concatenate([np.asarray(f(p)) for p in parts])  # noqa: E731
    return CertifiedBounds(
        t, cat(lambda p: p.tau.lo), cat(lambda p: p.tau.hi), cat(lambda p: p.e_total), cat(lambda p: p.ed_total)
    )


def trajectory_arrays(result: PlanningResult, t_hit: float, period: float) -> TrajectoryArrays:
    """The message points of a feasible result (see :func:`point_indices`)."""
    tr = result.trajectory
    idx = point_indices(tr.t, t_hit, period, tr.dt)
    ns = np.round(tr.t[idx] * 1e9).astype(np.int64)
    return TrajectoryArrays(int(ns[0]), ns - ns[0], tr.q[idx], tr.qd[idx], tr.qdd[idx], idx)


@dataclass
class ActivePlan:
    """A published plan: what the controller executes until ``t_final``."""

    plan_id: int
    request: HitRequest
    result: PlanningResult
    t_start: float
    t_hit: float
    t_final: float
    motion_start_time: float
    rest_from: float = -math.inf  # the arm rests from here until the swing (chained plans)


@dataclass
class Decision:
    """The outcome of one hit request. ``verdict``: 'execute' (after :meth:`OnlinePlanner.commit`;
    before it: to be published), 'stop' or 'ignored'. ``reasons``: strings (empty on execute);
    ``result``: Algorithm 1's result (None if it did not run); ``trajectory``: the points to
    publish (execute only); ``compute_time``: wall seconds from receipt to the verdict;
    ``kind``: for counters ('execute', 'infeasible', 'stale', 'late', 'compute_budget', 'ignored')."""

    verdict: str
    kind: str
    request: HitRequest
    plan_id: int | None = None
    bound_method: str = ""
    result: PlanningResult | None = None
    reasons: list = field(default_factory=list)
    t_now: float = math.nan
    t_start: float = math.nan
    t_final: float = math.nan
    motion_start_time: float = math.nan
    rest_from: float = -math.inf
    trajectory: TrajectoryArrays | None = None
    compute_time: float = 0.0
    wall_received: float = 0.0
    committed: bool = False
    displaced: HitRequest | None = None  # another puck's hit this plan takes the swing from
    initial_error: tuple | None = None  # (|e|, |ė|) bounds at t_start the plan was certified from
    encoded: Any = None  # the caller's message of ``trajectory`` (OnlinePlanner.handle)

    @property
    def message(self) -> str:
        """PlanningResult.summary(), prefixed for stops that Algorithm 1 did not decide."""
        if self.result is None:
            return f"stop ({self.kind}): " + "; ".join(self.reasons)
        s = self.result.summary()
        return (
            s
            if self.kind in (EXECUTE, StopKind.INFEASIBLE, StopKind.COMPUTE_BUDGET)
            else f"stop ({self.kind}): {self.reasons[0]}; {s}"
        )

    def feasibility_record(self) -> FeasibilityRecord:
        """This decision as the /<robot>/feasibility contract's record (``bounds`` only on
        execute: the certified commanded-torque enclosure and the |e|, |ė| bounds per interval,
        eq. 30, with the sampled loop's own error where Algorithm 1 models it)."""
        r, ok = self.result, self.verdict == EXECUTE
        rec = FeasibilityRecord(
            str(self.plan_id),
            Verdict(self.verdict),
            None if ok else StopKind(self.kind),
            bound_method=self.bound_method,
            compute_time_ms=self.compute_time * 1e3,
            t_request=self.request.t_request,
            t_start=self.t_start,
            t_hit=self.request.t_hit,
            t_final=self.t_final,
            reasons=[] if ok else list(self.reasons),
            initial_error=None
            if self.initial_error is None
            else {"e": [float(v) for v in self.initial_error[0]], "ed": [float(v) for v in self.initial_error[1]]},
        )
        if ok:
            rec.motion_id, rec.return_scale = r.motion_id or "", r.return_scale
            rec.min_margin = [float(v) for v in r.min_margin]
            rec.bounds = certified_bounds(r)
        return rec

    def feasibility_values(self) -> list[tuple[str, str]]:
        """The KeyValues of /<robot>/feasibility (volley_common.feasibility.encode)."""
        return encode(self.feasibility_record())


def interpolation_error(samples, arrays: TrajectoryArrays, interpolate) -> dict:
    """Max |error| of the controller's interpolation through ``arrays`` against the certified
    1 ms ``samples`` (JointTrajectorySamples), per joint: q (rad), qd (rad/s), qdd (rad/s^2).
    ``interpolate(times_ns, q, qd, qdd) -> f(t_ns) -> (q, qd, qdd)`` is the controller's."""
    f = interpolate(
        arrays.start_ns + arrays.times_from_start_ns, arrays.positions, arrays.velocities, arrays.accelerations
    )
    ts = np.round(samples.t * 1e9).astype(np.int64)
    got = np.array([np.concatenate(f(int(t))) for t in ts]).reshape(len(ts), 3, 3)
    ref = np.stack([samples.q, samples.qd, samples.qdd], axis=1)
    err = np.abs(got - ref).max(axis=0)
    return {"q": err[0], "qd": err[1], "qdd": err[2], "values": got}

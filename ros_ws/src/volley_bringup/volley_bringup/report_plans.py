"""The plans in force and what they certify, per robot: the commanded torques against the
certified enclosure (Figs. 14-16), the tracking errors against their bounds (eq. 30), and
each executed plan's original vs deformed vs executed path (Fig. 8); the rules are in
``report_data``'s docstring."""

from __future__ import annotations

import math

import numpy as np

from volley_common import feasibility

from .report_records import BagData, Plan, Series


# ------------------------------------------------------------------------------ plans in force
def executed(data: BagData, robot: str) -> list:
    return [p for p in data.plans.get(robot, []) if p.verdict == "execute" and p.bounds is not None]


def assign_plans(t: np.ndarray, plans: list) -> np.ndarray:
    """Index into ``plans`` (receipt order) of the plan in force at each time, -1 if none
    (feasibility.plans_in_force); after it certifies nothing (its t_final, or the end of the
    hold it certifies, feasibility.certified_until): -1 there too."""
    idx = feasibility.plans_in_force(t, np.array([p.t_start for p in plans]))
    ends = np.array([feasibility.certified_until(p.t_final, p.bounds["t"]) for p in plans] + [-math.inf])
    idx[(idx >= 0) & (t > ends[idx] + 1e-12)] = -1
    return idx


def interval_index(edges: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Interval of ``edges`` containing t (on an edge the later one, the last edge in the last
    interval), -1 outside."""
    k = len(edges) - 1
    i = np.searchsorted(edges, t, side="right") - 1
    i = np.where(np.abs(t - edges[-1]) <= 1e-12, k - 1, i)
    return np.where((i < 0) | (i >= k), -1, i)


def _plan_dict(p: Plan, keys) -> dict:
    d = {
        "plan_id": p.plan_id,
        "motion_id": p.motion_id,
        "bound_method": p.bound_method,
        "t_start": p.t_start,
        "t_hit": p.t_hit,
        "t_final": p.t_final,
        "edges": p.bounds["t"],
    }
    for k in keys:
        if k in p.bounds:
            d[k] = p.bounds[k]
    return d


def _bounded(series: Series, plans: list) -> tuple[np.ndarray, np.ndarray]:
    """(plan index, interval index) per sample; -1 where no plan / outside its grid."""
    pi = assign_plans(series.t, plans)
    ii = np.full(series.t.shape, -1, int)
    for j, p in enumerate(plans):
        sel = pi == j
        ii[sel] = interval_index(p.bounds["t"], series.t[sel])
    return pi, ii


def torque_data(data: BagData, robot: str) -> dict:
    """Fig. 14-16: the commanded torques (every /<robot>/effort_command) and, per executed
    plan, the certified enclosure [lo, hi] per interval; samples checked and violations per joint."""
    s = data.effort.get(robot) or Series(np.zeros(0), np.zeros((0, 3)))
    plans = executed(data, robot)
    pi, ii = _bounded(s, plans)
    lo = np.full(s.v.shape, np.nan)
    hi = np.full(s.v.shape, np.nan)
    for j, p in enumerate(plans):
        sel = (pi == j) & (ii >= 0)
        lo[sel], hi[sel] = p.bounds["lo"][ii[sel]], p.bounds["hi"][ii[sel]]
    checked = ~np.isnan(lo[:, 0])
    below = np.where(checked[:, None], lo - s.v, 0.0)
    above = np.where(checked[:, None], s.v - hi, 0.0)
    excess = np.maximum(np.maximum(below, above), 0.0)
    tol = 1e-9
    return {
        "robot": robot,
        "labels": [f"{robot}_joint_{j}" for j in (1, 2, 3)],
        "t": s.t,
        "tau": s.v,
        "lo": lo,
        "hi": hi,
        "plans": [_plan_dict(p, ("lo", "hi")) for p in plans],
        "checked": int(checked.sum()),
        "unplanned": int((pi < 0).sum()),
        "outside_grid": int(((pi >= 0) & (ii < 0)).sum()),
        "violations": [int((excess[:, j] > tol).sum()) for j in range(3)],
        "max_excess": [float(excess[:, j].max(initial=0.0)) for j in range(3)],
        "first_violation": (float(s.t[np.argmax((excess > tol).any(axis=1))]) if (excess > tol).any() else None),
    }


def tracking_data(data: BagData, robot: str) -> dict:
    """Tracking errors e, ė (/<robot>/tracking_error) and the certified |e|, |ė| bounds per interval."""
    s = data.tracking.get(robot) or Series(np.zeros(0), np.zeros((0, 6)))
    plans = executed(data, robot)
    pi, ii = _bounded(s, plans)
    be = np.full((len(s.t), 3), np.nan)
    bed = np.full((len(s.t), 3), np.nan)
    for j, p in enumerate(plans):
        sel = (pi == j) & (ii >= 0)
        if "e" in p.bounds:
            be[sel] = p.bounds["e"][ii[sel]]
        if "ed" in p.bounds:
            bed[sel] = p.bounds["ed"][ii[sel]]
    e, ed = s.v[:, :3], s.v[:, 3:]
    checked = ~np.isnan(be[:, 0])
    tol = 1e-12
    return {
        "robot": robot,
        "labels": [f"{robot}_joint_{j}" for j in (1, 2, 3)],
        "t": s.t,
        "e": e,
        "ed": ed,
        "bound_e": be,
        "bound_ed": bed,
        "plans": [_plan_dict(p, ("e", "ed")) for p in plans],
        "checked": int(checked.sum()),
        "violations_e": [int((np.abs(e[checked, j]) > be[checked, j] + tol).sum()) for j in range(3)],
        "violations_ed": [int((np.abs(ed[checked, j]) > bed[checked, j] + tol).sum()) for j in range(3)],
        "max_abs_e": [float(np.abs(e[checked, j]).max(initial=0.0)) for j in range(3)],
        "max_abs_ed": [float(np.abs(ed[checked, j]).max(initial=0.0)) for j in range(3)],
    }


# ------------------------------------------------------------------------------ Fig. 8
def original_path(motion, motion_start: float, t_hit: float, t_final: float) -> tuple[np.ndarray, np.ndarray]:
    """(t, x (N, 3)) of a database motion re-timed onto [motion_start, t_hit, t_final]
    (algorithm1 "Timing"): phase 1 and phase 2 mapped affinely and independently."""
    t, x = np.asarray(motion.dense.t, float), np.asarray(motion.dense.x, float)
    th, tf = float(motion.t_hit), float(motion.t_final)
    out = np.where(
        t <= th, motion_start + t / th * (t_hit - motion_start), t_hit + (t - th) / (tf - th) * (t_final - t_hit)
    )
    return out, x


def request_for(data: BagData, p: Plan):
    reqs = [r for r in data.requests.get(p.robot, []) if abs(r.t_hit - p.t_hit) < 1e-6]
    if not reqs:
        return None
    close = [r for r in reqs if abs(r.t_request - p.t_request) < 1e-6]
    return (close or reqs)[-1]


def trajectory_for(data: BagData, p: Plan):
    best = [tr for tr in data.trajectories.get(p.robot, []) if abs(tr.start - p.t_start) < 5e-4]
    return best[-1] if best else None


def superseded(plans: list, i: int) -> bool:
    """Plan ``i`` was replaced before its hit by a later executed plan."""
    return any(q.t_start <= plans[i].t_hit for q in plans[i + 1 :])


def hits_data(data: BagData, robot: str, database, kinematics) -> list:
    """Per executed plan of ``robot``: original, deformed and actual task-space paths."""
    out = []
    plans = executed(data, robot)
    js = data.joints.get(robot)
    for i, p in enumerate(plans):
        tr = trajectory_for(data, p)
        if tr is None:
            continue
        try:
            motion = database[p.motion_id]
        except (KeyError, IndexError):
            motion = None
        d = {
            "robot": robot,
            "plan_id": p.plan_id,
            "motion_id": p.motion_id,
            "t_start": p.t_start,
            "t_hit": p.t_hit,
            "t_final": p.t_final,
            "motion_start": p.motion_start,
            "superseded": superseded(plans, i),
            "deformed": {"t": tr.t, "x": np.array([kinematics.forward(q) for q in tr.q])},
        }
        if motion is not None:
            t_o, x_o = original_path(motion, p.motion_start, p.t_hit, p.t_final)
            d["original"] = {"t": t_o, "x": x_o}
            xi = np.stack([np.interp(d["deformed"]["t"], t_o, x_o[:, k]) for k in range(3)], axis=1)
            d["max_deformation"] = np.abs(d["deformed"]["x"] - xi).max(axis=0)
        else:
            d["note"] = f"motion {p.motion_id!r} is not in the motion database"
        req = request_for(data, p)
        if req is not None:
            d["requested"], d["requested_velocity"] = np.asarray(req.x), np.asarray(req.xd)
        else:
            k = int(np.argmin(np.abs(tr.t - p.t_hit)))
            d["requested"] = d["deformed"]["x"][k]
        if js is not None:
            sel = (js.t >= p.motion_start - 1e-9) & (js.t <= p.t_final + 1e-9)
            d["actual"] = {"t": js.t[sel], "x": np.array([kinematics.forward(q) for q in js.v[sel, :3]]).reshape(-1, 3)}
        out.append(d)
    return out

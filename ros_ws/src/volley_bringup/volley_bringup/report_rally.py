"""The puck and the rally: predicted vs actual puck paths and hit points per puck, planner
compute times (Fig. 17) and the timeline of throws, requests, plans and referee events; the
rules are in ``report_data``'s docstring."""

from __future__ import annotations

import math
import re

import numpy as np

from .report_plans import executed, request_for, superseded, trajectory_for
from .report_records import FIRST_PUCK, BagData, Series

HIT_WINDOW = 0.05  # s either side of t_hit searched for the actual hit
THROW_SPEED = 0.05  # m/s: a set_state at least this fast is a throw, else a placement


# ------------------------------------------------------------------------------ puck
def _interp(series: Series, t: np.ndarray, cols) -> np.ndarray:
    out = np.stack([np.interp(t, series.t, series.v[:, c]) for c in cols], axis=1)
    outside = (t < series.t[0] - 1e-9) | (t > series.t[-1] + 1e-9)
    out[outside] = np.nan
    return out


def _window(truth: Series, t_hit: float) -> np.ndarray:
    return (truth.t >= t_hit - HIT_WINDOW) & (truth.t <= t_hit + HIT_WINDOW)


def hit_puck(data: BagData, t_hit: float, puck_xy) -> str:
    """The puck a hit belongs to: the one whose ground truth passes nearest to the requested
    puck position ``puck_xy`` within t_hit ± ``HIT_WINDOW`` (the first puck if none is there)."""
    best, name = math.inf, next(iter(data.pucks), FIRST_PUCK)
    for n, truth in data.pucks.items():
        sel = _window(truth, t_hit)
        if sel.any():
            dist = float(np.linalg.norm(truth.v[sel, :2] - np.asarray(puck_xy)[:2], axis=1).min())
            if dist < best:
                best, name = dist, n
    return name


def puck_data(data: BagData, robots: list, cell) -> dict:
    """Per puck (``data.pucks``) the ground truth, every prediction with its error (mm) against
    that puck's ground truth at its own pose times, and per (not superseded) executed plan the
    requested vs the actual hit point, on the puck the hit belongs to (:func:`hit_puck`).
    ``actual`` is the first puck's ground truth, ``pucks`` every puck's."""
    truth = data.puck
    return {
        "actual": {"t": truth.t, "xy": truth.v[:, :2]},
        "pucks": {n: {"t": s.t, "xy": s.v[:, :2]} for n, s in data.pucks.items()},
        "predictions": _prediction_errors(data, robots),
        "hits": [h for r in robots for h in _hit_points(data, r, cell)],
    }


def _prediction_errors(data: BagData, robots: list) -> list:
    out = []
    for r in robots:
        for n, s in data.pucks.items():
            for pr in data.puck_predictions.get((r, n), []):
                err = np.linalg.norm(pr.xy - _interp(s, pr.t, (0, 1)), axis=1) * 1e3 if pr.t.size else np.zeros(0)
                out.append({"robot": r, "puck": n, "stamp": pr.stamp, "t": pr.t, "xy": pr.xy, "error_mm": err})
    return out


def _hit_points(data: BagData, robot: str, cell) -> list:
    """Requested vs actual hit point of each executed plan of ``robot`` not superseded before its hit."""
    from volley_planner.strategy.impact_model import paddle_from_task

    standoff = float(cell.params["puck"]["radius"]) + float(cell.params["arm"]["paddle_half_size"][1])
    kin = cell.kinematics()
    plans = executed(data, robot)
    out = []
    for i, p in enumerate(plans):
        if superseded(plans, i):
            continue
        req = request_for(data, p)
        if req is None:
            tr = trajectory_for(data, p)
            if tr is None:
                continue
            x_h, xd_h = kin.forward(tr.q[int(np.argmin(np.abs(tr.t - p.t_hit)))]), np.zeros(3)
        else:
            x_h, xd_h = req.x, req.xd
        pad = paddle_from_task(cell, robot, x_h, xd_h)
        puck_req = np.array([pad.x, pad.y]) + standoff * pad.normal
        name = hit_puck(data, p.t_hit, puck_req)
        h = {
            "robot": robot,
            "plan_id": p.plan_id,
            "puck": name,
            "t_hit": p.t_hit,
            "requested_paddle_xy": np.array([pad.x, pad.y]),
            "requested_puck_xy": puck_req,
        }
        h.update(_actual_hit(data, robot, cell, kin, data.pucks[name], p.t_hit, puck_req))
        out.append(h)
    return out


def _actual_hit(data: BagData, robot: str, cell, kin, truth: Series, t_hit: float, puck_req) -> dict:
    """The closest approach of puck and paddle within t_hit ± HIT_WINDOW (the sample nearest
    t_hit without joint states); empty when the puck's ground truth has no sample there."""
    sel = _window(truth, t_hit)
    if not sel.any():
        return {}
    ts, puck = truth.t[sel], truth.v[sel, :2]
    js = data.joints.get(robot)
    h = {}
    if js is not None and len(js.t):
        b, R = cell.base_pose(robot)
        paddle = np.array(
            [
                b[:2] + R[:2, :2] @ kin.forward(qq)[:2] if np.all(np.isfinite(qq)) else (np.nan, np.nan)
                for qq in _interp(js, ts, (0, 1, 2))
            ]
        )
        dist = np.linalg.norm(puck - paddle, axis=1)
        k = int(np.nanargmin(dist)) if np.isfinite(dist).any() else int(np.argmin(np.abs(ts - t_hit)))
        h["actual_paddle_xy"] = paddle[k]
    else:
        k = int(np.argmin(np.abs(ts - t_hit)))
    h.update(
        actual_t=float(ts[k]),
        actual_puck_xy=puck[k],
        distance_mm=float(np.linalg.norm(puck[k] - puck_req) * 1e3),
    )
    return h


# ------------------------------------------------------------------------------ Fig. 17
def compute_data(data: BagData, robot: str) -> dict:
    """Planner compute times (ms) per verdict."""
    out: dict = {}
    for p in data.plans.get(robot, []):
        if math.isfinite(p.compute_time_ms):
            out.setdefault(p.verdict, []).append(p.compute_time_ms)
    out.setdefault("execute", [])
    out.setdefault("stop", [])
    return out


# ------------------------------------------------------------------------------ timeline
#: referee counter key (the part before '/') -> timeline lane, by pattern (so renamed or new
#: counters of the same kind still land on their lane); other counters are not drawn (listed).
SCORE_LANES = (
    ("hits", re.compile(r"^hits?$")),
    ("returns", re.compile(r"^returns?(_ok)?$")),
    ("faults", re.compile(r"fault|^outs?$|reach_over|violation")),
    ("rally ends", re.compile(r"^rall(y|ies)_end|^landed$|^resets?$")),
)
#: referee keys that are levels or running totals, not events.
SCORE_GAUGES = re.compile(
    r"^(t|rally_active|rally_length|last_rally_length|max_rally_length|mean_rally_length|"
    r"torque_checked|torque_max_excess|hits_matched|hit_.*|last_event)(/.*)?$"
)
#: last_event kind -> counter key base it increments (for its exact time)
EVENT_KEYS = {
    "hit": "hits",
    "return_ok": "returns",
    "net_fault": "net_faults",
    "out": "outs",
    "reach_over": "reach_overs",
    "rally_end": "rallies_ended",
    "landed": "landed",
    "reset": "resets",
    "throw": "throws",
    "torque_violation": "torque_violations",
}
_LAST_EVENT = re.compile(r"^(\w+)(?: (\w+))? t=([-\d.eE+]+)")
LANES = ("throws", "requests", "plans", "hits", "returns", "faults", "rally ends")


def _int(v: str):
    try:
        return int(v)
    except (TypeError, ValueError):
        return None


def timeline_data(data: BagData) -> dict:
    """Events on lanes: throws/placements of every puck (/sim/<puck>/set_state), hit requests,
    plans (execute spans, stops), and every increase of a referee event counter (parsed
    generically from the /referee/score key/values: ``[<puck>/]<counter>[/<who>]`` integer
    values, ``<puck>/`` the prefix of a puck other than the first, lanes by ``SCORE_LANES``
    patterns; gauges and other counters are listed in ``counters_not_drawn``), timed by
    ``last_event`` when it names that counter, else by the score's stamp. Every event names
    its ``puck`` ("" for requests)."""
    events = _throw_events(data) + [
        {
            "t": q.t_request,
            "lane": "requests",
            "label": "request",
            "who": r,
            "puck": "",
            "detail": f"t_hit {q.t_hit:.3f} s",
        }
        for r in data.robots
        for q in data.requests.get(r, [])
    ]
    plans, stops = _plan_spans(data)
    referee, not_drawn = _score_events(data)
    events = sorted(events + referee, key=lambda e: e["t"])
    return {"events": events, "plans": plans, "stops": stops, "counters_not_drawn": sorted(not_drawn)}


def _throw_events(data: BagData) -> list:
    events = []
    for n, states in data.puck_set_states.items():
        for t, x, y, vx, vy in states:
            speed = math.hypot(vx, vy)
            label = "throw" if speed >= THROW_SPEED else "placement"
            detail = f"({x:.2f}, {y:.2f}) m at {speed:.2f} m/s"
            events.append({"t": t, "lane": "throws", "label": label, "who": "", "puck": n, "detail": detail})
    return events


def _plan_spans(data: BagData) -> tuple[list, list]:
    """(execute plans with their times, stops with their time and reasons) of every robot."""
    plans, stops = [], []
    for r in data.robots:
        for p in data.plans.get(r, []):
            if p.verdict == "execute":
                keys = ("plan_id", "motion_id", "t_start", "t_hit", "t_final")
                plans.append({"robot": r, **{k: getattr(p, k) for k in keys}})
            elif p.verdict == "stop":
                t = p.stamp if math.isfinite(p.stamp) and p.stamp > 0 else p.t_request
                reason = "; ".join(str(x) for x in p.reasons) or "stop"
                stops.append({"robot": r, "plan_id": p.plan_id, "t": t, "reason": reason})
    return plans, stops


def _score_events(data: BagData) -> tuple[list, set]:
    """(an event per increase of a referee counter, the counters that rose but have no lane)."""
    events, prev, not_drawn = [], {}, set()
    prefixed = {f"{n}/": n for n in data.puck_names[1:]}
    for t, values, _ in data.scores:
        m = _LAST_EVENT.match(values.get("last_event", ""))
        ev_key, ev_t = (EVENT_KEYS.get(m.group(1)), float(m.group(3))) if m else (None, None)
        for key, val in values.items():
            n = _int(val)
            puck = next((pk for pre, pk in prefixed.items() if key.startswith(pre)), FIRST_PUCK)
            counter = key[len(puck) + 1 :] if puck != FIRST_PUCK else key
            if n is None or SCORE_GAUGES.match(counter):
                continue
            before = prev.get(key) or 0
            prev[key] = n
            if n <= before:
                continue
            base, _, who = counter.partition("/")
            lane = next((ln for ln, pat in SCORE_LANES if pat.search(base)), None)
            if lane is None:
                not_drawn.add(base)
                continue
            tt = ev_t if (ev_key == base and ev_t is not None) else t
            for _ in range(min(n - before, 50)):
                events.append({"t": tt, "lane": lane, "label": base, "who": who, "puck": puck, "detail": key})
    return events, not_drawn


def sim_span(data: BagData) -> tuple[float, float]:
    """(first, last) stamp over the 1 kHz series (s)."""
    ts = [s.t for s in [*data.pucks.values(), *data.joints.values(), *data.effort.values()] if len(s.t)]
    if not ts:
        return (math.nan, math.nan)
    return (float(min(t[0] for t in ts)), float(max(t[-1] for t in ts)))

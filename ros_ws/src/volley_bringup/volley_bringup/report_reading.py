"""Reading a bag for ``volley report``: :func:`read_bag` decodes (with
:class:`bags.BagReader`) the topics the figures need into a :class:`BagData`, every time
the message's header stamp (sim time, s); the rules are in ``report_data``'s docstring."""

from __future__ import annotations

import math
import time
from typing import Callable

import numpy as np

from volley_common import feasibility
from volley_common.node_runtime import stamp_ns

from .bags import BagError, BagReader
from .report_records import (
    FIRST_PUCK,
    ROBOTS,
    SCORE,
    SET_STATE,
    TRUTH,
    BagData,
    Plan,
    Prediction,
    ReportError,
    Series,
    Trajectory,
    prediction_topic,
    puck_names,
)

TYPES = {
    TRUTH: "nav_msgs/msg/Odometry",
    SET_STATE: "nav_msgs/msg/Odometry",
    "truth": "nav_msgs/msg/Odometry",
    "set_state": "nav_msgs/msg/Odometry",
    SCORE: "diagnostic_msgs/msg/DiagnosticArray",
    "joint_states": "sensor_msgs/msg/JointState",
    "effort_command": "sensor_msgs/msg/JointState",
    "tracking_error": "sensor_msgs/msg/JointState",
    "joint_trajectory": "trajectory_msgs/msg/JointTrajectory",
    "feasibility": "diagnostic_msgs/msg/DiagnosticArray",
    "hit_request": "trajectory_msgs/msg/MultiDOFJointTrajectory",
    "puck_prediction": "nav_msgs/msg/Path",
}
ROBOT_TOPICS = (
    "joint_states",
    "effort_command",
    "tracking_error",
    "joint_trajectory",
    "feasibility",
    "hit_request",
    "puck_prediction",
)


def _s(stamp) -> float:
    return stamp_ns(stamp) * 1e-9


def _skip(skipped: dict, key: str) -> None:
    skipped[key] = skipped.get(key, 0) + 1


def _order(names, robot: str) -> list[int]:
    want = [f"{robot}_joint_{j}" for j in (1, 2, 3)]
    names = list(names)
    if sorted(names) != sorted(want):
        raise ValueError(f"name: {names}, expected {want}")
    return [names.index(n) for n in want]


def _vec(values, order, field_name: str) -> list:
    v = list(values)
    if len(v) != 3:
        raise ValueError(f"{field_name}: {len(v)} values, expected 3")
    out = [float(v[i]) for i in order]
    if not all(math.isfinite(x) for x in out):
        raise ValueError(f"{field_name}: NaN or inf")
    return out


def parse_plan(robot: str, stamp: float, index: int, values: dict) -> Plan:
    """A feasibility status's key/values as a :class:`Plan` (the contract's rules:
    volley_common.feasibility.decode); ValueError naming the key."""
    r = feasibility.decode(values)
    bounds = None
    if r.bounds is not None:
        bounds = {k: v for k in ("t", "lo", "hi", "e", "ed") if (v := getattr(r.bounds, k)) is not None}
    return Plan(
        robot,
        stamp,
        index,
        dict(values),
        r.plan_id,
        str(r.verdict),
        r.motion_id,
        r.bound_method,
        r.compute_time_ms,
        r.t_request,
        r.t_start,
        r.t_hit,
        r.t_final,
        r.min_margin,
        r.reasons,
        bounds,
    )


def read_bag(path, robots=None, progress: Callable[[int, int], None] | None = None) -> BagData:
    """Read what the figures need from the bag at ``path`` (``report_data``'s docstring).
    ``robots``: default every robot with a ``/<robot>/`` topic in the bag; ``progress(done,
    total)`` is called now and then while reading."""
    t0 = time.perf_counter()
    try:
        reader = BagReader(path)
    except BagError as err:
        raise ReportError(str(err)) from None
    with reader:
        topics = reader.topics
        if robots is None:
            robots = [r for r in ROBOTS if any(t.startswith(f"/{r}/") for t in topics)]
        data = BagData(reader.path, dict(topics), list(robots), puck_names=puck_names([TRUTH, *topics]))
        wanted = _wanted_topics(data)
        for topic, (mt, _) in topics.items():
            if topic in wanted and mt != TYPES.get(wanted[topic][1], TYPES.get(topic)):
                data.wrong_type[topic] = mt
        buf = _read_messages(reader, data, {t: w for t, w in wanted.items() if t not in data.wrong_type}, progress)
    _finish(data, buf)
    data.read_seconds = time.perf_counter() - t0
    return data


def _wanted_topics(data: BagData) -> dict:
    """Topic -> (robot, kind, puck) of every topic the figures read for the bag's robots and pucks."""
    wanted = {SCORE: (None, "score", None)}
    for n in data.puck_names:
        wanted[f"/sim/{n}/ground_truth"] = (None, "truth", n)
        wanted[f"/sim/{n}/set_state"] = (None, "set_state", n)
    for r in data.robots:
        for k in ROBOT_TOPICS:
            wanted[f"/{r}/{k}"] = (r, k, FIRST_PUCK if k == "puck_prediction" else None)
        for n in data.puck_names[1:]:
            wanted[prediction_topic(r, n)] = (r, "puck_prediction", n)
            wanted[f"/{r}/{n}/hit_request"] = (r, "hit_request", n)  # juggling: a topic per puck
    return wanted


def _read_messages(reader: BagReader, data: BagData, wanted: dict, progress) -> dict:
    """Decode every message of ``wanted`` into ``data``; returns the 1 kHz series' samples
    by (kind, robot or puck) for :func:`_finish`. Unusable messages are counted in ``data.skipped``."""
    from volley_common.hit_request import HitRequestError, from_msg

    total = reader.count(wanted)
    buf: dict = {}
    done, last = 0, time.perf_counter()
    if progress:
        progress(0, total)
    for m in reader.messages(wanted):
        done += 1
        if progress and done % 2000 == 0 and time.perf_counter() - last > 1.0:
            last = time.perf_counter()
            progress(done, total)
        if m.error is not None:  # a corrupt message: count it, go on
            _skip(data.skipped, f"{m.topic}: CDR ({type(m.error).__name__})")
            continue
        robot, kind, puck = wanted[m.topic]
        try:
            _take(data, buf, robot, kind, puck, m.msg, from_msg)
        except (ValueError, HitRequestError) as err:
            _skip(data.skipped, f"{m.topic}: {err}")
    if progress:
        progress(done, total)
    data.messages = done
    return buf


def _take(data: BagData, buf: dict, robot, kind: str, puck, msg, from_msg) -> None:
    if kind in ("truth", "set_state"):
        pp, tw = msg.pose.pose.position, msg.twist.twist.linear
        row = (pp.x, pp.y, tw.x, tw.y)
        if not all(math.isfinite(v) for v in row):
            raise ValueError("pose/twist: NaN or inf")
        t, v = buf.setdefault((kind, puck), ([], []))
        t.append(_s(msg.header.stamp))
        v.append(row)
    elif kind == "score":
        for st in msg.status:
            data.scores.append((_s(msg.header.stamp), {kv.key: kv.value for kv in st.values}, st.message))
    elif kind in ("joint_states", "effort_command", "tracking_error"):
        order = _order(msg.name, robot)
        if kind == "effort_command":
            row = _vec(msg.effort, order, "effort")
        else:
            row = _vec(msg.position, order, "position") + _vec(msg.velocity, order, "velocity")
        t, v = buf.setdefault((kind, robot), ([], []))
        t.append(_s(msg.header.stamp))
        v.append(row)
    elif kind == "joint_trajectory":
        order = _order(msg.joint_names, robot)
        if not msg.points:
            raise ValueError("points: empty")
        start = _s(msg.header.stamp)
        ts = np.array([start + stamp_ns(pt.time_from_start) * 1e-9 for pt in msg.points])
        q = np.array([_vec(pt.positions, order, f"points[{i}].positions") for i, pt in enumerate(msg.points)])
        data.trajectories.setdefault(robot, []).append(Trajectory(robot, start, ts, q))
    elif kind == "feasibility":
        for st in msg.status:
            if not st.name.endswith("deformation_planner"):
                continue
            plans = data.plans.setdefault(robot, [])
            plans.append(parse_plan(robot, _s(msg.header.stamp), len(plans), {kv.key: kv.value for kv in st.values}))
    elif kind == "hit_request":
        data.requests.setdefault(robot, []).append(from_msg(msg, robot, puck or FIRST_PUCK))
    elif kind == "puck_prediction":
        if msg.header.frame_id != "table":
            raise ValueError(f"header.frame_id: {msg.header.frame_id!r}, expected 'table'")
        ts = np.array([_s(ps.header.stamp) for ps in msg.poses], float)
        xy = np.array([(ps.pose.position.x, ps.pose.position.y) for ps in msg.poses], float).reshape(-1, 2)
        data.puck_predictions.setdefault((robot, puck), []).append(
            Prediction(robot, _s(msg.header.stamp), ts, xy, puck)
        )
        if puck == FIRST_PUCK:
            data.predictions[robot] = data.puck_predictions[(robot, puck)]


def _finish(data: BagData, buf: dict) -> None:
    for n in data.puck_names:
        if ("truth", n) in buf:
            data.pucks[n] = Series.build(*buf[("truth", n)], 4)
        if ("set_state", n) in buf:
            s = Series.build(*buf[("set_state", n)], 4)
            data.puck_set_states[n] = [(float(t), *map(float, v)) for t, v in zip(s.t, s.v)]
    data.puck = data.pucks.get(FIRST_PUCK)
    data.set_states = data.puck_set_states.get(FIRST_PUCK, [])
    for (kind, robot), (t, v) in ((k, v) for k, v in buf.items() if k[0] not in ("truth", "set_state")):
        target = {"joint_states": data.joints, "effort_command": data.effort, "tracking_error": data.tracking}[kind]
        target[robot] = Series.build(t, v, 3 if kind == "effort_command" else 6)
    data.scores.sort(key=lambda s: s[0])
    for reqs in data.requests.values():  # several request topics (one per puck): in request order
        reqs.sort(key=lambda r: r.t_request)
    for r, plans in data.plans.items():
        motion_starts(plans)


def motion_starts(plans: list) -> None:
    """The motion start of each execute plan (``report_data``'s docstring; OnlinePlanner.decide)."""
    prev = None
    for p in plans:
        if p.verdict != "execute":
            continue
        now = p.t_request if math.isfinite(p.t_request) else p.t_start
        if prev is not None and now <= prev.t_final and p.t_start < prev.t_hit:
            p.motion_start = prev.motion_start
        else:
            p.motion_start = p.t_start
        prev = p

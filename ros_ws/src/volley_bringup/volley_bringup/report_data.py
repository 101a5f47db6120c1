"""The data behind ``volley report`` (issue #7): read a bag of the cell and compute each figure's
series. No plotting and no rclpy node here; ``report.py`` draws what these functions return.

Reading (:func:`read_bag`): rosbags' rosbag2 Reader; each message is decoded with rosbags'
Jazzy typestore (``deserialize_cdr``) or, for a type whose CDR rosbags rejects, with rclpy's
own type support from then on (rmw_fastrtps pads after an empty sequence of 8-byte elements,
e.g. a JointState without positions -- every effort_command -- which rosbags does not; see
``bags.decode_cdr``). Every time is the message's header stamp (sim time, seconds): the
bag's log times are receive times (wall clock by default, ``bag_recorder``) and are ignored.

Figures and the topics they need (``<r>`` = each robot found in the bag; ``<p>`` = each puck
found in the bag, the ``<p>`` of every ``/sim/<p>/ground_truth``, ``puck`` first, then the
others sorted):

=========  ==================================================  ============================================
figure     needs                                               what (paper)
=========  ==================================================  ============================================
hits       /<r>/feasibility, /<r>/joint_trajectory             task-space path per hit, original vs deformed
                                                               (Fig. 8); uses /<r>/joint_states and
                                                               /<r>/hit_request when present
torques    /<r>/effort_command, /<r>/feasibility               commanded torques vs the certified enclosure
                                                               per interval (Figs. 14-16)
tracking   /<r>/tracking_error, /<r>/feasibility               |e|, |ė| vs the certified bounds (eq. 30)
puck       /sim/puck/ground_truth, /<r>/puck_prediction        predicted vs actual path of every puck, hit
                                                               points (uses /sim/<p>/ground_truth,
                                                               /<r>/<p>/puck_prediction for the pucks after
                                                               the first, /<r>/hit_request, /<r>/joint_states)
compute    /<r>/feasibility                                    planner compute times (Fig. 17)
timeline   /sim/puck/set_state, /referee/score                 throws, requests, plans, hits, returns, faults
                                                               (uses /sim/<p>/set_state: every puck's throws)
=========  ==================================================  ============================================

A per-robot figure is made for the robots that have its topics (the others are named in the
figure's notes); a figure none of whose robots (or whose global topics) are in the bag is
*missing*: ``volley report`` still makes every other figure and then exits with code 1
naming the missing topics.

Rules shared with the referee (volley_sim.referee, "Torque check"): a later ``execute`` plan
replaces the earlier one from its t_start on (a ``stop`` publishes no motion); a sample
stamped t in [t_start, t_final] of the plan in force is checked against the interval of the
plan's ``bounds.t`` edges containing t (on an edge: the later interval; the last edge belongs
to the last interval).

Fig. 8's original motion: the motion database's stored motion ``motion_id`` re-timed as
Algorithm 1 does (volley_planner.algorithm1.algorithm1, "Timing"): phase 1, [0, t_h^o], affinely onto
[motion start, t_hit], phase 2, [t_h^o, t_f^o], onto [t_hit, t_final]. The motion start is
t_start for a swing from rest, or -- re-deformation mid-motion -- the motion start of the
previous executed plan when this plan starts before that plan's hit and while it is still
running (online_planner.OnlinePlanner.decide; the request time stands for the planner's
"now"). The deformed path is the forward kinematics of the published joint_trajectory
positions, the actual one that of the joint states; all in the robot's base frame
(x, y, φ), the right arm in its own mirrored base frame with the same database.

The actual hit (puck figure) is the closest approach: within t_hit ± ``HIT_WINDOW`` the
ground-truth sample at which the puck centre is nearest to the measured paddle centre
(forward kinematics of the joint states in the table frame). The requested hit point is the
puck centre touching the requested paddle pose's face: paddle centre + (puck radius +
paddle half thickness) · face normal (strategy.puck_position_at_hit). With several pucks a
hit request belongs to the puck whose ground truth passes
nearest to the requested hit point within t_hit ± ``HIT_WINDOW`` (:func:`hit_puck`), and its
actual hit is looked for on that puck's ground truth (bags recorded before the per-puck
``/<robot>/<puck>/hit_request`` topics have every request on ``/<robot>/hit_request``).

Several pucks: ``BagData.puck``, ``predictions`` (robot -> list) and ``set_states`` stay the
first puck's; ``pucks`` (name -> Series), ``puck_predictions`` ((robot, puck) -> list) and
``puck_set_states`` (name -> list) hold every puck's, the first included.
"""

from __future__ import annotations

import math
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from volley_common import feasibility
from volley_common.node_runtime import stamp_ns

from .bags import CdrDecoder

ROBOTS = ("left", "right")
FIRST_PUCK = "puck"
TRUTH = "/sim/puck/ground_truth"
SET_STATE = "/sim/puck/set_state"
PUCK_TRUTH = re.compile(r"/sim/([a-z][a-z0-9_]*)/ground_truth")
SCORE = "/referee/score"
HIT_WINDOW = 0.05  # s either side of t_hit searched for the actual hit
THROW_SPEED = 0.05  # m/s: a set_state at least this fast is a throw, else a placement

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

#: figure -> (global topics needed, per-robot topic kinds needed); see the module docstring.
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


def _s(stamp) -> float:
    return stamp_ns(stamp) * 1e-9


# ------------------------------------------------------------------------------ decoding
# ------------------------------------------------------------------------------ records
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
    """Read what the figures need from the bag at ``path`` (module docstring). ``robots``:
    default every robot with a ``/<robot>/`` topic in the bag; ``progress(done, total)`` is
    called now and then while reading."""
    from rosbags.rosbag2 import Reader
    from volley_common.hit_request import HitRequestError, from_msg

    p = Path(path)
    if not p.exists():
        raise ReportError(f"bag {p}: no such file or directory")
    if not (p / "metadata.yaml").is_file():
        raise ReportError(f"bag {p}: no metadata.yaml (not a rosbag2 bag, or a recording that was not finalised)")
    try:
        reader = Reader(p)
        reader.open()
    except Exception as err:  # noqa: BLE001 - rosbags raises several kinds for a broken bag
        raise ReportError(f"bag {p}: cannot be read ({type(err).__name__}: {err})") from None
    t0 = time.perf_counter()
    try:
        topics = {}
        for c in reader.connections:
            mt, n = topics.get(c.topic, (c.msgtype, 0))
            topics[c.topic] = (mt, n + int(c.msgcount))
        if robots is None:
            robots = [r for r in ROBOTS if any(t.startswith(f"/{r}/") for t in topics)]
        data = BagData(p, topics, list(robots), puck_names=puck_names([TRUTH, *topics]))
        wanted = {SCORE: (None, "score", None)}  # topic -> (robot, kind, puck)
        for n in data.puck_names:
            wanted[f"/sim/{n}/ground_truth"] = (None, "truth", n)
            wanted[f"/sim/{n}/set_state"] = (None, "set_state", n)
        for r in data.robots:
            for k in ROBOT_TOPICS:
                wanted[f"/{r}/{k}"] = (r, k, FIRST_PUCK if k == "puck_prediction" else None)
            for n in data.puck_names[1:]:
                wanted[prediction_topic(r, n)] = (r, "puck_prediction", n)
                wanted[f"/{r}/{n}/hit_request"] = (r, "hit_request", n)  # juggling: a topic per puck
        for topic, (mt, _) in topics.items():
            if topic in wanted:
                kind = wanted[topic][1]
                expect = TYPES.get(kind, TYPES.get(topic))
                if mt != expect:
                    data.wrong_type[topic] = mt
        use = [c for c in reader.connections if c.topic in wanted and c.topic not in data.wrong_type]
        total = sum(int(c.msgcount) for c in use)
        dec = CdrDecoder()
        buf: dict = {}
        done, last = 0, time.perf_counter()
        if progress:
            progress(0, total)
        for conn, _, raw in reader.messages(connections=use):
            done += 1
            if progress and done % 2000 == 0 and time.perf_counter() - last > 1.0:
                last = time.perf_counter()
                progress(done, total)
            robot, kind, puck = wanted[conn.topic]
            try:
                msg = dec(raw, conn.msgtype)
            except Exception as err:  # noqa: BLE001 - a corrupt message: count it, go on
                _skip(data.skipped, f"{conn.topic}: CDR ({type(err).__name__})")
                continue
            try:
                _take(data, buf, robot, kind, puck, msg, from_msg)
            except (ValueError, HitRequestError) as err:
                _skip(data.skipped, f"{conn.topic}: {err}")
        if progress:
            progress(done, total)
        data.messages = done
    finally:
        reader.close()
    _finish(data, buf)
    data.read_seconds = time.perf_counter() - t0
    return data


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
        _motion_starts(plans)


def _motion_starts(plans: list) -> None:
    """The motion start of each execute plan (module docstring; OnlinePlanner.decide)."""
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


# ------------------------------------------------------------------------------ plans in force
def executed(data: BagData, robot: str) -> list:
    return [p for p in data.plans.get(robot, []) if p.verdict == "execute" and p.bounds is not None]


def assign_plans(t: np.ndarray, plans: list) -> np.ndarray:
    """Index into ``plans`` (receipt order) of the plan in force at each time, -1 if none
    (feasibility.plans_in_force); after its t_final a plan certifies nothing: -1 there too."""
    idx = feasibility.plans_in_force(t, np.array([p.t_start for p in plans]))
    ends = np.array([p.t_final for p in plans] + [-math.inf])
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


def _request_for(data: BagData, p: Plan):
    reqs = [r for r in data.requests.get(p.robot, []) if abs(r.t_hit - p.t_hit) < 1e-6]
    if not reqs:
        return None
    close = [r for r in reqs if abs(r.t_request - p.t_request) < 1e-6]
    return (close or reqs)[-1]


def _trajectory_for(data: BagData, p: Plan):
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
        tr = _trajectory_for(data, p)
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
        req = _request_for(data, p)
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
    from volley_planner.strategy.impact_model import paddle_from_task

    truth = data.puck
    d = {
        "actual": {"t": truth.t, "xy": truth.v[:, :2]},
        "pucks": {n: {"t": s.t, "xy": s.v[:, :2]} for n, s in data.pucks.items()},
        "predictions": [],
        "hits": [],
    }
    for r in robots:
        for n, s in data.pucks.items():
            for pr in data.puck_predictions.get((r, n), []):
                err = np.linalg.norm(pr.xy - _interp(s, pr.t, (0, 1)), axis=1) * 1e3 if pr.t.size else np.zeros(0)
                d["predictions"].append(
                    {"robot": r, "puck": n, "stamp": pr.stamp, "t": pr.t, "xy": pr.xy, "error_mm": err}
                )
    standoff = float(cell.params["puck"]["radius"]) + float(cell.params["arm"]["paddle_half_size"][1])
    kin = cell.kinematics()
    for r in robots:
        plans = executed(data, r)
        for i, p in enumerate(plans):
            if superseded(plans, i):
                continue
            req = _request_for(data, p)
            if req is None:
                tr = _trajectory_for(data, p)
                if tr is None:
                    continue
                x_h = kin.forward(tr.q[int(np.argmin(np.abs(tr.t - p.t_hit)))])
                xd_h = np.zeros(3)
            else:
                x_h, xd_h = req.x, req.xd
            pad = paddle_from_task(cell, r, x_h, xd_h)
            puck_req = np.array([pad.x, pad.y]) + standoff * pad.normal
            name = hit_puck(data, p.t_hit, puck_req)
            truth = data.pucks[name]
            h = {
                "robot": r,
                "plan_id": p.plan_id,
                "puck": name,
                "t_hit": p.t_hit,
                "requested_paddle_xy": np.array([pad.x, pad.y]),
                "requested_puck_xy": puck_req,
            }
            sel = _window(truth, p.t_hit)
            js = data.joints.get(r)
            if sel.any():
                ts = truth.t[sel]
                puck = truth.v[sel, :2]
                if js is not None and len(js.t):
                    q = _interp(js, ts, (0, 1, 2))
                    b, R = cell.base_pose(r)
                    paddle = np.array(
                        [
                            b[:2] + R[:2, :2] @ kin.forward(qq)[:2] if np.all(np.isfinite(qq)) else (np.nan, np.nan)
                            for qq in q
                        ]
                    )
                    dist = np.linalg.norm(puck - paddle, axis=1)
                    k = int(np.nanargmin(dist)) if np.isfinite(dist).any() else int(np.argmin(np.abs(ts - p.t_hit)))
                    h["actual_paddle_xy"] = paddle[k]
                else:
                    k = int(np.argmin(np.abs(ts - p.t_hit)))
                h.update(
                    actual_t=float(ts[k]),
                    actual_puck_xy=puck[k],
                    distance_mm=float(np.linalg.norm(puck[k] - puck_req) * 1e3),
                )
            d["hits"].append(h)
    return d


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
    events = []
    for n, states in data.puck_set_states.items():
        for t, x, y, vx, vy in states:
            speed = math.hypot(vx, vy)
            events.append(
                {
                    "t": t,
                    "lane": "throws",
                    "label": "throw" if speed >= THROW_SPEED else "placement",
                    "who": "",
                    "puck": n,
                    "detail": f"({x:.2f}, {y:.2f}) m at {speed:.2f} m/s",
                }
            )
    for r in data.robots:
        for q in data.requests.get(r, []):
            events.append(
                {
                    "t": q.t_request,
                    "lane": "requests",
                    "label": "request",
                    "who": r,
                    "puck": "",
                    "detail": f"t_hit {q.t_hit:.3f} s",
                }
            )
    plans, stops = [], []
    for r in data.robots:
        for p in data.plans.get(r, []):
            if p.verdict == "execute":
                plans.append(
                    {
                        "robot": r,
                        "plan_id": p.plan_id,
                        "motion_id": p.motion_id,
                        "t_start": p.t_start,
                        "t_hit": p.t_hit,
                        "t_final": p.t_final,
                    }
                )
            elif p.verdict == "stop":
                t = p.stamp if math.isfinite(p.stamp) and p.stamp > 0 else p.t_request
                stops.append(
                    {"robot": r, "plan_id": p.plan_id, "t": t, "reason": "; ".join(str(x) for x in p.reasons) or "stop"}
                )
    prev: dict = {}
    not_drawn: set = set()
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
            before = prev.get(key)
            prev[key] = n
            if before is None:
                before = 0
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
    events.sort(key=lambda e: e["t"])
    return {"events": events, "plans": plans, "stops": stops, "counters_not_drawn": sorted(not_drawn)}


def sim_span(data: BagData) -> tuple[float, float]:
    """(first, last) stamp over the 1 kHz series (s)."""
    ts = [s.t for s in [*data.pucks.values(), *data.joints.values(), *data.effort.values()] if len(s.t)]
    if not ts:
        return (math.nan, math.nan)
    return (float(min(t[0] for t in ts)), float(max(t[-1] for t in ts)))


__all__ = [
    "ALL_FIGURE_TOPICS",
    "BagData",
    "FIGURES",
    "Plan",
    "ReportError",
    "Series",
    "assign_plans",
    "compute_data",
    "hit_puck",
    "hits_data",
    "interval_index",
    "original_path",
    "prediction_topic",
    "puck_data",
    "puck_names",
    "read_bag",
    "timeline_data",
    "torque_data",
    "tracking_data",
]

"""hit_strategy in the cell (issue #5): sim + controllers + mocap tracker (default noise) +
puck_thrower + hit_strategy for the left robot, real processes in lockstep.

For 20 seeded throws: every hit request lies in the robot's reachable region and predicts
the actual puck position at the touch within 5 mm (median); requests are few per throw
(hysteresis); implausible poses are rejected with a warning while the node goes on.

So that the comparison with the ground truth at t_h is not spoilt by the puck meeting the
waiting paddle first (no planner moves it here), this test's cell parks the arms' rest pose
in the top corners (rest_task (0.3, -0.1, π) in the base frame), everything else default."""

from __future__ import annotations

import signal
import threading
import time

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from trajectory_msgs.msg import MultiDOFJointTrajectory

from volley_bringup import cells
from volley_description import load_cell
from volley_description.cell import default_cell_path
from volley_common import hit_request
from volley_perception.flight_predictor import FlightPredictor
from volley_planner.strategy.hit_search import HitStrategy

pytestmark = pytest.mark.timeout(420)
THROWS = 20
PERIOD = 1.0


def ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def feasibility_verdict(plan_id, verdict: str, t_hit, stop_kind: str = "", **extra):
    """The left planner's /left/feasibility DiagnosticArray for one request (the probe plays
    the planner, encoding as it does): ``t_hit`` a float, or a raw string put in its place."""
    import math

    import numpy as np
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from volley_common import feasibility as F

    try:
        t = float(t_hit)
    except ValueError:
        t = math.nan
    t = t if math.isfinite(t) else 1.0  # the other times of a record with a bad t_hit
    rec = F.FeasibilityRecord(
        str(plan_id),
        F.Verdict(verdict),
        F.StopKind(stop_kind) if stop_kind else None,
        motion_id="paper_example",
        compute_time_ms=1.0,
        t_request=t - 0.5,
        t_start=t - 0.4,
        t_hit=t,
        t_final=t + 0.4,
        bounds=F.CertifiedBounds(np.array([t - 0.4, t + 0.4]), -np.ones((1, 3)), np.ones((1, 3))),
    )
    values = dict(F.encode(rec))
    if isinstance(t_hit, str):
        values["t_hit"] = t_hit
    values.update(extra)
    return DiagnosticArray(
        status=[
            DiagnosticStatus(
                level=DiagnosticStatus.OK if verdict == "execute" else DiagnosticStatus.WARN,
                name="left/deformation_planner",
                hardware_id="left",
                values=[KeyValue(key=k, value=v) for k, v in values.items()],
            )
        ]
    )


@pytest.fixture
def parked_cell(tmp_path):
    params = yaml.safe_load(default_cell_path().read_text())
    params["arm"]["rest_task"] = [0.3, -0.1, 3.14159]
    path = tmp_path / "cell_parked.yaml"
    path.write_text(yaml.safe_dump(params))
    return str(path)


def parked_nodes(cell_file: str, period: float, throws: int) -> list:
    """sim, both controllers, the mocap tracker, a scheduled thrower (from 2 s, at the left
    robot, seed 3) and the left hit_strategy, all on the parked cell; no planner."""
    cf = {"cell_file": cell_file}
    sim = cells.sim_node()
    sim.parameters.update(cf)
    ctrls = cells.controller_nodes()
    for c in ctrls:
        c.parameters.update(cf)
    return [
        sim,
        *ctrls,
        cells.cell_node(
            "volley_perception", "mocap_tracker", "mocap_tracker", params_file="mocap_tracker.yaml", parameters=cf
        ),
        cells.cell_node(
            "volley_sim",
            "puck_thrower",
            "puck_thrower",
            params_file="puck_thrower.yaml",
            parameters={
                **cf,
                "mode": "schedule",
                "period": period,
                "first_throw_at": 2.0,
                "max_throws": throws,
                "target": "left",
                "seed": 3,
            },
        ),
        cells.cell_node("volley_planner", "hit_strategy", "hit_strategy", "left", "hit_strategy.yaml", parameters=cf),
    ]


def start_strategy_heard_by(ros_graph, cell_file: str, strategy_params: dict, pub, topic: str) -> None:
    """The parked cell with one throw (after 2 s) and ``strategy_params`` for the strategy;
    returns once the strategy subscribes to the probe's ``pub`` on ``topic``."""
    nodes = parked_nodes(cell_file, period=5.0, throws=1)
    assert nodes[-1].name == "hit_strategy"
    nodes[-1].parameters.update(strategy_params)
    ros_graph.start(nodes)
    ros_graph.wait_for_topics(["/mocap/puck/pose"], timeout=60)
    ros_graph.wait_for_subscribers([pub])


@pytest.mark.slow
def test_hit_requests_predict_the_puck_at_t_h(ros_graph, parked_cell):
    requests, truth, throw_times, lock = [], {}, [], threading.Lock()

    def on_request(m):
        with lock:
            requests.append(hit_request.from_msg(m, "left"))

    def on_throw(m):
        with lock:
            throw_times.append(ns(m.header.stamp) * 1e-9)

    def on_truth(m):
        with lock:
            truth[ns(m.header.stamp)] = (m.pose.pose.position.x, m.pose.pose.position.y)

    node = ros_graph.node
    node.create_subscription(
        MultiDOFJointTrajectory,
        "/left/hit_request",
        on_request,
        QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE),
    )
    node.create_subscription(
        Odometry, "/sim/puck/set_state", on_throw, QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    )
    node.create_subscription(
        Odometry, "/sim/puck/ground_truth", on_truth, QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
    )
    ros_graph.start(parked_nodes(parked_cell, period=PERIOD, throws=THROWS))
    ros_graph.wait_for_topics(["/mocap/puck/pose", "/left/hit_request"], timeout=60)

    # A few implausible poses straight into the strategy: off the table, NaN, time reversal,
    # far in the future. The first two are stamped 1 s ahead of the sim: after every real
    # frame so far and within max_future (5 s), so only their position is wrong.
    bad = node.create_publisher(PoseStamped, "/mocap/puck/pose", qos_profile_sensor_data)
    # discovery, real frames before the time-reversed one, and the strategy's clock running
    # (before its first /clock no stamp can be judged ahead: FutureStamps lets it pass)
    deadline = time.monotonic() + 60
    while True:
        with lock:
            latest = max(truth, default=0)
        if latest >= 500_000_000:
            break
        assert time.monotonic() < deadline, f"sim reached only {latest / 1e9:.2f} s"
        time.sleep(0.1)
    time.sleep(1.0)
    with lock:
        ahead_ns = max(truth) + 1_000_000_000
    for x, y, stamp_ns, field in (
        (5.0, 0.5, ahead_ns, "pose.position"),
        (float("nan"), 0.5, ahead_ns, "pose.x"),
        (0.0, 0.5, 1, "capture_time"),
        (0.0, 0.5, 10**15, "header.stamp"),
    ):
        m = PoseStamped()
        m.header.frame_id = "table"
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        m.pose.position.x, m.pose.position.y, m.pose.orientation.w = x, y, 1.0
        # best effort (sensor data): a busy strategy's short queue can drop one among the
        # tracker's frames (a loaded CI run lost the third), so send it again until rejected
        for _ in range(10):
            bad.publish(m)
            if ros_graph.group.wait_for_output("left/hit_strategy", f"rejected /mocap/puck/pose: {field}", 1.0):
                break

    end_ns = int((2.0 + PERIOD * THROWS + 0.8) * 1e9)  # past the last throw's hit
    # ~23 s of sim time: 180 s of wall time were too few on a loaded host (RTF 0.09 in one run)
    deadline = time.monotonic() + 330
    while True:
        with lock:
            latest = max(truth) if truth else 0
        if latest >= end_ns:
            break
        assert time.monotonic() < deadline, f"sim reached only {latest / 1e9:.2f} s"
        time.sleep(0.2)
    with lock:
        reqs, gt, throws = list(requests), dict(truth), sorted(throw_times)

    cell = load_cell(parked_cell)
    strategy = HitStrategy(cell, "left", predictor=FlightPredictor(cell))
    # Group the requests by throw (the latest /sim/puck/set_state before the request) and keep
    # the first hit window of each: without a planner the puck flies on past t_h, bounces off
    # the side board and comes back for a second window that a playing robot never sees.
    # The thrower follows the ground-truth stamps, so its schedule is exact in sim time; the
    # set_state messages the probe heard must agree (the first ones can be missed while the
    # probe's subscription is still being discovered).
    schedule = [2.0 + k * PERIOD for k in range(THROWS)]
    # (a throw may come a few steps late when the thrower lost ground truth under load; the
    # schedule itself does not drift)
    # (a stalled thrower loses the ground-truth samples around a due throw and throws on the
    # next one it sees: a clean-clone CI run's throw came more than 20 ms late)
    off = [round(t, 3) for t in throws if min(abs(t - s) for s in schedule) >= 0.1]
    assert len(throws) >= THROWS - 2 and not off, f"{len(throws)} throws heard; off the schedule: {off}"
    throws = schedule
    by_throw: dict[int, list] = {}
    for r in reqs:
        k = int(np.searchsorted(throws, r.t_request, side="right")) - 1
        if k >= 0:
            by_throw.setdefault(k, []).append(r)
    for k, rs in by_throw.items():
        first_t_h = rs[0].t_hit
        by_throw[k] = [r for r in rs if r.t_hit <= first_t_h + 0.05 and r.t_request < first_t_h]
    first_err, last_err, counts = [], [], []
    for k, rs in sorted(by_throw.items()):
        counts.append(len(rs))
        # the request is for the middle of the soft contact (strategy.shift after the touch)
        for r in rs:
            assert strategy.region.ik(r.x[None, :])[1][0], f"throw {k}: unreachable hit pose {r.x}"
            assert strategy.region.contains(strategy.puck_position_at_hit(r.x - r.xd * strategy.shift)[None, :])[0]
        for r, errs in ((rs[0], first_err), (rs[-1], last_err)):
            t_ns = int(round((r.t_hit - strategy.shift) * 1e3)) * 1_000_000
            errs.append(np.hypot(*(strategy.puck_position_at_hit(r.x - r.xd * strategy.shift) - np.array(gt[t_ns]))))
    for (k, rs), e in zip(sorted(by_throw.items()), last_err):
        print(
            f"throw {k}: {len(rs)} requests at t = {[round(r.t_request, 3) for r in rs]} for t_h = "
            f"{sorted({round(r.t_hit, 3) for r in rs})}, last error {1e3 * e:.2f} mm"
        )
    first_err, last_err = 1e3 * np.array(first_err), 1e3 * np.array(last_err)
    print(
        f"\n{len(by_throw)} of {THROWS} throws got hit requests ({sum(counts)} requests, {np.mean(counts):.1f} "
        f"per throw); puck at t_h vs ground truth [mm]: last request median {np.median(last_err):.2f} "
        f"max {last_err.max():.2f}; first request median {np.median(first_err):.2f} max {first_err.max():.2f}"
    )
    assert 18 <= len(by_throw) <= THROWS
    assert np.median(last_err) <= 5.0
    # hysteresis: no replanning storm -- updates at most one per min_interval (40 ms) from the
    # first request until freeze_lead (80 ms) before the hit, i.e. <= 15 for the ~0.6 s leads
    # here; a new commitment (the committed hit time no longer works, or a new track) is not
    # rate-limited, so a longer lead allows 3 + its own count. (The flat 15 failed a
    # clean-clone run: a throw 24 ms late, with 0.84-0.93 s of lead and a request of the track
    # before it, got 16. The lead-based bound alone failed another: a stalled strategy's first
    # request of a throw came 0.14 s before the hit, and 8 followed.)
    min_interval, freeze_lead = 0.04, 0.08  # hit_strategy.yaml
    for k, rs in sorted(by_throw.items()):
        allowed = max(15, 3 + int((rs[0].t_hit - freeze_lead - rs[0].t_request) / min_interval))
        assert len(rs) <= allowed, (
            f"throw {k}: {len(rs)} requests in {rs[0].t_hit - rs[0].t_request:.3f} s of lead (at most {allowed})"
        )
    assert np.mean(counts) <= 10
    out = "\n".join(ros_graph.group.output("left/hit_strategy"))
    for field in ("pose.position", "pose.x", "capture_time", "header.stamp"):
        assert f"rejected /mocap/puck/pose: {field}" in out, out[-2000:]


@pytest.mark.parametrize("stop_kind", ["infeasible", "compute_budget"])
def test_a_request_the_planner_could_not_certify_is_replaced_by_another_hit(ros_graph, parked_cell, stop_kind):
    """/left/feasibility 'stop' for the request's t_hit, with a stop_kind that leaves the hit
    unserved (infeasible; compute_budget: the planner does not retry by itself, and the filter
    alone would re-send only once the prediction moved): the strategy avoids that hit and
    issues another one for the same throw, away from it (another hit time or return:
    strategy.RequestFilter.planner_stopped). The probe plays the planner."""
    from diagnostic_msgs.msg import DiagnosticArray

    requests, lock = [], threading.Lock()
    node = ros_graph.node
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    feas = node.create_publisher(DiagnosticArray, "/left/feasibility", reliable)

    def same_hit(r, a):
        """``r`` is ``a`` or one of its small updates: within the strategy's avoid radii
        (avoid_position, avoid_velocity), whatever its hit time."""
        return np.linalg.norm(r.x[:2] - a.x[:2]) < 0.03 and np.linalg.norm(r.xd[:2] - a.xd[:2]) < 0.3

    def on_request(m):
        r = hit_request.from_msg(m, "left")
        with lock:
            requests.append(r)
            refuse = same_hit(r, requests[0])
        # Refuse the first hit, as Algorithm 1 does when it is infeasible -- and its updates:
        # the strategy may update its request before the verdict on the first one arrives,
        # and a verdict on a request it has since replaced is not about its committed hit.
        if refuse:
            feas.publish(feasibility_verdict(1, "stop", r.t_hit, stop_kind, reasons='["|tau| of joint 1 beyond 18.4"]'))

    node.create_subscription(MultiDOFJointTrajectory, "/left/hit_request", on_request, reliable)
    ros_graph.start(parked_nodes(parked_cell, period=5.0, throws=1))
    ros_graph.wait_for_topics(["/mocap/puck/pose"], timeout=60)
    deadline = time.monotonic() + 120
    while True:
        out = "\n".join(ros_graph.group.output("left/hit_strategy"))
        with lock:
            reqs = list(requests)
        if "could not certify 1 before" in out:
            break
        assert time.monotonic() < deadline, f"no new hit after the refusal; requests {len(reqs)}:\n{out[-2000:]}"
        time.sleep(0.2)
    time.sleep(0.5)
    with lock:
        reqs = list(requests)
    assert "the planner could not certify the hit at t=" in out and f", {stop_kind}): choosing another" in out
    a = reqs[0]
    before_hit = [r for r in reqs[1:] if r.t_request < a.t_hit]
    away = [i for i, r in enumerate(before_hit) if not same_hit(r, a)]
    # a replacement away from the refused hit (RequestFilter's avoid_position/velocity); its
    # later updates follow the prediction and may drift back near it (then they are refused
    # too, and avoided as well)
    assert away, f"no request away from the refused hit before its hit time: {before_hit}"


def test_a_stop_for_time_of_an_update_keeps_a_hit_whose_plan_runs(ros_graph, parked_cell):
    """The first request of a hit is executed; its updates stop for time ('compute_budget'):
    the executed plan goes on serving the hit, so the strategy keeps it (no "could not certify",
    its updates stay near the first request) instead of choosing another one. Requests that
    are not updates of the first (a later hit of the same throw) are executed."""
    from diagnostic_msgs.msg import DiagnosticArray

    requests, updates, lock = [], [], threading.Lock()
    node = ros_graph.node
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    feas = node.create_publisher(DiagnosticArray, "/left/feasibility", reliable)

    def on_request(m):
        r = hit_request.from_msg(m, "left")
        with lock:
            requests.append(r)
            n, first = len(requests), requests[0]
            update = n > 1 and r.t_request < first.t_hit and abs(r.t_hit - first.t_hit) < 0.2
            if update:
                updates.append(r)
        verdict, kind = ("stop", "compute_budget") if update else ("execute", "")
        feas.publish(feasibility_verdict(n, verdict, r.t_hit, kind))

    node.create_subscription(MultiDOFJointTrajectory, "/left/hit_request", on_request, reliable)
    ros_graph.start(parked_nodes(parked_cell, period=5.0, throws=1))
    ros_graph.wait_for_topics(["/mocap/puck/pose"], timeout=60)
    deadline = time.monotonic() + 120
    while True:
        with lock:
            n = len(updates)
        if n >= 1:
            break
        assert time.monotonic() < deadline, f"no update of the first request: {len(requests)} requests"
        time.sleep(0.2)
    time.sleep(1.0)  # the verdict on the update, and whatever the strategy does after it
    out = "\n".join(ros_graph.group.output("left/hit_strategy"))
    assert "could not certify" not in out, out[-2000:]
    with lock:
        first, ups = requests[0], list(updates)
    assert all(np.linalg.norm(r.x[:2] - first.x[:2]) < 0.1 for r in ups), (first, ups)


def test_other_pucks_predictions_are_followed_and_bad_ones_rejected(ros_graph, parked_cell):
    """avoid_pucks: the strategy follows the other puck's puck_prediction (Path) from both
    robots; malformed ones (wrong frame, NaN, unordered stamps) are rejected with a warning and
    counted, and the node goes on; a good one is used: the requests' log lines give the
    return's closest approach to it."""
    from nav_msgs.msg import Path

    node = ros_graph.node
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    pub = node.create_publisher(Path, "/right/puck2/puck_prediction", reliable)
    start_strategy_heard_by(ros_graph, parked_cell, {"avoid_pucks": ["puck2"]}, pub, "/right/puck2/puck_prediction")

    def path(frame="table", xy=((1.0, 1.4), (1.05, 1.4)), t=(0.0, 100.0)):
        p = Path()
        p.header.frame_id = frame
        for (x, y), s in zip(xy, t):
            ps = PoseStamped()
            ps.header.frame_id = frame
            ps.header.stamp.sec, ps.header.stamp.nanosec = divmod(int(s * 1e9), 1_000_000_000)
            ps.pose.position.x, ps.pose.position.y, ps.pose.orientation.w = x, y, 1.0
            p.poses.append(ps)
        return p

    pub.publish(path(frame="map"))
    pub.publish(path(xy=((1.0, float("nan")), (1.0, 1.4))))
    pub.publish(path(t=(5.0, 1.0)))
    pub.publish(path())  # parked in the far top corner for 100 s: far from any return
    deadline = time.monotonic() + 120
    while "m from the other pucks" not in "\n".join(ros_graph.group.output("left/hit_strategy")):
        assert time.monotonic() < deadline, "no request that was checked against the other puck"
        time.sleep(0.2)
    ros_graph.stop_node("left/hit_strategy", signal.SIGINT)
    out = "\n".join(ros_graph.group.output("left/hit_strategy"))
    assert "rejected /right/puck2/puck_prediction: header.frame_id 'map'" in out
    assert "rejected /right/puck2/puck_prediction: poses: need at least two finite samples at increasing times" in out
    assert (
        "rejected={'/right/puck2/puck_prediction: header.frame_id': 1, '/right/puck2/puck_prediction: poses': 2}"
    ) in out, out[-1500:]
    assert "Traceback" not in out


def test_the_robots_other_hits_come_from_the_planners_verdicts(ros_graph, parked_cell):
    """hit_spacing: an 'execute' verdict on /left/feasibility for a request this node did not
    send is the robot's hit of another puck (logged, and kept from while possible: the choice
    itself is the unit test's); the verdicts for its own requests are not; a verdict with a
    bad t_hit is rejected and counted. The probe plays the planner."""
    from diagnostic_msgs.msg import DiagnosticArray

    requests, lock = [], threading.Lock()
    node = ros_graph.node
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    feas = node.create_publisher(DiagnosticArray, "/left/feasibility", reliable)

    def verdict(plan_id, t_hit):
        return feasibility_verdict(plan_id, "execute", t_hit)

    def on_request(m):
        r = hit_request.from_msg(m, "left")
        with lock:
            requests.append(r)
            n = len(requests)
        feas.publish(verdict(100 + n, f"{r.t_hit:.9f}"))  # its own requests: executed

    node.create_subscription(MultiDOFJointTrajectory, "/left/hit_request", on_request, reliable)
    start_strategy_heard_by(ros_graph, parked_cell, {"hit_spacing": 0.8}, feas, "/left/feasibility")
    feas.publish(verdict(7, "nan"))
    feas.publish(verdict(8, "soon"))
    feas.publish(verdict(9, "1.900000000"))  # the other puck's hit, before the throw's
    deadline = time.monotonic() + 120
    while True:
        with lock:
            n = len(requests)
        if n >= 2:
            break
        assert time.monotonic() < deadline, "fewer than two hit requests"
        time.sleep(0.2)
    time.sleep(1.0)
    ros_graph.stop_node("left/hit_strategy", signal.SIGINT)
    out = "\n".join(ros_graph.group.output("left/hit_strategy"))
    other = [line for line in out.splitlines() if "for another puck hits at" in line]
    assert len(other) == 1 and "plan 9 for another puck hits at t=1.900 s: new hits keep 0.80 s" in other[0], other
    assert "'feasibility: t_hit': 2" in out, out[-1500:]
    assert "Traceback" not in out

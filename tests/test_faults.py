"""Faults and bad input on a running cell (DESIGN.md §7, issue "Faults and bad input"):
the `human` cell in lockstep, real processes, and one bad message at a time.

A stamp far in the future (volley_common.stamps): one message stamped 1e5 s ahead on each
stamped input of the cell must be rejected by every node that reads it, counted once, and
never become that node's latest time. Before the rule, such a message disabled the
strategy (every real frame "not after the previous one"), stopped the thrower (next throw
scheduled at 1e5 s), made the referee reject every real effort command, and made the
controller count 1e8 missed joint states.
"""

from __future__ import annotations

import json
import os
import re
import signal
import threading
import time

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory

from volley_bringup import cells
from volley_bringup.orchestration import node_command
from volley_common import hit_request
from volley_common.node_runtime import command_qos, stamp_ns, stream_qos
from volley_description import joint_names

pytestmark = pytest.mark.timeout(420)
AHEAD = 1e5  # s
INJECT_AT = 4.0  # s of sim time: after the first throw, before the first return
SIM_TIME = 14.0
RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


class Watch:
    """The probe's view of the run: sim time, throws (set_state stamps) and the strategy's hit
    requests (stamps), each kept with the time it was heard."""

    def __init__(self, node):
        self.lock = threading.Lock()
        self.now_ns = 0
        self.throws: list[int] = []
        self.requests: list[int] = []
        node.create_subscription(Clock, "/clock", self._on_clock, stream_qos())
        node.create_subscription(Odometry, "/sim/puck/set_state", lambda m: self._add(self.throws, m), RELIABLE)
        node.create_subscription(
            MultiDOFJointTrajectory, "/left/hit_request", lambda m: self._add(self.requests, m), RELIABLE
        )

    def _on_clock(self, msg: Clock) -> None:
        with self.lock:
            self.now_ns = max(self.now_ns, stamp_ns(msg.clock))

    def _add(self, into: list, msg) -> None:
        with self.lock:
            into.append(stamp_ns(msg.header.stamp))

    def wait_sim(self, t: float, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while self.now_ns < t * 1e9:
            assert time.monotonic() < deadline, f"sim time {self.now_ns / 1e9:.2f} s, waited for {t} s"
            time.sleep(0.05)


def _future_messages(now_ns: int) -> list[tuple[str, type, object, object]]:
    """(topic, type, QoS, message) stamped AHEAD s after ``now_ns``: one per stamped input."""
    t = now_ns + int(AHEAD * 1e9)
    sec, nsec = divmod(t, 1_000_000_000)

    def stamped(msg, frame=""):
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec
        msg.header.frame_id = frame
        return msg

    pose = stamped(PoseStamped(), "table")
    pose.pose.position.x, pose.pose.position.y, pose.pose.orientation.w = 0.0, 1.2, 1.0
    truth = stamped(Odometry(), "table")
    truth.child_frame_id = "puck"
    truth.pose.pose.position.y, truth.pose.pose.orientation.w = 1.2, 1.0
    names = joint_names("left")
    effort = stamped(JointState(name=names, effort=[0.0, 0.0, 0.0]))
    state = stamped(JointState(name=names, position=[0.0, 0.5, 0.5], velocity=[0.0] * 3, effort=[0.0] * 3))
    req = hit_request.to_msg(
        hit_request.HitRequest("left", t / 1e9, t / 1e9 + 0.5, np.array([0.0, 0.8, 0.0]), np.array([0.0, 1.0, 0.0]))
    )
    return [
        ("/mocap/puck/pose", PoseStamped, qos_profile_sensor_data, pose),
        ("/sim/puck/ground_truth", Odometry, stream_qos(), truth),
        ("/left/effort_command", JointState, command_qos(), effort),
        ("/left/joint_states", JointState, stream_qos(), state),
        ("/left/hit_request", MultiDOFJointTrajectory, RELIABLE, req),
    ]


def _inject(ros_graph, watch: Watch) -> int:
    """Publish each future-stamped message once its subscribers are matched; returns the sim
    time (ns) of the injection."""
    now = watch.now_ns
    pubs = [(ros_graph.node.create_publisher(typ, topic, qos), msg) for topic, typ, qos, msg in _future_messages(now)]
    ros_graph.wait_for_subscribers([p for p, _ in pubs], timeout=30)
    for pub, msg in pubs:
        pub.publish(msg)
    return now


def _all_clean(ros_graph, killed: str = "") -> None:
    """Stop the graph: every process (but the one the test killed) ends cleanly, none with a
    traceback -- no crash."""
    reports = ros_graph.group.stop()
    bad = [r for r in reports if r.name != killed and not r.clean]
    assert not bad, bad
    for name in ros_graph.group.names:
        assert not any("Traceback" in x for x in ros_graph.group.output(name)), name


def _last(lines: list[str], pattern: str) -> re.Match:
    found = [m for m in (re.search(pattern, x) for x in lines) if m]
    assert found, f"no line matching {pattern!r} in:\n" + "\n".join(lines[-20:])
    return found[-1]


@pytest.mark.slow
def test_one_message_stamped_far_ahead_disables_no_node(ros_graph, tmp_path):
    watch = Watch(ros_graph.node)
    summary = tmp_path / "referee.json"
    ros_graph.start(
        cells.cell_nodes(
            "human",
            overrides={"air_table_sim": {"max_sim_time": SIM_TIME}, "referee": {"summary_file": str(summary)}},
        )
    )
    watch.wait_sim(INJECT_AT, timeout=180)
    t_inject = _inject(ros_graph, watch)
    watch.wait_sim(SIM_TIME - 0.1, timeout=240)
    _all_clean(ros_graph)
    out = ros_graph.group.output
    with watch.lock:
        throws = [t for t in watch.throws if t > t_inject]
        requests = [t for t in watch.requests if t_inject < t < t_inject + 1e12]
    assert len(throws) >= 3, watch.throws  # the thrower goes on throwing
    assert requests, watch.requests  # the strategy goes on requesting hits
    s = json.loads(summary.read_text())
    rejected = s["node"]["rejected"]
    for topic in ("/left/effort_command", "/left/joint_states", "/sim/puck/ground_truth", "/left/hit_request"):
        assert rejected.get(f"{topic}: header.stamp") == 1, rejected  # once, not every real message after it
    assert s["torque"]["left"]["checked"] > 1000, s["torque"]["left"]
    assert sum(r["length"] >= 1 for r in s["rallies"]) >= 2, s["rallies"]  # returns after the injection
    ctl = _last(out("left/ct_pd_controller"), r"missed joint states (\d+), resyncs (\d+)")
    assert int(ctl.group(1)) < 50 and int(ctl.group(2)) == 1, ctl.group(0)  # only the first joint state syncs
    planner = "\n".join(out("left/deformation_planner"))
    assert planner.count("rejected hit_request: header.stamp") == 1, planner[-3000:]
    strategy = "\n".join(out("left/hit_strategy"))
    assert "ahead of this node's clock" in strategy, strategy[-3000:]


def test_a_second_sim_on_the_domain_refuses_to_start(ros_graph):
    """One sim per domain: a second air_table_sim sees the first one's /clock (and its name)
    and ends with one FATAL line, exit 2, before it publishes anything."""
    first = cells.sim_node()
    first.parameters["wait_for_controllers"] = 0.0
    ros_graph.start([first])
    ros_graph.wait_for_topics(["/clock"])
    second = cells.sim_node()
    second.parameters["another_sim_check"] = 5.0
    ros_graph.group.start_process("second_sim", node_command(second))
    deadline = time.monotonic() + 60
    while ros_graph.group.poll()["second_sim"] is None:
        assert time.monotonic() < deadline, "the second sim did not stop"
        time.sleep(0.1)
    out = "\n".join(ros_graph.group.output("second_sim"))
    assert ros_graph.group.poll()["second_sim"] == 2, out
    assert "FATAL" in out and "another simulator is on ROS domain" in out and "Traceback" not in out, out
    assert ros_graph.group.poll()["air_table_sim"] is None  # the first one runs on


class ArmWatch:
    """The largest |q| per joint of /left/joint_states, to check no joint limit is reached."""

    def __init__(self, node):
        self.lock = threading.Lock()
        self.q_max = np.zeros(3)
        node.create_subscription(JointState, "/left/joint_states", self._on, stream_qos())

    def _on(self, msg: JointState) -> None:
        with self.lock:
            self.q_max = np.maximum(self.q_max, np.abs(np.asarray(msg.position[:3], float)))


def _swing_in_progress(ros_graph, watch: Watch, timeout: float) -> float:
    """Wait for the left controller to run an accepted trajectory mid-way; returns its middle."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        lines = ros_graph.group.output("left/ct_pd_controller")
        found = [re.search(r"accepted trajectory: \d+ points from t=([\d.]+) s to ([\d.]+) s", x) for x in lines]
        found = [m for m in found if m]
        if found:
            a, b = (float(v) for v in found[-1].groups())
            mid = 0.5 * (a + b)
            if watch.now_ns < mid * 1e9 and b - a > 0.2:
                watch.wait_sim(mid, timeout=60)
                return mid
        time.sleep(0.05)
    raise AssertionError("no swing of the left robot to interrupt")


@pytest.mark.slow
def test_a_controller_killed_mid_swing_and_restarted(ros_graph, tmp_path):
    """kill -9 of the left controller in the middle of a swing, then the same command again
    (a respawn): the sim brakes the arm (no joint limit reached), the restarted controller
    synchronises and says so on trajectory_status; the planner drops the plan that was
    running and the referee does not audit the restarted controller against it (0
    violations); the robot returns throws again."""
    watch, arm = Watch(ros_graph.node), ArmWatch(ros_graph.node)
    summary = tmp_path / "referee.json"
    nodes = cells.cell_nodes(
        "human", overrides={"air_table_sim": {"max_sim_time": 24.0}, "referee": {"summary_file": str(summary)}}
    )
    ctl = next(n for n in nodes if n.label == "left/ct_pd_controller")
    ros_graph.start(nodes)
    t_kill = _swing_in_progress(ros_graph, watch, timeout=240)
    os.kill(ros_graph.group.pid("left/ct_pd_controller"), signal.SIGKILL)
    ros_graph.group.start_process("left/ct_pd_controller (respawned)", node_command(ctl))
    assert ros_graph.group.wait_for_output("left/ct_pd_controller (respawned)", "synchronised at", 60)
    watch.wait_sim(23.9, timeout=300)
    _all_clean(ros_graph, killed="left/ct_pd_controller")
    s = json.loads(summary.read_text())
    torque = s["torque"]["left"]
    assert torque["violations"] == 0, torque
    # Whether the swing was still on when the new controller synchronised depends on how long
    # the sim stepped without it (lockstep drops a dead controller once its liveliness lease
    # runs out). A plan the planner saw dropped, the referee did not audit on (its certified
    # hold, 0.5 s past the plan's end, may still have been on when the planner's was not).
    planner = "\n".join(ros_graph.group.output("left/deformation_planner"))
    dropped = "is gone; the next request is planned from rest" in planner
    assert torque["dropped_by_controller"] > 0 or not dropped, (dropped, torque)
    limits = np.array([1.6, 2.8, 2.8])
    assert np.all(arm.q_max < limits - 0.05), arm.q_max
    returned_after = [r for r in s["rallies"] if r["length"] >= 1 and r["t_throw"] > t_kill]
    print(f"killed at t={t_kill:.2f} s; returns after: {[(r['t_throw'], r['length']) for r in returned_after]}")
    assert returned_after, s["rallies"]

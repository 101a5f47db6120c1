"""mocap_tracker against the sim (issue #5): 250 Hz of sim time, stamped with the capture
time, the pose within the marker noise of the ground truth at that time."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

from volley_bringup import cells

pytestmark = pytest.mark.timeout(120)


def ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _tracker_counters(m) -> dict | None:
    for st in m.status:
        if st.name == "mocap_tracker":
            return {kv.key: float(kv.value) for kv in st.values}
    return None


@pytest.mark.parametrize("dropouts", [False, True])
def test_tracker_publishes_at_250_hz_of_sim_time_stamped_with_the_capture(ros_graph, dropouts):
    """The rate is the tracker's own: frames published between two of its /diagnostics
    reports (reliable) over their sim-time span. The probe's best-effort subscription is
    not the measure: when the probe's process stalls (a loaded host), its transport drops
    frames the tracker did publish (a clean-clone run received 234 Hz while the tracker
    published every frame; stopping the probe for 1.5 s gives 221 Hz). The probe checks
    what it got: every stamp on the 4 ms capture grid, most of the grid, within the noise."""
    poses, truth, reports, lock = {}, {}, [], threading.Lock()

    def on_pose(m):
        with lock:
            poses[ns(m.header.stamp)] = (m.pose.position.x, m.pose.position.y)

    def on_truth(m):
        with lock:
            truth[ns(m.header.stamp)] = (m.pose.pose.position.x, m.pose.pose.position.y)

    def on_diag(m):
        c = _tracker_counters(m)
        if c is not None:
            with lock:
                reports.append((ns(m.header.stamp), c))

    # Sensor-data QoS like the tracker's publisher, with a deep queue so the probe itself
    # does not drop frames while it also takes the 1 kHz ground truth.
    ros_graph.node.create_subscription(
        PoseStamped,
        "/mocap/puck/pose",
        on_pose,
        QoSProfile(
            depth=1000, reliability=qos_profile_sensor_data.reliability, durability=qos_profile_sensor_data.durability
        ),
    )
    ros_graph.node.create_subscription(
        Odometry, "/sim/puck/ground_truth", on_truth, QoSProfile(depth=2000, reliability=ReliabilityPolicy.RELIABLE)
    )
    ros_graph.node.create_subscription(
        DiagnosticArray, "/diagnostics", on_diag, QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    )
    quiet = (
        {}
        if dropouts
        else {
            "dropout_probability": 0.0,
            "burst_probability": 0.0,
            "outlier_probability": 0.0,
            "ghost_rate": 0.0,
            "occlusion": False,
        }
    )
    tracker = cells.cell_node(
        "volley_perception",
        "mocap_tracker",
        "mocap_tracker",
        params_file="mocap_tracker.yaml",
        parameters={**quiet, "diagnostics_period": 0.5},
    )
    thrower = cells.cell_node(
        "volley_sim",
        "puck_thrower",
        "puck_thrower",
        params_file="puck_thrower.yaml",
        parameters={"mode": "schedule", "period": 1.0, "first_throw_at": 0.5},
    )
    ros_graph.start([cells.sim_node(), *cells.controller_nodes(), tracker, thrower])
    ros_graph.wait_for_topics(["/mocap/puck/pose"], timeout=60)
    deadline = time.monotonic() + 60
    while True:
        with lock:
            stamps = sorted(poses)
            spans = [r[0] for r in reports if r[1]["frames_published"] > 0]
        if len(stamps) > 1 and stamps[-1] - stamps[0] >= 3_000_000_000 and spans and spans[-1] - spans[0] >= 3e9:
            break
        assert time.monotonic() < deadline, f"{len(stamps)} poses, {len(spans)} diagnostics reports"
        time.sleep(0.05)
    with lock:
        stamps = np.array(sorted(poses))
        pts = {s: poses[s] for s in stamps}
        gt = dict(truth)
        publishing = [r for r in reports if r[1]["frames_published"] > 0]
        first, last = publishing[0], publishing[-1]
    assert np.all(stamps % 4_000_000 == 0), "captures off the 4 ms grid"
    span = (stamps[-1] - stamps[0]) / 1e9
    received = (len(stamps) - 1) / span
    published = (last[1]["frames_published"] - first[1]["frames_published"]) / ((last[0] - first[0]) / 1e9)
    late = last[1]["late_captures"] - first[1]["late_captures"]
    err = np.array([np.hypot(pts[s][0] - gt[s][0], pts[s][1] - gt[s][1]) for s in stamps if s in gt])
    print(
        f"\ndropouts={dropouts}: the tracker published {published:.1f} Hz of sim time over "
        f"{(last[0] - first[0]) / 1e9:.2f} s ({late:.0f} late captures); the probe received {received:.1f} Hz "
        f"over {span:.2f} s; position error median {1e3 * np.median(err):.2f} mm, p99 {1e3 * np.percentile(err, 99):.2f} mm"
    )
    if dropouts:
        assert 200 < published <= 251
    else:
        assert abs(published - 250.0) <= 1.0 and late == 0
    assert received >= 0.8 * published, "the probe received under 80 % of the published frames"
    assert np.median(err) < 1e-3 and np.percentile(err, 99) < 3e-3  # σ = 0.5 mm per marker


def test_bad_input_is_rejected_counted_and_loses_no_frame(ros_graph):
    """The probe plays the sim (ground truth at 1 kHz of its own stamps) for a tracker alone.
    A NaN ground truth at a capture instant, unreadable bytes, a time reversal and a joint
    state with the wrong joints are rejected with a warning and counted; every good capture
    instant still gives its frame (published once the ground truth passes capture + 4 ms)."""
    import signal
    from sensor_msgs.msg import JointState

    poses, lock = [], threading.Lock()

    def on_pose(m):
        with lock:
            poses.append(ns(m.header.stamp))

    node = ros_graph.node
    node.create_subscription(
        PoseStamped, "/mocap/puck/pose", on_pose, QoSProfile(depth=100, reliability=qos_profile_sensor_data.reliability)
    )
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    gt = node.create_publisher(Odometry, "/sim/puck/ground_truth", reliable)
    js = node.create_publisher(JointState, "/left/joint_states", qos_profile_sensor_data)
    tracker = cells.cell_node(
        "volley_perception",
        "mocap_tracker",
        "mocap_tracker",
        params_file="mocap_tracker.yaml",
        parameters={
            "dropout_probability": 0.0,
            "burst_probability": 0.0,
            "outlier_probability": 0.0,
            "ghost_rate": 0.0,
        },
    )
    ros_graph.start([tracker])
    deadline = time.monotonic() + 30
    while (
        gt.get_subscription_count() == 0
        or js.get_subscription_count() == 0
        or node.count_publishers("/mocap/puck/pose") == 0
    ):
        assert time.monotonic() < deadline, "the tracker did not match the probe"
        time.sleep(0.1)
    time.sleep(0.5)

    def truth(t_ms, x=0.3):
        m = Odometry()
        m.header.frame_id, m.child_frame_id = "table", "puck"
        m.header.stamp.sec, m.header.stamp.nanosec = 0, t_ms * 1_000_000
        m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.orientation.w = x, 0.8, 1.0
        return m

    for t in range(4, 30):
        if t == 8:
            gt.publish(truth(8, x=float("nan")))  # a capture instant: rejected, its frame lost
        elif t == 10:
            gt.publish(b"\x00\x01\x00")  # unreadable bytes
            gt.publish(truth(10))
        elif t == 14:
            gt.publish(truth(14))
            gt.publish(truth(12))  # time reversal
        elif t == 15:
            bad = JointState(name=["left_joint_1", "wrist"], position=[0.0, 0.0])
            js.publish(bad)
            time.sleep(0.2)  # it arrives before the capture at 16 ms
            gt.publish(truth(15))
        else:
            gt.publish(truth(t))
        time.sleep(0.01)
    time.sleep(1.0)
    ros_graph.stop_node("mocap_tracker", signal.SIGINT)
    out = "\n".join(ros_graph.group.output("mocap_tracker"))
    with lock:
        got = sorted(poses)
    assert got == [t * 1_000_000 for t in (4, 12, 16, 20, 24)], got  # 8: the NaN one; 28: not due yet
    assert "rejected /sim/puck/ground_truth: pose.pose.position: contains NaN or inf" in out
    assert "rejected /sim/puck/ground_truth: header.stamp: not a CDR message with a header" in out
    assert "rejected /left/joint_states: name/position" in out
    # (the time reversal's warning is held back: one per field and second; it is counted)
    assert (
        "rejected={'/sim/puck/ground_truth: pose.pose.position': 1, '/sim/puck/ground_truth: header.stamp': 2, "
        "'/left/joint_states: name/position': 1}"
    ) in out, out[-800:]
    assert "Traceback" not in out

"""A cell with two pucks (juggling): air_table_sim with pucks:=[puck, puck2] in lockstep with
both CT+PD controllers. Each puck has its own ground truth at 1 kHz of sim time and its own
set_state; a mocap_tracker with puck:=puck2 tracks the second one at 250 Hz. Real processes,
real DDS on loopback, a domain per test."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

from volley_bringup import cells
from volley_description import load_cell

pytestmark = pytest.mark.timeout(150)

PUCKS = ("puck", "puck2")
DEEP = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
QUIET_MOCAP = {
    "dropout_probability": 0.0,
    "burst_probability": 0.0,
    "outlier_probability": 0.0,
    "ghost_rate": 0.0,
    "occlusion": False,
}


def ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def two_puck_sim():
    sim = cells.sim_node()
    sim.parameters["pucks"] = list(PUCKS)
    return sim


class Recorder:
    """Every message of one topic by header stamp (ns), thread-safe."""

    def __init__(self, node, msg_type, topic, qos, value):
        self.lock = threading.Lock()
        self.by_stamp: dict[int, object] = {}
        self.frames: set[str] = set()
        self.value = value
        node.create_subscription(msg_type, topic, self._on, qos)

    def _on(self, msg) -> None:
        with self.lock:
            self.by_stamp[ns(msg.header.stamp)] = self.value(msg)
            self.frames.add(getattr(msg, "child_frame_id", msg.header.frame_id))

    def snapshot(self) -> dict[int, object]:
        with self.lock:
            return dict(self.by_stamp)

    def latest(self) -> int:
        with self.lock:
            return max(self.by_stamp, default=-1)


def odom_value(m: Odometry):
    return (m.pose.pose.position.x, m.pose.pose.position.y, m.twist.twist.linear.x, m.twist.twist.linear.y)


def wait_until(predicate, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, what
        time.sleep(0.05)


def test_two_pucks_in_lockstep_each_with_its_topics_and_a_tracker_for_puck2(ros_graph):
    cell = load_cell(pucks=PUCKS)
    rest = {n: cell.puck_index(n).rest for n in PUCKS}
    node = ros_graph.node
    truth = {n: Recorder(node, Odometry, f"/sim/{n}/ground_truth", DEEP, odom_value) for n in PUCKS}
    mocap = Recorder(
        node,
        PoseStamped,
        "/mocap/puck2/pose",
        QoSProfile(
            depth=1000, reliability=qos_profile_sensor_data.reliability, durability=qos_profile_sensor_data.durability
        ),
        lambda m: (m.pose.position.x, m.pose.position.y),
    )
    diag: dict[str, str] = {}
    node.create_subscription(
        DiagnosticArray,
        "/diagnostics",
        lambda m: [
            diag.update({kv.key: kv.value for kv in st.values}) for st in m.status if st.name == "air_table_sim"
        ],
        RELIABLE,
    )
    set_state = node.create_publisher(Odometry, "/sim/puck2/set_state", RELIABLE)
    tracker = cells.cell_node(
        "volley_perception",
        "mocap_tracker",
        "mocap_tracker",
        params_file="mocap_tracker.yaml",
        parameters={"puck": "puck2", **QUIET_MOCAP},
    )
    ros_graph.start([two_puck_sim(), *cells.controller_nodes(), tracker])
    ros_graph.wait_for_topics(["/sim/puck/ground_truth", "/sim/puck2/ground_truth", "/mocap/puck2/pose"], timeout=60)
    assert node.count_publishers("/mocap/puck/pose") == 0, "the puck2 tracker must not publish the first puck's pose"
    wait_until(
        lambda: node.count_subscribers("/sim/puck2/set_state") >= 1, 30, "no sim subscription on puck2's set_state"
    )
    wait_until(
        lambda: diag.get("active_controllers", "") == "left,right",
        60,
        f"the sim never ran in lockstep with both controllers: {diag}",
    )

    # --- both ground truths at 1 kHz of sim time, same stamps, own child frames
    t_from = max(truth[n].latest() for n in PUCKS) + 1_000_000
    wait_until(
        lambda: min(truth[n].latest() for n in PUCKS) >= t_from + 1_500_000_000, 60, "1.5 s of sim time did not come"
    )
    window = {}
    for n in PUCKS:
        s = np.array(sorted(t for t in truth[n].snapshot() if t_from <= t <= t_from + 1_500_000_000))
        assert s[0] == t_from and s[-1] == t_from + 1_500_000_000, f"{n}: window not covered"
        assert np.all(np.diff(s) == 1_000_000), f"{n}: ground truth skipped or repeated a 1 ms step"
        window[n] = s
    np.testing.assert_array_equal(window["puck"], window["puck2"])
    assert truth["puck"].frames == {"puck"} and truth["puck2"].frames == {"puck2"}
    for n in PUCKS:  # at rest where /sim/reset would put them
        x, y, vx, vy = truth[n].snapshot()[t_from]
        assert (x, y) == pytest.approx(rest[n], abs=2e-3) and math.hypot(vx, vy) < 0.05, n

    # --- set_state on /sim/puck2/set_state moves puck2 only
    throw = Odometry()
    throw.header.frame_id, throw.child_frame_id = "table", "puck2"
    throw.pose.pose.position.x, throw.pose.pose.position.y = 0.5, 1.1
    throw.pose.pose.orientation.w = 1.0
    throw.twist.twist.linear.x, throw.twist.twist.linear.y = -0.4, 0.8
    t_throw = truth["puck2"].latest()
    set_state.publish(throw)

    def thrown_at():
        return next(
            (
                t
                for t, v in sorted(truth["puck2"].snapshot().items())
                if t > t_throw and abs(v[2] + 0.4) < 0.02 and abs(v[3] - 0.8) < 0.03
            ),
            None,
        )

    wait_until(lambda: thrown_at() is not None, 30, "the throw of puck2 never showed in its ground truth")
    t0 = thrown_at()
    wait_until(lambda: min(truth[n].latest() for n in PUCKS) >= t0 + 500_000_000, 60, "no sim time after the throw")
    p2 = truth["puck2"].snapshot()
    x0, y0, _, _ = p2[t0]
    assert (x0, y0) == pytest.approx((0.5, 1.1), abs=5e-3)
    x1, y1, _, _ = p2[t0 + 500_000_000]
    assert x1 == pytest.approx(0.5 - 0.4 * 0.5, abs=0.02), "puck2 did not fly with the thrown velocity"
    p1 = truth["puck"].snapshot()
    moved = [
        math.hypot(v[0] - rest["puck"][0], v[1] - rest["puck"][1])
        for t, v in p1.items()
        if t_throw <= t <= t0 + 500_000_000
    ]
    assert moved and max(moved) < 2e-3, f"the first puck moved by {max(moved):.4f} m when puck2 was set"

    # --- a bad state for puck2 is rejected and counted under its own topic
    off = Odometry()
    off.header.frame_id = "table"
    off.pose.pose.position.x, off.pose.pose.orientation.w = 7.0, 1.0
    set_state.publish(off)
    wait_until(
        lambda: int(diag.get("rejected//sim/puck2/set_state: pose.position", "0")) >= 1,
        20,
        f"no rejection counted for /sim/puck2/set_state: {diag}",
    )
    assert "rejected//sim/puck/set_state: pose.position" not in diag

    # --- the puck2 tracker: 250 Hz of sim time, on the capture grid, on puck2's ground truth
    wait_until(
        lambda: len(mocap.snapshot()) > 1 and max(mocap.snapshot()) - min(mocap.snapshot()) >= 2_000_000_000,
        60,
        "the puck2 tracker did not cover 2 s of sim time",
    )
    poses = mocap.snapshot()
    stamps = np.array(sorted(poses))
    assert np.all(stamps % 4_000_000 == 0), "captures off the 4 ms grid"
    rate = (len(stamps) - 1) / ((stamps[-1] - stamps[0]) / 1e9)
    assert abs(rate - 250.0) <= 1.0, f"{rate:.1f} Hz"
    p2 = truth["puck2"].snapshot()
    err = np.array([math.hypot(poses[s][0] - p2[s][0], poses[s][1] - p2[s][1]) for s in stamps if s in p2])
    # (the probe's own 1 kHz ground-truth subscription drops samples on a loaded machine: the
    # error is judged where both were heard)
    assert len(err) > 100 and np.median(err) < 1e-3 and np.percentile(err, 99) < 3e-3, len(err)
    assert mocap.frames == {"table"}
    thrown = [s for s in stamps if s >= t0 + 100_000_000 and s in p2]
    assert thrown and all(
        math.hypot(poses[s][0] - rest["puck"][0], poses[s][1] - rest["puck"][1]) > 0.1 for s in thrown
    ), "the tracker followed the wrong puck"
    print(
        f"\ntwo pucks: ground truths 1 kHz over 1.5 s, puck2 thrown at t={t0 / 1e9:.3f} s, "
        f"mocap puck2 {rate:.1f} Hz, median error {1e3 * np.median(err):.2f} mm"
    )


@pytest.mark.parametrize("pucks", [["puck", "puck"], ["Puck2"], ["puck", "two words"]])
def test_a_bad_pucks_parameter_is_a_clear_error(ros_graph, pucks):
    sim = cells.sim_node()
    sim.parameters.update({"pucks": pucks, "wait_for_controllers": 0.0})
    ros_graph.start([sim])
    wait_until(
        lambda: ros_graph.group.poll()["air_table_sim"] is not None,
        30,
        "the sim kept running with a bad pucks parameter",
    )
    out = "\n".join(ros_graph.group.output("air_table_sim"))
    assert ros_graph.group.poll()["air_table_sim"] == 2
    assert "FATAL" in out and "pucks" in out and "Traceback" not in out


@pytest.mark.parametrize(
    "package, executable, own",
    [("volley_sim", "puck_thrower", "the thrown puck"), ("volley_planner", "hit_strategy", "this node's own puck")],
)
@pytest.mark.parametrize("avoid", [["puck"], ["Puck2"]])
def test_a_bad_avoid_pucks_parameter_is_a_clear_error(ros_graph, package, executable, own, avoid):
    """The puck the node serves itself, or a malformed name: FATAL, exit code 2; the default
    (no other pucks) starts."""
    node = cells.cell_node(
        package,
        executable,
        executable,
        "left" if executable == "hit_strategy" else "",
        f"{executable}.yaml",
        {"avoid_pucks": avoid},
    )
    ros_graph.start([node])
    label = node.label
    wait_until(
        lambda: ros_graph.group.poll()[label] is not None, 30, f"{executable} kept running with avoid_pucks {avoid}"
    )
    out = "\n".join(ros_graph.group.output(label))
    assert ros_graph.group.poll()[label] == 2
    assert "FATAL" in out and "Traceback" not in out
    assert (own if avoid == ["puck"] else "Puck2") in out


def test_cell_markers_draw_every_puck(ros_graph):
    from visualization_msgs.msg import MarkerArray
    from rclpy.qos import DurabilityPolicy

    from volley_description.mjcf import puck_rgba

    cell = load_cell(pucks=PUCKS)
    arrays, lock = [], threading.Lock()

    def on_markers(m):
        with lock:
            arrays.append(m)

    ros_graph.node.create_subscription(
        MarkerArray,
        "/cell/markers",
        on_markers,
        QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL),
    )
    sim = two_puck_sim()
    sim.parameters.update({"wait_for_controllers": 0.0, "sync_mode": "realtime"})  # arms fall: no matter
    markers = cells.cell_node(
        "volley_bringup",
        "cell_markers",
        "cell_markers",
        params_file="cell_markers.yaml",
        parameters={"pucks": list(PUCKS)},
    )
    ros_graph.start([sim, markers])

    def pucks_drawn():
        with lock:
            return [[m for m in a.markers if m.ns == "puck"] for a in arrays if any(m.ns == "puck" for m in a.markers)]

    wait_until(lambda: len(pucks_drawn()) >= 5, 60, "no dynamic marker arrays with pucks")
    for drawn in pucks_drawn()[-3:]:
        by_id = {m.id: m for m in drawn}
        assert sorted(by_id) == [0, 1], "one disc per puck, id = its index in pucks"
        for i, n in enumerate(PUCKS):
            p = by_id[i].pose.position
            assert (p.x, p.y) == pytest.approx(cell.puck_index(n).rest, abs=3e-3), n
        c = by_id[1].color
        assert (c.r, c.g, c.b) == pytest.approx(puck_rgba(1)[:3], abs=1e-6)
        assert (by_id[0].color.r, by_id[0].color.g, by_id[0].color.b) != (c.r, c.g, c.b)

"""puck_thrower in the cell: seeded throws on a sim-time schedule, applied by the sim
(issue #5). The throws are read from the thrower's log and checked in the ground truth."""

from __future__ import annotations

import re
import threading
import time

import pytest
from nav_msgs.msg import Odometry
from rclpy.qos import QoSProfile, ReliabilityPolicy

from volley_bringup import cells

pytestmark = pytest.mark.timeout(120)
RELIABLE = QoSProfile(depth=2000, reliability=ReliabilityPolicy.RELIABLE)
THROW = re.compile(r"throw (\d+) at (\w+) t=([\d.]+) s: from \(([-\d.]+), ([-\d.]+)\) v=\(([-\d.]+), ([-\d.]+)\)")


def ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def logged_throws(ros_graph) -> list[tuple[str, ...]]:
    """The throws in the thrower's log: (number, target, t, x, y, vx, vy) as strings."""
    return [m.groups() for m in map(THROW.search, ros_graph.group.output("puck_thrower")) if m]


@pytest.mark.slow
def test_scheduled_throws_are_applied_by_the_sim(ros_graph):
    truth, lock = {}, threading.Lock()

    def on_truth(m):
        with lock:
            truth[ns(m.header.stamp)] = m

    ros_graph.node.create_subscription(Odometry, "/sim/puck/ground_truth", on_truth, RELIABLE)
    # the probe must hear the ground truth from before the first throw on: 2.5 s of sim time
    # was not always enough for its discovery on a loaded machine (one CI run saw nothing of
    # the first throw's 200 ms)
    first = 4.0
    thrower = cells.cell_node(
        "volley_sim",
        "puck_thrower",
        "puck_thrower",
        params_file="puck_thrower.yaml",
        parameters={
            "mode": "schedule",
            "period": 0.5,
            "first_throw_at": first,
            "max_throws": 3,
            "target": "alternate",
            "seed": 7,
        },
    )
    # With the controllers the sim runs in lockstep near real time, as in the cell; alone it
    # free-runs several times faster than a Python node can follow 1 kHz ground truth.
    ros_graph.start([cells.sim_node(), *cells.controller_nodes(), thrower])
    deadline = time.monotonic() + 90
    while (
        len(logged_throws(ros_graph)) < 3
        or max(truth, default=0) < float(logged_throws(ros_graph)[-1][2]) * 1e9 + 500_000_000
    ):
        assert time.monotonic() < deadline, f"throws so far: {logged_throws(ros_graph)}"
        time.sleep(0.05)
    got = logged_throws(ros_graph)
    times = [float(t[2]) for t in got]
    # on the schedule's grid (4.0, 4.5, 5.0 s): never early; a throw may come a few steps late
    # when the thrower heard the ground truth late on a loaded machine (+3 ms in one CI
    # run), and that does not shift the later ones
    lateness = [round(t - (first + 0.5 * k), 3) for k, t in enumerate(times)]
    assert all(0 <= d <= 0.02 for d in lateness), f"not on the schedule: {times}"
    assert [t[1] for t in got] == ["left", "right", "left"]  # alternate
    for _, target, t, x, y, vx, vy in got:
        assert (float(x) > 0) == (target == "left"), "thrown from the far side"
        t0 = int(round(float(t) * 1e9))
        with lock:
            soon = [m for s, m in truth.items() if t0 <= s <= t0 + 200_000_000]
            heard_from = min(truth, default=None)
        assert heard_from is not None and heard_from < t0, f"the probe heard the ground truth only from {heard_from} ns"
        assert any(
            abs(m.twist.twist.linear.x - float(vx)) < 0.03 and abs(m.twist.twist.linear.y - float(vy)) < 0.03
            for m in soon
        ), f"the throw at t={t} s never shows in the ground truth"
    time.sleep(1.0)
    assert len(logged_throws(ros_graph)) == 3, "max_throws not respected"


def test_per_rally_throws_again_once_the_puck_touched_the_bottom_board(ros_graph):
    """juggle's rule: with lost_below_y the next throw comes settle_time after the puck's
    centre came below that y (it touched the bottom board), long before it would rest."""
    truth, lock = {}, threading.Lock()

    def on_truth(m):
        with lock:
            truth[ns(m.header.stamp)] = m.pose.pose.position.y

    ros_graph.node.create_subscription(Odometry, "/sim/puck/ground_truth", on_truth, RELIABLE)
    thrower = cells.cell_node(
        "volley_sim",
        "puck_thrower",
        "puck_thrower",
        params_file="puck_thrower.yaml",
        parameters={
            "mode": "per_rally",
            "first_throw_at": 2.5,
            "max_throws": 2,
            "target": "left",
            "seed": 7,
            "settle_time": 0.3,
            "lost_below_y": 0.04,
            "rally_timeout": 60.0,
        },
    )
    ros_graph.start([cells.sim_node(), *cells.controller_nodes(), thrower])
    deadline = time.monotonic() + 90
    while len(logged_throws(ros_graph)) < 2:
        assert time.monotonic() < deadline, f"throws so far: {logged_throws(ros_graph)}"
        time.sleep(0.05)
    t1, t2 = (int(round(float(t[2]) * 1e9)) for t in logged_throws(ros_graph))
    with lock:
        samples = sorted((s, y) for s, y in truth.items() if t1 < s < t2)
    # the samples right after a throw still show the old puck at the bottom (set_state lands a
    # few steps after its stamp): they must not count; the touch is the one after the flight
    flying = next((s for s, y in samples if y >= 0.04), None)
    assert flying is not None, "the thrown puck never showed up in the ground truth"
    low = [s for s, y in samples if s > flying and y < 0.04]
    assert low, "the puck never came below lost_below_y between the throws"
    assert (t2 - t1) * 1e-9 > 0.6, f"thrown again {(t2 - t1) * 1e-9:.3f} s after the first throw: before it landed"
    # the second throw: settle_time after the first touch of the bottom board (+ a step)
    assert (t2 - low[0]) * 1e-9 == pytest.approx(0.3, abs=0.003), (low[0], t2)


def test_a_throw_after_the_first_waits_for_its_turn(ros_graph):
    """turn_band (juggling): a throw after the first is due while the other puck flies in the
    target's (left) field towards the net; the thrower waits and throws once that puck has
    crossed the net away from the left robot, within the band."""
    truth2, lock = {}, threading.Lock()

    def on_truth2(m):
        with lock:
            truth2[ns(m.header.stamp)] = (m.pose.pose.position.x, m.twist.twist.linear.x)

    node = ros_graph.node
    node.create_subscription(Odometry, "/sim/puck2/ground_truth", on_truth2, RELIABLE)
    set2 = node.create_publisher(Odometry, "/sim/puck2/set_state", RELIABLE)
    sim = cells.sim_node()
    sim.parameters["pucks"] = ["puck", "puck2"]
    thrower = cells.cell_node(
        "volley_sim",
        "puck_thrower",
        "puck_thrower",
        params_file="puck_thrower.yaml",
        parameters={
            "mode": "schedule",
            "period": 1.0,
            "first_throw_at": 2.5,
            "max_throws": 4,
            "target": "left",
            "seed": 7,
            "avoid_pucks": ["puck2"],
            "throw_clearance": 0.0,
            "turn_band": 0.35,
            "turn_max_wait": 0.9,
        },
    )
    ros_graph.start([sim, *cells.controller_nodes(), thrower])

    def latest():
        with lock:
            return max(truth2, default=0)

    deadline = time.monotonic() + 100
    # Throw k + 1 is due at 2.5 + k s. 0.45 s before (in the probe's view of sim time) the probe
    # launches puck2 from the left field towards the net, which it crosses ~0.7 s later. The
    # probe hears the sim late under load; when the launch was not in flight by the due time,
    # the next throw is tried.
    for k in (1, 2, 3):
        due = 2.5 + k
        while latest() < (due - 0.45) * 1e9:
            assert time.monotonic() < deadline, f"no puck2 ground truth up to {due - 0.45:.2f} s"
            time.sleep(0.005)
        launch = Odometry()
        launch.header.frame_id, launch.child_frame_id = "table", "puck2"
        launch.header.stamp.sec, launch.header.stamp.nanosec = divmod(latest(), 1_000_000_000)
        launch.pose.pose.position.x, launch.pose.pose.position.y, launch.pose.pose.orientation.w = -0.5, 0.8, 1.0
        launch.twist.twist.linear.x, launch.twist.twist.linear.y = 0.7, 1.0
        set2.publish(launch)
        while len(logged_throws(ros_graph)) < k + 1:
            assert time.monotonic() < deadline, f"throws so far: {logged_throws(ros_graph)}"
            time.sleep(0.05)
        with lock:
            at_due = truth2.get(int(round(due * 1e9)))
        if at_due is not None and at_due[0] < 0 and at_due[1] > 0.3:  # in flight towards the net
            break
    else:
        pytest.fail("puck2's launch was never in flight when a throw was due")
    t = float(logged_throws(ros_graph)[k][2])
    out = "\n".join(ros_graph.group.output("puck_thrower"))
    # due at 2.5 + k s (a stalled thrower hears that sample a few steps late)
    assert re.search(
        rf"throw due at t={due:.1f}\d\d s: waiting for \['puck2'\] to move away from left "
        r"between \+0\.00 and \+0\.35 m past the net",
        out,
    ), out
    # the thrower judged puck2's newest ground truth, which a loaded thrower hears ahead of the
    # stamp it throws at (by 0.1-0.2 s with two busy processes on the two cores): in the band
    # within 0.25 s of the throw
    with lock:
        near = [v for s, v in truth2.items() if abs(s * 1e-9 - t) <= 0.25]
    assert due + 0.05 <= t < due + 0.9, (due, t)
    assert any(0.0 <= x <= 0.35 and vx > 0 for x, vx in near), (t, near[::20])
    assert re.search(rf"throw {k + 1} at left t={t:.3f} s: .* \(in turn after \d\.\d\d s\)", out), out


def test_a_throw_range_outside_the_robots_field_is_refused(ros_graph):
    """target_x / target_y: [lo, hi] inside the target robot's field; otherwise the thrower
    names the parameter and exits 2 (before it throws anything)."""
    bad = {
        "thrower_x": {"target_x": [0.2, 0.5]},  # the thrower's own half
        "thrower_y": {"target_y": [0.7, 0.4]},  # lo > hi
        "thrower_n": {"target_x": [-0.7]},
    }  # not a pair
    ros_graph.start(
        [
            cells.cell_node("volley_sim", "puck_thrower", name, params_file="puck_thrower.yaml", parameters=params)
            for name, params in bad.items()
        ]
    )
    deadline = time.monotonic() + 30
    while any(ros_graph.group.poll()[name] is None for name in bad):
        assert time.monotonic() < deadline, ros_graph.group.poll()
        time.sleep(0.05)
    for name, params in bad.items():
        ((field, _),) = params.items()
        assert ros_graph.group.poll()[name] == 2, name
        assert any(
            f"parameter {field}:" in line and "is not [lo, hi]" in line for line in ros_graph.group.output(name)
        ), ros_graph.group.output(name)

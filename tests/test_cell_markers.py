"""cell_markers against the sim (issue #7): real processes (air_table_sim + cell_markers),
checked from the probe. The MarkerArray on /cell/markers has the static and dynamic
namespaces, everything in frame `table`; the puck marker sits at the ground-truth position of
its stamp; the arm's paddle end and the planned paddle path agree with MuJoCo's own forward
kinematics of the cell model; the predicted path is the published one; dynamic arrays come
at the parameter rate of sim time and a planned path is deleted once it is over."""

from __future__ import annotations

import threading
import time

import mujoco
import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from volley_bringup import cells
from volley_description import joint_names, load_cell

pytestmark = pytest.mark.timeout(120)
RELIABLE = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
STATIC = {"table", "boards", "net", "mounts"}
DYNAMIC = {"arms", "joints", "paddles", "puck", "predicted_path", "planned_path"}


def ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def t_of(array) -> int:
    """Sim time of a dynamic array: the stamp of its puck marker (the ground truth it shows)."""
    return ns(next(m for m in array.markers if m.ns == "puck").header.stamp)


def paddle_centre(cell, data, robot, q) -> np.ndarray:
    """MuJoCo's forward kinematics: the paddle-centre site of the cell model."""
    data.qpos[cell.arms[robot].qpos] = q
    mujoco.mj_forward(cell.model, data)
    return data.site_xpos[mujoco.mj_name2id(cell.model, mujoco.mjtObj.mjOBJ_SITE, f"{robot}_paddle_centre")].copy()


def test_markers_follow_the_sim(ros_graph):
    arrays, truth, joints, lock = [], {}, {}, threading.Lock()

    def on_markers(m):
        with lock:
            arrays.append(m)

    def on_truth(m):
        with lock:
            truth[ns(m.header.stamp)] = (m.pose.pose.position.x, m.pose.pose.position.y)

    def on_joints(m):
        with lock:
            joints[ns(m.header.stamp)] = np.array(m.position)

    node = ros_graph.node
    node.create_subscription(
        MarkerArray,
        "/cell/markers",
        on_markers,
        QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL),
    )
    node.create_subscription(Odometry, "/sim/puck/ground_truth", on_truth, RELIABLE)
    node.create_subscription(JointState, "/left/joint_states", on_joints, RELIABLE)
    set_state = node.create_publisher(Odometry, "/sim/puck/set_state", QoSProfile(depth=10))
    pred_pub = node.create_publisher(Path, "/left/puck_prediction", QoSProfile(depth=10))
    traj_pub = node.create_publisher(JointTrajectory, "/left/joint_trajectory", QoSProfile(depth=10))

    # No controllers: the sim paces itself to the wall clock and the unpowered arms swing
    # down the slope, so the arm markers move too.
    sim = cells.sim_node(sync="realtime")
    # A quarter of real time: the probe (one Python thread) keeps up with the 1 kHz topics
    # even on a loaded machine; sim-time behaviour is the same.
    sim.parameters.update(wait_for_controllers=0.0, real_time_factor=0.25)
    markers = cells.cell_node("volley_bringup", "cell_markers", "cell_markers", params_file="cell_markers.yaml")
    ros_graph.start([sim, markers])
    ros_graph.wait_for_topics(["/cell/markers", "/sim/puck/ground_truth"], timeout=60)
    deadline = time.monotonic() + 30
    while not (
        node.count_subscribers("/sim/puck/set_state")
        and node.count_subscribers("/left/joint_trajectory")
        and node.count_subscribers("/left/puck_prediction")
        and truth
    ):
        assert time.monotonic() < deadline, "sim or cell_markers never subscribed"
        time.sleep(0.05)
    time.sleep(0.3)  # let the new publishers match

    throw = Odometry()
    throw.header.frame_id = "table"
    throw.pose.pose.position.x, throw.pose.pose.position.y = -0.7, 1.0
    throw.pose.pose.orientation.w = 1.0
    throw.twist.twist.linear.x, throw.twist.twist.linear.y = 1.2, 0.6
    set_state.publish(throw)
    with lock:
        now = max(truth)
    path = Path()
    path.header.frame_id = "table"
    path.header.stamp.sec, path.header.stamp.nanosec = divmod(now, 1_000_000_000)
    pred = [(-0.7 + 0.12 * k, 1.0 + 0.05 * k - 0.01 * k * k) for k in range(10)]
    for x, y in pred:
        ps = PoseStamped()
        ps.header.frame_id = "table"
        ps.pose.position.x, ps.pose.position.y = x, y
        path.poses.append(ps)
    pred_pub.publish(path)
    cell = load_cell()
    rest = cell.rest_q("left")
    traj = JointTrajectory(joint_names=joint_names("left"))
    traj.header.stamp = path.header.stamp
    plan_q = [rest + np.array([0.0, 0.1 * k, -0.2 * k]) for k in range(4)]
    for k, q in enumerate(plan_q):
        pt = JointTrajectoryPoint(positions=[float(v) for v in q])
        pt.time_from_start.sec, pt.time_from_start.nanosec = divmod(int(k * 0.2e9), 1_000_000_000)
        traj.points.append(pt)
    traj_pub.publish(traj)  # lasts 0.6 s, drawn until 0.5 s (plan_linger) after that

    def dyn():
        with lock:
            return [a for a in arrays if any(m.ns == "puck" for m in a.markers)]

    def heard_since_match():
        with lock:
            first = min(truth)
        return [a for a in dyn() if t_of(a) >= first]

    deadline = time.monotonic() + 60
    plan_end = now + int(0.6e9) + int(0.5e9)
    # past the plan's end, and enough arrays heard for the checks below (a loaded probe
    # hears some late or not at all: 26 of ~42 in one CI run)
    while not dyn() or t_of(dyn()[-1]) < plan_end + int(0.3e9) or len(heard_since_match()) <= 30:
        assert time.monotonic() < deadline, f"{len(dyn())} dynamic arrays so far, {len(heard_since_match())} heard"
        time.sleep(0.05)
    with lock:
        all_arrays, gt, js = list(arrays), dict(truth), dict(joints)
    dynamic = [a for a in all_arrays if any(m.ns == "puck" for m in a.markers)]
    static = [a for a in all_arrays if a not in dynamic]

    # every marker in the table frame; the static namespaces in a static array
    assert all(m.header.frame_id == "table" for a in all_arrays for m in a.markers)
    assert static, "no static markers"
    assert {m.ns for m in static[0].markers} == STATIC
    assert sum(m.ns == "boards" for m in static[0].markers) == 4
    seen = {m.ns for a in dynamic for m in a.markers}
    assert seen == DYNAMIC, f"namespaces {seen}"

    # rate: one array per 1/30 s of sim time
    stamps = np.array([t_of(a) for a in dynamic])
    assert np.all(np.diff(stamps) > 0)
    assert 33e6 <= np.median(np.diff(stamps)) <= 34e6

    # the puck marker is the ground truth of its stamp, and it moved after the throw
    data = cell.make_data()
    moved, arm_checked = [], 0
    heard = [a for a in dynamic if t_of(a) >= min(gt)]  # once the probe matched
    assert len(heard) > 30
    # The probe can miss a ground-truth message when it falls behind the sim's 1 kHz (the
    # sim's reliable publisher keeps 10); check every array whose ground truth it has.
    checked = [a for a in heard if t_of(a) in gt]
    assert len(checked) >= 0.8 * len(heard), "marker stamps are not ground-truth stamps"
    for a in checked:
        t = t_of(a)
        (puck,) = [m for m in a.markers if m.ns == "puck"]
        assert (puck.pose.position.x, puck.pose.position.y) == pytest.approx(gt[t], abs=1e-9)
        assert puck.type == Marker.CYLINDER and puck.scale.x == pytest.approx(2 * cell.params["puck"]["radius"])
        moved.append(gt[t])
        # the left arm's strip ends at MuJoCo's paddle centre for the joint state of its stamp
        arms = [m for m in a.markers if m.ns == "arms" and m.id == 0]
        if not arms:  # the first array may come before the first joint state
            continue
        arm = arms[0]
        end = np.array([arm.points[-1].x, arm.points[-1].y, arm.points[-1].z])
        t_arm = ns(arm.header.stamp)
        assert abs(t_arm - t) <= 50_000_000, "arm marker not stamped with a recent joint state"
        if t_arm not in js:
            continue
        arm_checked += 1
        assert np.linalg.norm(end - paddle_centre(cell, data, "left", js[t_arm])) < 1e-9
    assert arm_checked >= 0.8 * len(checked)
    xy = np.array(moved)
    assert np.ptp(xy[:, 0]) > 0.3, "the puck marker never moved"
    arm_ends = np.array(
        [[m.points[-1].x, m.points[-1].y] for a in dynamic for m in a.markers if m.ns == "arms" and m.id == 0]
    )
    assert len(arm_ends) >= len(dynamic) - 2, "arrays without the arms"
    assert np.ptp(arm_ends, axis=0).max() > 0.05, "the arm marker never moved"

    # predicted path = the published poses; planned path = MuJoCo FK of the positions
    with_pred = [m for a in dynamic for m in a.markers if m.ns == "predicted_path" and m.action == Marker.ADD]
    assert with_pred and np.allclose([(p.x, p.y) for p in with_pred[0].points], pred, atol=1e-12)
    with_plan = [m for a in dynamic for m in a.markers if m.ns == "planned_path" and m.action == Marker.ADD]
    assert with_plan, "no planned path"
    got = np.array([[p.x, p.y, p.z] for p in with_plan[0].points])
    want = np.array([paddle_centre(cell, data, "left", q) for q in plan_q])
    assert np.abs(got - want).max() < 1e-9
    assert all(ns(m.header.stamp) <= plan_end for m in with_plan)
    deleted = [m for a in dynamic for m in a.markers if m.ns == "planned_path" and m.action == Marker.DELETE]
    assert deleted and ns(deleted[0].header.stamp) > plan_end, "the finished plan was not deleted"
    print(
        f"\n{len(dynamic)} dynamic arrays over {(stamps[-1] - stamps[0]) / 1e9:.2f} s of sim time, "
        f"{len(static)} static arrays"
    )

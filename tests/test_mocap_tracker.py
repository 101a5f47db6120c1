"""mocap_tracker against the sim (issue #5): 250 Hz of sim time, stamped with the capture
time, the pose within the marker noise of the ground truth at that time."""
from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

from volley_bringup import cells

pytestmark = pytest.mark.timeout(120)


def ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


@pytest.mark.parametrize("dropouts", [False, True])
def test_tracker_publishes_at_250_hz_of_sim_time_stamped_with_the_capture(ros_graph, dropouts):
    poses, truth, lock = {}, {}, threading.Lock()

    def on_pose(m):
        with lock:
            poses[ns(m.header.stamp)] = (m.pose.position.x, m.pose.position.y)

    def on_truth(m):
        with lock:
            truth[ns(m.header.stamp)] = (m.pose.pose.position.x, m.pose.pose.position.y)
    # Sensor-data QoS like the tracker's publisher, with a deep queue so the probe itself
    # does not drop frames while it also takes the 1 kHz ground truth.
    ros_graph.node.create_subscription(PoseStamped, "/mocap/puck/pose", on_pose,
                                       QoSProfile(depth=1000, reliability=qos_profile_sensor_data.reliability,
                                                  durability=qos_profile_sensor_data.durability))
    ros_graph.node.create_subscription(Odometry, "/sim/puck/ground_truth", on_truth,
                                       QoSProfile(depth=2000, reliability=ReliabilityPolicy.RELIABLE))
    quiet = {} if dropouts else {"dropout_probability": 0.0, "burst_probability": 0.0, "outlier_probability": 0.0,
                                 "ghost_rate": 0.0, "occlusion": False}
    tracker = cells.cell_node("volley_perception", "mocap_tracker", "mocap_tracker", params_file="mocap_tracker.yaml",
                              parameters=quiet)
    thrower = cells.cell_node("volley_sim", "puck_thrower", "puck_thrower", params_file="puck_thrower.yaml",
                              parameters={"mode": "schedule", "period": 1.0, "first_throw_at": 0.5})
    ros_graph.start([cells.sim_node(), *cells.controller_nodes(), tracker, thrower])
    ros_graph.wait_for_topics(["/mocap/puck/pose"], timeout=60)
    deadline = time.monotonic() + 60
    while True:
        with lock:
            stamps = sorted(poses)
        if len(stamps) > 1 and stamps[-1] - stamps[0] >= 3_000_000_000:
            break
        assert time.monotonic() < deadline, f"{len(stamps)} poses"
        time.sleep(0.05)
    with lock:
        stamps = np.array(sorted(poses))
        pts = {s: poses[s] for s in stamps}
        gt = dict(truth)
    assert np.all(stamps % 4_000_000 == 0), "captures off the 4 ms grid"
    span = (stamps[-1] - stamps[0]) / 1e9
    rate = (len(stamps) - 1) / span
    err = np.array([np.hypot(pts[s][0] - gt[s][0], pts[s][1] - gt[s][1]) for s in stamps if s in gt])
    print(f"\ndropouts={dropouts}: {rate:.1f} Hz of sim time over {span:.2f} s, position error median "
          f"{1e3 * np.median(err):.2f} mm, p99 {1e3 * np.percentile(err, 99):.2f} mm")
    if dropouts:
        assert 200 < rate <= 251
    else:
        assert abs(rate - 250.0) <= 1.0
    assert np.median(err) < 1e-3 and np.percentile(err, 99) < 3e-3  # σ = 0.5 mm per marker

"""Replay into fresh nodes (issue #6): the recorded `/mocap/puck/pose` stream of the sample
bag `bags/human_rally` (a `human` scenario run), played with its recorded `/clock` into a
fresh hit_strategy + deformation_planner for the left robot, reproduces the recorded hit
requests and the recorded plans.

The strategy (``replan_on_infeasible`` off) and the planner (``warm_start_torque_fraction`` 1,
``sampled_loop_error`` off) run as the bag was recorded. The strategy is then a deterministic function of the frames and their stamps, so every recorded request comes back with the same
hit time and hit state. The planner's verdict also depends
on the wall time Algorithm 1 gets (compute_budget) and a re-deformation's start on the sim time
the request was heard at, so a plan is compared where both verdicts are 'execute' with the
same start (every plan that starts a swing from rest): same motion, hit and end times, and the
same certified torque bounds. The bag is played at half speed: the run was recorded in
lockstep at about 0.3x real time, and at full speed a slow moment of the machine (the player
once fell 319 ms behind) left Algorithm 1 too little of its budget (in sim seconds)."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import QoSProfile, ReliabilityPolicy
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from volley_bringup import cells
from volley_bringup.orchestration import NodeSpec
from volley_common import hit_request

pytestmark = pytest.mark.timeout(240)
BAG = Path(__file__).resolve().parents[1] / "bags" / "human_rally"


def recorded(topic: str) -> list:
    from rclpy.serialization import deserialize_message
    from rosbags.rosbag2 import Reader

    msg_type = MultiDOFJointTrajectory if topic.endswith("hit_request") else DiagnosticArray
    with Reader(BAG) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        return [deserialize_message(raw, msg_type) for _, _, raw in reader.messages(connections=conns)]


def feasibility(msg) -> dict:
    return {kv.key: kv.value for kv in msg.status[0].values}


@pytest.mark.slow
def test_replayed_mocap_stream_reproduces_the_recorded_plans(ros_graph):
    assert (BAG / "metadata.yaml").is_file(), f"sample bag {BAG} missing"
    rec_requests = [hit_request.from_msg(m, "left") for m in recorded("/left/hit_request")]
    rec_plans = [feasibility(m) for m in recorded("/left/feasibility")]
    assert rec_requests and any(p["verdict"] == "execute" for p in rec_plans)

    requests, plans, lock = [], [], threading.Lock()
    node = ros_graph.node
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)

    def on_request(m):
        with lock:
            requests.append(hit_request.from_msg(m, "left"))

    def on_feasibility(m):
        with lock:
            plans.append(feasibility(m))

    node.create_subscription(MultiDOFJointTrajectory, "/left/hit_request", on_request, qos)
    node.create_subscription(DiagnosticArray, "/left/feasibility", on_feasibility, qos)
    # The probe stands in for the controller: the planner publishes no plan nobody hears.
    node.create_subscription(JointTrajectory, "/left/joint_trajectory", lambda m: None, qos)
    # replan_on_infeasible off: the requests are then a function of the frames alone (the
    # sample bag was recorded so); with it, a verdict's arrival time would matter as well
    strategy = cells.cell_node(
        "volley_planner",
        "hit_strategy",
        "hit_strategy",
        "left",
        "hit_strategy.yaml",
        {"mode": "human", "replan_on_infeasible": False},
    )
    # warm_start_torque_fraction 1: the planner's grids as the sample bag was recorded (the
    # certified bounds are per interval of the grid; a finer warm start gives other intervals);
    # sampled_loop_error off: the bag was recorded before the bounds included the 1 kHz loop's error
    planner = cells.cell_node(
        "volley_planner",
        "deformation_planner",
        "deformation_planner",
        "left",
        "deformation_planner.yaml",
        {"max_real_time_factor": 0.5, "warm_start_torque_fraction": 1.0, "sampled_loop_error": False},
    )
    player = NodeSpec(
        "volley_bringup",
        "bag_player",
        "bag_player",
        params_files=[cells.config_file("bag_player.yaml")],
        parameters={
            "bag": str(BAG),
            "topics": ["/mocap/puck/pose"],
            "clock": True,
            "wait_for_subscribers": 20.0,
            "delay": 3.0,
            "rate": 0.5,
        },
    )
    ros_graph.start([strategy, planner])
    ros_graph.wait_for_topics(["/left/hit_request", "/left/feasibility"], timeout=60)
    ros_graph.start([player])
    deadline = time.monotonic() + 150
    while ros_graph.group.poll()["bag_player"] is None:
        assert time.monotonic() < deadline, "the player did not finish"
        time.sleep(0.2)
    time.sleep(1.0)
    with lock:
        reqs, got = list(requests), list(plans)

    print(f"\nrecorded {len(rec_requests)} requests / {len(rec_plans)} verdicts, replayed {len(reqs)} / {len(got)}")
    assert len(reqs) == len(rec_requests)
    for a, b in zip(rec_requests, reqs):
        assert b.t_hit == pytest.approx(a.t_hit, abs=1e-6)
        np.testing.assert_allclose(b.x, a.x, atol=1e-9)
        np.testing.assert_allclose(b.xd, a.xd, atol=1e-9)
    # the same requests in the same order give the same plan ids
    by_id = {q["plan_id"]: q for q in got}
    compared = 0
    for p in rec_plans:
        q = by_id.get(p["plan_id"])
        # a re-deformation starts at now + compute budget: its start depends on when the
        # request was heard (sim time at receipt), which the replay reproduces only roughly
        if p["verdict"] != "execute" or q is None or q["verdict"] != "execute" or q["t_start"] != p["t_start"]:
            continue
        assert (q["t_hit"], q["motion_id"], q["t_final"]) == (p["t_hit"], p["motion_id"], p["t_final"])
        # the same certified intervals up to t_final; the replay's bounds then go on with the
        # hold's intervals, which the recording's planner did not certify yet
        bq, bp = json.loads(q["bounds"]), json.loads(p["bounds"])
        k = len(bp["hi"])
        np.testing.assert_allclose(bq["t"][: k + 1], bp["t"], atol=1e-9)
        np.testing.assert_allclose(bq["hi"][:k], bp["hi"], atol=1e-9)
        assert bq["t"][-1] > bp["t"][-1]
        compared += 1
    executed = sum(p["verdict"] == "execute" for p in rec_plans)
    for name, ps in (("recorded", rec_plans), ("replayed", got)):
        print(name, [(p["verdict"], p["motion_id"], p["t_start"], p["t_hit"]) for p in ps])
    print(f"recorded executed plans {executed}, reproduced exactly {compared}")
    assert compared >= 1 and compared >= executed // 2

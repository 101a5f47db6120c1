"""referee in the cell (issue #6): real processes -- sim, two controllers, puck_thrower and the
referee. The referee counts the thrower's throws (those the sim applied), publishes
/referee/score and writes its JSON summary once, completely, when it is stopped (SIGTERM here;
SIGINT takes the same path through node_runtime).

The probe also plays a deformation planner: once the referee hears both controllers it
publishes a feasibility record per robot for a window of the run, and the controllers' real
effort commands (holding the arms at rest) are checked against them -- the left one certifies
±τ_nom (nothing may be outside), the right one [0, 0] (every sample is outside: the arms hold
against the in-plane gravity). And malformed input the referee must reject naming the field.
"""

from __future__ import annotations

import json
import re
import threading
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory

from volley_bringup import cells

pytestmark = pytest.mark.timeout(120)
THROW = re.compile(r"throw (\d+) at (\w+) t=([\d.]+) s")
APPLIED = re.compile(r"puck set to .* at t=([\d.]+) s")
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
MAX_SIM_TIME = 5.5  # s; a loaded CI run heard both controllers only at 2.44 s (discovery)


def feasibility(robot, plan_id, t0, t1, lo, hi, **over):
    values = {
        "plan_id": plan_id,
        "verdict": "execute",
        "motion_id": "probe",
        "compute_time_ms": "1.0",
        "t_request": str(t0 - 0.1),
        "t_start": str(t0),
        "t_hit": str((t0 + t1) / 2),
        "t_final": str(t1),
        "min_margin": "[0.1, 0.1, 0.1]",
        "reasons": "[]",
        "bounds": json.dumps({"t": [t0, (t0 + t1) / 2, t1], "lo": [[lo] * 3] * 2, "hi": [[hi] * 3] * 2}),
    }
    values.update(over)
    values = {k: v for k, v in values.items() if v is not None}
    return DiagnosticArray(
        status=[
            DiagnosticStatus(
                name=f"{robot}/deformation_planner", values=[KeyValue(key=k, value=v) for k, v in values.items()]
            )
        ]
    )


def publish_when_matched(ros_graph, pub, msg) -> None:
    """Publish ``msg`` once the referee's subscription has matched ``pub`` (volatile)."""
    ros_graph.wait_for_subscribers([pub])
    pub.publish(msg)


@pytest.mark.slow
def test_referee_counts_throws_checks_torques_publishes_score_and_writes_summary(ros_graph, tmp_path):
    scores, lock = [], threading.Lock()

    def on_score(m: DiagnosticArray):
        (st,) = m.status
        with lock:
            scores.append(
                (m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, st.level, {kv.key: kv.value for kv in st.values})
            )

    node = ros_graph.node
    node.create_subscription(
        DiagnosticArray, "/referee/score", on_score, QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    )
    summary = tmp_path / "referee.json"
    referee = cells.cell_node(
        "volley_referee", "referee", "referee", params_file="referee.yaml", parameters={"summary_file": str(summary)}
    )
    thrower = cells.cell_node(
        "volley_sim",
        "puck_thrower",
        "puck_thrower",
        params_file="puck_thrower.yaml",
        parameters={
            "mode": "schedule",
            "period": 0.4,
            "first_throw_at": 1.6,
            "max_throws": 3,
            "target": "alternate",
            "seed": 3,
        },
    )
    sim = cells.sim_node()
    sim.parameters["max_sim_time"] = MAX_SIM_TIME

    # The referee and the thrower first, the rest once the referee listens: the thrower's
    # set_states reach only the readers it has matched when it throws (a CI run lost the
    # first one to the referee when both came up with the sim: a teleport counted as a reset).
    ros_graph.start([referee, thrower])
    ros_graph.wait_for_topics(["/referee/score"], timeout=30)
    deadline = time.monotonic() + 30
    while (
        node.count_subscribers("/sim/puck/set_state") < 1
        or node.count_subscribers("/left/feasibility") < 1
        or node.count_publishers("/sim/puck/set_state") < 1
    ):
        assert time.monotonic() < deadline, "referee never subscribed, or the thrower never advertised"
        time.sleep(0.05)
    feas = {r: node.create_publisher(DiagnosticArray, f"/{r}/feasibility", RELIABLE) for r in ("left", "right")}
    publish_when_matched(
        ros_graph, feas["left"], feasibility("left", "bad", 0.0, 1.0, -1.0, 1.0, bounds=None)
    )  # no bounds
    bad_request = MultiDOFJointTrajectory()
    bad_request.header.frame_id = "table"  # not right_base
    publish_when_matched(
        ros_graph, node.create_publisher(MultiDOFJointTrajectory, "/right/hit_request", RELIABLE), bad_request
    )
    assert ros_graph.group.wait_for_output("referee", "rejected /left/feasibility: values[bounds]", 10)
    assert ros_graph.group.wait_for_output("referee", "rejected /right/hit_request: header.frame_id", 10)
    # a joint state whose applied torques are NaN: its positions count, its efforts do not
    bad_state = JointState(
        name=[f"left_joint_{i}" for i in (1, 2, 3)],
        position=[0.0] * 3,
        velocity=[0.0] * 3,
        effort=[float("nan"), 0.0, 0.0],
    )
    publish_when_matched(ros_graph, node.create_publisher(JointState, "/left/joint_states", RELIABLE), bad_state)
    assert ros_graph.group.wait_for_output("referee", "rejected /left/joint_states: effort", 10)
    ros_graph.start([sim, *cells.controller_nodes()])

    # Once the referee hears both controllers: plans for a window starting 1.2 s ahead of the
    # score's sim time. On this shared machine the referee can lag up to its 1000-message
    # queues (1 s of sim time) behind the sim; the plan arrives behind the effort commands
    # already queued, so the window must start later than that lag minus the referee's
    # torque_check_delay (0.2 s), or its first samples are checked before the plan is known.
    deadline = time.monotonic() + 60
    while True:
        with lock:
            last = scores[-1] if scores else None
        if last and int(last[2]["efforts/left"]) > 0 and int(last[2]["efforts/right"]) > 0:
            break
        assert time.monotonic() < deadline, f"the referee never heard both controllers: {last}"
        time.sleep(0.02)
    t0 = round(last[0] + 1.2, 3)  # stamp = the newest ground truth the referee heard
    t1 = round(t0 + 0.3, 3)
    # The last score the probe gets is a periodic one (on SIGTERM the context is down before
    # the summary): efforts younger than torque_check_delay (0.2 s) at the end are checked only
    # in finish(), so the window must end before that plus a score period. In one loaded CI
    # run it ended 0.1-0.3 s before a 3.8 s end: the last score counted 298 of 299 samples.
    assert t1 < MAX_SIM_TIME - 0.4, f"the graph came up too late (sim time {last[0]})"
    publish_when_matched(ros_graph, feas["left"], feasibility("left", "probe-left", t0, t1, -18.4, 18.4))
    publish_when_matched(ros_graph, feas["right"], feasibility("right", "probe-right", t0, t1, 0.0, 0.0))

    deadline = time.monotonic() + 60
    while ros_graph.group.poll()["air_table_sim"] is None:  # max_sim_time ends the sim
        assert time.monotonic() < deadline, "sim did not reach max_sim_time"
        time.sleep(0.1)
    time.sleep(0.5)  # the last messages drain
    assert not summary.exists(), "summary written before the end of the run"

    ros_graph.stop_node("referee")  # SIGTERM: the summary is written
    out = ros_graph.group.output("referee")

    # --- the summary file: once, complete, no temporary left behind
    assert [p.name for p in tmp_path.iterdir()] == ["referee.json"]
    data = json.loads(summary.read_text())
    assert sum("summary:" in line for line in out) == 1
    assert any(f"written to {summary}" in line for line in out), out[-5:]
    assert data["t_end"] == pytest.approx(MAX_SIM_TIME, abs=0.01)
    # DDS discovery under load can take a second of sim time: the referee counts from the
    # first ground truth it hears. The sim's publishers keep 10 samples (reliable, KEEP_LAST):
    # a reader starved for more than 10 ms of sim time on this shared machine loses some,
    # and the referee must account for every one of them.
    c = data["counts"]
    expected = round(data["t_end"] * 1000) - round(data["t_first"] * 1000) + 1
    assert c["samples"] + c["missed_samples"] == expected, c
    assert c["missed_samples"] <= 0.1 * expected, f"the referee lost too much ground truth: {c}"

    # --- throws: every set_state the sim applied (while the referee listened) is a throw at that step
    thrown = [THROW.search(line).groups() for line in ros_graph.group.output("puck_thrower") if THROW.search(line)]
    applied = [
        float(APPLIED.search(line).group(1)) for line in ros_graph.group.output("air_table_sim") if APPLIED.search(line)
    ]
    assert len(applied) == len(thrown) == 3, (thrown, applied)
    t_first = data["t_first"]
    heard = [t for t in applied if t + 0.001 >= t_first - 1e-6]  # ground truth after it reached the referee
    assert len(heard) >= 2, f"the referee heard the ground truth only from t={t_first} s on"
    throws = [e for e in data["events"] if e["kind"] == "throw"]
    # A throw applied shortly before the referee's first ground truth still counts, at that
    # first sample (its set_state arrived, and the puck is where it says) -- a throw earlier
    # than the set_state window cannot.
    assert len(heard) <= len(throws) <= len(applied), (applied, t_first, data["events"])
    assert data["score"]["throws"] == len(throws)
    matched = list(zip(throws, applied[len(applied) - len(throws) :], thrown[len(thrown) - len(throws) :]))
    for e, t_applied, th in matched:
        assert e["target"] == th[1]
        assert e["t"] == pytest.approx(max(t_applied + 0.001, t_first), abs=1e-6)  # the first step after it
    assert data["counts"]["set_state_not_applied"] == 0
    # every throw starts a rally; all but the last end at the latest with the next throw
    assert len(data["rallies"]) + (data["rally_open"] is not None) == len(throws)
    assert {r["reason"] for r in data["rallies"]} <= {
        "rethrown",
        "landed",
        "not_returned",
        "net_fault",
        "out",
        "reach_over",
    }

    # --- torque check against the probe's plans, with the controllers' real commands
    assert data["node"]["rejected"] == {
        "/left/feasibility: values[bounds]": 1,
        "/right/hit_request: header.frame_id": 1,
        "/left/joint_states: effort": 1,
    }
    n_window = round((t1 - t0) * 1000) + 1  # effort commands stamped in [t0, t1]
    left, right = data["torque"]["left"], data["torque"]["right"]
    for st in (left, right):  # (lost on the way as above: rarely a few)
        # every command of the window is checked, or was lost on the way and counted as missed,
        # or is one of the plan's own start/end samples (counted apart as boundary), or came
        # after a step the sim held (a lockstep miss on a loaded machine: after_held)
        assert (
            n_window - st["missed"] - st["boundary"] - st["after_held"] <= st["checked"] <= n_window
            and st["checked"] > 0
        ), (t0, t1, last, st)
        assert (
            st["received"] == st["checked"] + st["unplanned"] + st["boundary"] + st["during_contact"] + st["after_held"]
            and st["outside_bounds_grid"] == 0
        ), st
    assert (left["violations"], left["plans_execute"]) == (0, 1), left
    assert right["violations"] == right["checked"], right
    assert 0.0 < right["max_excess"] <= 18.4
    assert t0 <= right["worst"]["t"] <= t1
    assert [e["robot"] for e in data["events"] if e["kind"] == "torque_violation"] == ["right"]
    assert any("torque outside its certified bound: right" in line for line in out)

    # --- the score topic: every 0.1 s of sim time and on events, the final counts
    with lock:
        got = list(scores)
    stamps = [s for s, _, _ in got if s > 0]
    assert stamps == sorted(stamps)
    # every 0.1 s of sim time; a starved referee may skip one period (it publishes on the sim
    # time it has processed), never more
    assert max(b - a for a, b in zip(stamps, stamps[1:])) <= 0.25
    final = got[-1][2]
    assert final["throws"] == str(len(throws))
    assert final["torque_violations/right"] == str(right["checked"]) and final["torque_violations/left"] == "0"
    assert final["rejected//left/feasibility: values[bounds]"] == "1"
    assert {"rally_length", "max_rally_length", "hits/left", "returns/right", "net_faults/left", "outs/right"} <= set(
        final
    )
    # rejected input: WARN; a torque outside its certified bound: ERROR
    assert got[0][1] == DiagnosticStatus.WARN and got[-1][1] == DiagnosticStatus.ERROR

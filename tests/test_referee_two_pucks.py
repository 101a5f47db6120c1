"""referee with two pucks (juggling): the real referee process with pucks:=[puck, puck2], fed
by this probe over DDS exactly as the sim and the planners would feed it -- ground truth of
both pucks on /sim/puck/ground_truth and /sim/puck2/ground_truth (1 kHz, child_frame_id =
the puck), their set_states (the throws), both arms' joint states at rest, hit requests of
the left robot and the right robot's effort commands with a feasibility record.

The pucks' flights are scripted in the referee's own free-flight model (juggle_script, also
used by the library tests): both robots hit both pucks in turn, then puck2 goes into the net.
The probe streams them in 50 ms slices of sim time and waits for the referee's score to
follow, so no queue overflows on a loaded machine and the counts are exact.
"""

from __future__ import annotations

import json
import sys
import threading
import time
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory

from volley_bringup import cells
from volley_description import joint_names, load_cell

_SIM_TESTS = str(Path(__file__).resolve().parents[1] / "ros_ws" / "src" / "volley_referee" / "test")
if _SIM_TESTS not in sys.path:
    sys.path.insert(0, _SIM_TESTS)
import juggle_script as J  # noqa: E402

pytestmark = pytest.mark.timeout(180)
PUCKS = ["puck", "puck2"]
DEEP = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
T_END = 4.4
SLICE = 50  # steps (ms of sim time) per slice


def _stamp(header, t: float) -> None:
    header.stamp.sec, header.stamp.nanosec = divmod(int(round(t * 1e9)), 1_000_000_000)


def odometry(name: str, t: float, x, y, vx, vy, child=None) -> Odometry:
    m = Odometry()
    _stamp(m.header, t)
    m.header.frame_id, m.child_frame_id = "table", name if child is None else child
    m.pose.pose.position.x, m.pose.pose.position.y = float(x), float(y)
    m.pose.pose.orientation.w = 1.0
    m.twist.twist.linear.x, m.twist.twist.linear.y = float(vx), float(vy)
    return m


def joint_state(names, t: float, position=None, velocity=None, effort=None) -> JointState:
    m = JointState()
    _stamp(m.header, t)
    m.name = list(names)
    m.position = list(position or [])
    m.velocity = list(velocity or [])
    m.effort = list(effort or [])
    return m


def feasibility(robot, plan_id, t0, tm, t1, lo, hi) -> DiagnosticArray:
    values = {
        "plan_id": plan_id,
        "verdict": "execute",
        "motion_id": "probe",
        "compute_time_ms": "1.0",
        "t_request": str(t0 - 0.1),
        "t_start": str(t0),
        "t_hit": str(tm),
        "t_final": str(t1),
        "min_margin": "[0.1, 0.1, 0.1]",
        "reasons": "[]",
        "bounds": json.dumps({"t": [t0, tm, t1], "lo": [[lo] * 3] * 2, "hi": [[hi] * 3] * 2}),
    }
    return DiagnosticArray(
        status=[
            DiagnosticStatus(
                name=f"{robot}/deformation_planner", values=[KeyValue(key=k, value=v) for k, v in values.items()]
            )
        ]
    )


def test_referee_with_two_pucks_counts_the_juggle_per_puck_and_one_torque_check(ros_graph, tmp_path):
    from volley_common.hit_request import HitRequest, to_msg

    cell = load_cell()
    a, b = J.juggle(cell, PUCKS)
    scripts = {"puck": a, "puck2": b}
    scores, lock = [], threading.Lock()

    def on_score(m: DiagnosticArray):
        (st,) = m.status
        with lock:
            scores.append((st.level, st.message, {kv.key: kv.value for kv in st.values}))

    node = ros_graph.node
    node.create_subscription(DiagnosticArray, "/referee/score", on_score, DEEP)
    summary = tmp_path / "referee.json"
    # the torque window below is laid out for a 50 ms guard after the contact
    referee = cells.cell_node(
        "volley_referee",
        "referee",
        "referee",
        params_file="referee.yaml",
        parameters={"summary_file": str(summary), "pucks": PUCKS, "contact_guard_after": 0.05},
    )
    bad = cells.cell_node(
        "volley_referee", "referee", "referee_bad", params_file="referee.yaml", parameters={"pucks": ["puck", "puck"]}
    )
    ros_graph.start([referee, bad])

    gt = {n: node.create_publisher(Odometry, f"/sim/{n}/ground_truth", DEEP) for n in PUCKS}
    sets = {n: node.create_publisher(Odometry, f"/sim/{n}/set_state", RELIABLE) for n in PUCKS}
    joints = {r: node.create_publisher(JointState, f"/{r}/joint_states", DEEP) for r in J.ROBOTS}
    effort = node.create_publisher(JointState, "/right/effort_command", DEEP)
    feas = node.create_publisher(DiagnosticArray, "/right/feasibility", RELIABLE)
    requests = node.create_publisher(MultiDOFJointTrajectory, "/left/hit_request", RELIABLE)
    ros_graph.wait_for_subscribers([*gt.values(), *sets.values(), *joints.values(), effort, feas, requests])

    # A repeated puck name is a bad parameter: that referee says so and exits 2.
    deadline = time.monotonic() + 30
    while ros_graph.group.poll()["referee_bad"] is None:
        assert time.monotonic() < deadline, "referee_bad still running"
        time.sleep(0.05)
    assert ros_graph.group.poll()["referee_bad"] == 2
    assert any("parameter pucks" in line and "more than once" in line for line in ros_graph.group.output("referee_bad"))

    # Rejected, naming the field: puck2's topic carrying another puck.
    gt["puck2"].publish(odometry("puck2", 0.2, 0.0, 0.8, 0.0, 0.0, child="puck"))
    assert ros_graph.group.wait_for_output("referee", "rejected /sim/puck2/ground_truth: child_frame_id", 15)

    # The right robot's plan around puck2's hit at 2.85 s: |tau| <= 1 certified; the probe's
    # commands are 5 Nm through the contact window and 3 Nm once outside it (2.75 s).
    feas.publish(feasibility("right", "probe-right", 2.7, 2.85, 3.0, -1.0, 1.0))
    # The left robot's requests for its first hit of each puck (the paddle rests: the exact state)
    x, y, phi = cell.params["arm"]["rest_task"]
    for t_request, t_hit in ((1.0, a.contacts[0]), (1.5, b.contacts[0])):
        requests.publish(to_msg(HitRequest("left", t_request, t_hit, (x, y, phi), (0.0, 0.0, 0.0))))
    assert ros_graph.group.wait_for_output("referee", "referee for", 1)

    rest = {r: [float(v) for v in cell.rest_q(r)] for r in J.ROBOTS}
    names = {r: joint_names(r) for r in J.ROBOTS}
    steps = J.events_by_step(list(scripts.values()), T_END)
    k0, k1 = 500, int(round(T_END * 1000))

    stamps = {n: [sm[0] for sm in sc.samples] for n, sc in scripts.items()}

    def behind(t_sent: float, lag: float) -> str | None:
        """None once the referee's score shows every puck's ground truth sent up to
        ``t_sent`` heard up to ``lag`` behind; else what it still lacks."""
        with lock:
            v = scores[-1][2] if scores else {}
        for n in PUCKS:
            sent = [t for t in stamps[n] if 0.5 - 1e-9 <= t <= t_sent + 1e-9]
            key = "t" if n == PUCKS[0] else f"{n}/t"
            if sent and float(v.get(key, -1.0)) < sent[-1] - lag:
                return f"{n}: heard {v.get(key)}, sent up to {sent[-1]}"
        return None

    for start in range(k0, k1 + 1, SLICE):
        for k in range(start, min(start + SLICE, k1 + 1)):
            t = k / 1000
            if k % 10 == 0:
                for r in J.ROBOTS:
                    joints[r].publish(joint_state(names[r], t, rest[r], [0.0] * 3))
            for kind, name, v in steps.get(k, []):
                msg = odometry(name, *v)
                (sets if kind == "set_state" else gt)[name].publish(msg)
            if 2650 <= k <= 3050:
                tau = 5.0 if 2849 <= k <= 2890 else 3.0 if k == 2750 else 0.0
                effort.publish(joint_state(names["right"], t, effort=[tau, 0.0, 0.0]))
        t_sent = min(start + SLICE - 1, k1) / 1000
        deadline = time.monotonic() + 30
        while (lacking := behind(t_sent, 0.15)) is not None:
            assert time.monotonic() < deadline, f"the referee does not follow: {lacking}"
            time.sleep(0.005)
    deadline = time.monotonic() + 30
    while (lacking := behind(T_END, 0.1)) is not None:
        assert time.monotonic() < deadline, f"the referee stopped: {lacking}"
        time.sleep(0.02)
    time.sleep(0.3)

    ros_graph.stop_node("referee")  # SIGTERM: the summary is written
    out = ros_graph.group.output("referee")
    data = json.loads(summary.read_text())

    # --- every sample heard, per puck
    for n, s in scripts.items():
        c = data["pucks"][n]["counts"]
        assert c["samples"] == sum(1 for sm in s.samples if 0.5 - 1e-9 <= sm[0] <= T_END + 1e-9), (n, c)
        assert (c["missed_samples"], c["unexplained_impulses"], c["set_state_not_applied"]) == (0, 0, 0), (n, c)
    assert data["counts"] == data["pucks"]["puck"]["counts"]

    # --- the juggle: 6 hits in a row over both pucks, puck2's net fault, then 1 more
    j = data["juggle"]
    assert (j["hits"], j["max_hits_in_a_row"], j["hits_in_a_row"]) == (7, 6, 1), j
    assert [(f["puck"], f["reason"], f["loser"], f["hits_in_a_row"]) for f in j["faults"]] == [
        ("puck2", "net_fault", "left", 6)
    ]
    hits = [(e["puck"], e["robot"]) for e in data["events"] if e["kind"] == "hit"]
    assert hits == [
        ("puck", "left"),
        ("puck2", "left"),
        ("puck", "right"),
        ("puck2", "right"),
        ("puck", "left"),
        ("puck2", "left"),
        ("puck", "right"),
    ]

    # --- per puck: top-level = the first puck, "pucks" = each
    assert data["rally_open"]["length"] == 3 and data["rallies"] == []
    p2 = data["pucks"]["puck2"]
    assert [(r["reason"], r["loser"], r["length"]) for r in p2["rallies"]] == [("net_fault", "left", 2)]
    s = data["score"]
    assert (s["throws"], s["puck2/throws"], s["hits/left"], s["puck2/hits/left"]) == (1, 1, 2, 2)
    # each first left hit took its own puck's request
    first_left = {n: next(h for h in data["pucks"][n]["hits"] if h["robot"] == "left") for n in PUCKS}
    for n, h in first_left.items():
        assert h["request"]["t_hit"] == pytest.approx(scripts[n].contacts[0]), (n, h["request"])
        assert h["at_closest"]["position_error_mm"] < 1e-6
    assert (s["hits_matched/left"], s["puck2/hits_matched/left"]) == (1, 1)

    # --- one torque check: the window around puck2's hit counts apart, 2.75 s is a violation
    st = data["torque"]["right"]
    assert (st["violations"], st["boundary"], st["received"]) == (1, 2, 401), st
    assert st["worst"]["t"] == pytest.approx(2.75) and st["during_contact_max_excess"] == pytest.approx(4.0)
    assert 50 <= st["during_contact"] <= 55 and st["checked"] == 301 - 2 - st["during_contact"]

    # --- the score topic and the log
    with lock:
        level, message, final = scores[-1]
    assert (final["juggle/hits"], final["juggle/max_hits_in_a_row"], final["juggle/hits_in_a_row"]) == ("7", "6", "1")
    assert final["puck2/hits/left"] == "2" and final["puck2/rallies_ended"] == "1" and final["throws"] == "1"
    assert final["rejected//sim/puck2/ground_truth: child_frame_id"] == "1"
    assert "juggle 1 hits in a row (max 6)" in message and level == DiagnosticStatus.ERROR
    (line,) = [line for line in out if "summary:" in line]
    assert "juggle (2 pucks): 7 hits, max 6 in a row (now 1), 1 faults" in line, line
    assert "puck2: 1 throws, 1 rallies (max length 2), hits left 2, right 1" in line, line


@pytest.mark.slow
def test_referee_follows_both_pucks_of_the_real_two_puck_sim(ros_graph, tmp_path):
    """The topic contract with air_table_sim pucks:=[puck, puck2]: a puck_thrower per puck,
    the controllers holding rest; the referee hears both ground truths (child_frame_id = the
    puck, nothing rejected) and counts each puck's throw in its own game."""
    summary = tmp_path / "referee.json"
    referee = cells.cell_node(
        "volley_referee",
        "referee",
        "referee",
        params_file="referee.yaml",
        parameters={"summary_file": str(summary), "pucks": PUCKS},
    )
    throwers = [
        cells.cell_node(
            "volley_sim",
            "puck_thrower",
            f"puck_thrower_{n}",
            params_file="puck_thrower.yaml",
            parameters={
                "mode": "schedule",
                "period": 5.0,
                "first_throw_at": t,
                "max_throws": 1,
                "target": "right",
                "seed": i,
                "puck": n,
            },
        )
        for i, (n, t) in enumerate((("puck", 2.0), ("puck2", 2.4)))
    ]
    sim = cells.sim_node()
    sim.parameters.update({"pucks": PUCKS, "max_sim_time": 3.5})
    ros_graph.start([referee])
    ros_graph.wait_for_topics(["/referee/score"], timeout=30)
    node = ros_graph.node
    deadline = time.monotonic() + 30
    while any(
        node.count_subscribers(f"/sim/{n}/{topic}") < 1 for n in PUCKS for topic in ("ground_truth", "set_state")
    ):
        assert time.monotonic() < deadline, "referee never subscribed to both pucks"
        time.sleep(0.05)
    ros_graph.start([*throwers, sim, *cells.controller_nodes()])
    deadline = time.monotonic() + 90
    while ros_graph.group.poll()["air_table_sim"] is None:  # max_sim_time ends the sim
        assert time.monotonic() < deadline, "sim did not reach max_sim_time"
        time.sleep(0.1)
    time.sleep(0.5)
    ros_graph.stop_node("referee")  # SIGTERM: the summary is written
    data = json.loads(summary.read_text())
    assert data["node"]["rejected"] == {}, data["node"]["rejected"]
    for n in PUCKS:
        p = data["pucks"][n]
        assert p["t_end"] == pytest.approx(3.5, abs=0.01), (n, p["t_end"])
        assert p["counts"]["samples"] > 1000 and p["counts"]["set_state_not_applied"] == 0, (n, p["counts"])
        assert p["counts"]["throws"] == 1, (n, p["counts"], [e for e in data["events"] if e.get("puck") == n][:5])
        (throw,) = [e for e in data["events"] if e["kind"] == "throw" and e["puck"] == n]
        assert throw["target"] == "right"
    s = data["score"]
    assert (s["throws"], s["puck2/throws"]) == (1, 1)
    assert {"juggle/hits", "juggle/hits_in_a_row", "juggle/max_hits_in_a_row", "puck2/rally_length"} <= set(s)

"""``volley report`` (volley_bringup.report / report_data) on a bag of a real run.

The bag is made here from the real pieces, no mocks and no hand-written CDR:

- the planner: ``volley_planner.online.online_planner.OnlinePlanner`` over ``Algorithm1`` and the
  motion database answers the paper example's hit request (Sec. V-D: hit (1.1, 0.5, 0.64),
  ẋ_h = (-1, 0.7, 0), 0.375 s after the motion start), and a second, stale request (a stop);
- the cell: ``volley_sim.sim_core.AirTableSim`` (MuJoCo, 1 ms) with a puck thrown so that it
  meets the paddle at the hit, and per arm the CT+PD law ``volley_control.ct_pd`` tracking the
  published trajectory through the controller's own interpolation (``volley_control.reference``),
  exactly as ct_pd_controller_node does (effort stamped with the joint state's stamp, reference
  and tracking error e = q - q_d every step);
- the hit strategy's prediction: ``volley_perception.flight_predictor.FlightPredictor``;
- the referee: ``volley_referee.referee.Referee`` fed the same samples; its score goes out as
  referee_node's ``/referee/score`` DiagnosticArray (counters + last_event);

each message a real rclpy message serialized with ``rclpy.serialization.serialize_message``
and written with rosbags' rosbag2 Writer (version 9, MCAP). Then the report's figure DATA is
checked against what was written.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from volley_bringup import report, report_data

pytestmark = pytest.mark.timeout(240)
DT_NS = 1_000_000
ROBOTS = ("left", "right")
T_REQUEST = 0.1  # s: the paper example is requested at 0.1 s ...
T_HIT = 0.675  # ... for a hit 0.375 s after the earliest start (0.1 s + 0.2 s budget)
BUDGET = 0.2  # sim s (generous: the machine is shared)
T_THROW = 0.325  # the puck is thrown 0.35 s before the hit
FLIGHT = T_HIT - T_THROW
STALE_AT = 0.9  # a request whose hit is too close: a stop verdict
STEPS = 1260  # 1.26 s of sim time (the plan ends at 1.2 s)


def _stamp(msg_stamp, t) -> None:
    ns = int(round(t * 1e9)) if isinstance(t, float) else int(t)
    msg_stamp.sec, msg_stamp.nanosec = divmod(ns, 1_000_000_000)


def _diag(name, values, t, level=0, message=""):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    arr = DiagnosticArray(
        status=[
            DiagnosticStatus(
                level=level,
                name=name,
                hardware_id="volley_cell",
                message=message,
                values=[KeyValue(key=k, value=v) for k, v in values],
            )
        ]
    )
    _stamp(arr.header.stamp, t)
    return arr


def _score_values(score: dict, last_event: str):
    """The KeyValues of referee_node.score_array."""
    vals = [
        (k, (f"{v:.6g}" if isinstance(v, float) else str(v).lower() if isinstance(v, bool) else str(v)))
        for k, v in score.items()
    ]
    return vals + [("last_event", last_event)]


def write_run_bag(path: Path) -> dict:
    """Run the cell for STEPS ms and record it; returns what was written (for the checks)."""
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry, Path as PathMsg
    from rclpy.serialization import serialize_message
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory as JointTrajectoryMsg, JointTrajectoryPoint

    from volley_control.ct_pd import ComputedTorquePD
    from volley_control.reference import Reference, build_trajectory, hold
    from volley_description import joint_names, load_cell
    from volley_description.arm_model import build_arm_model
    from volley_planner.algorithm1.algorithm1 import Algorithm1
    from volley_perception.flight_predictor import FlightPredictor, PuckState as PredState
    from volley_common.hit_request import HitRequest, to_msg
    from volley_planner.strategy.impact_model import paddle_from_task
    from volley_planner.database.motion_database import MotionDatabase
    from volley_planner.online.online_planner import OnlineConfig, OnlinePlanner
    from volley_planner.database.optimal_motion import PAPER_HIT, PAPER_HIT_VELOCITY
    from volley_referee.referee import Referee, parse_feasibility
    from volley_sim.sim_core import AirTableSim, PuckState

    store = get_typestore(Stores.ROS2_JAZZY)
    cell = load_cell()
    sim = AirTableSim()
    laws = {r: ComputedTorquePD(build_arm_model(cell, r)) for r in ROBOTS}
    joint_range = {r: build_arm_model(cell, r).joint_range for r in ROBOTS}
    refs = {r: Reference(hold(cell.rest_q(r))) for r in ROBOTS}
    online = OnlinePlanner(Algorithm1(MotionDatabase.load(), cell), "left", OnlineConfig(compute_budget=BUDGET))
    referee = Referee(cell)
    written = {
        "effort": {r: [] for r in ROBOTS},
        "error": {r: [] for r in ROBOTS},
        "feasibility": [],
        "trajectory": None,
        "predictions": [],
        "truth": [],
        "requests": [],
        "score": [],
    }

    # the throw: free flight (in-plane gravity) onto the puck position at the hit, arriving along -n
    paddle = paddle_from_task(cell, "left", PAPER_HIT, PAPER_HIT_VELOCITY)
    standoff = cell.params["puck"]["radius"] + cell.params["arm"]["paddle_half_size"][1]
    p_hit = np.array([paddle.x, paddle.y]) + standoff * paddle.normal
    g = np.array([0.0, -cell.gravity_in_plane])
    v_arrive = -0.75 * paddle.normal
    v0 = v_arrive - g * FLIGHT
    p0 = p_hit - v0 * FLIGHT - 0.5 * g * FLIGHT**2
    throw = PuckState(float(p0[0]), float(p0[1]), 0.0, float(v0[0]), float(v0[1]), 0.0)
    written.update(throw=throw, puck_at_hit=p_hit)
    predictor = FlightPredictor(cell)

    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {}

        def write(topic, msgtype, msg, t):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
            # log time: a wall-clock-like offset, as bag_recorder logs receive times by default
            writer.write(conns[topic], 1_700_000_000_000_000_000 + int(round(t * 1e9)), serialize_message(msg))

        def publish_prediction(t, state):
            pred = predictor.predict(PredState(state.x, state.y, state.vx, state.vy), horizon=T_HIT - t + 0.05, t0=t)
            ts = np.arange(t, T_HIT + 0.05, 0.01)
            xy = pred.states_at(ts)[:, :2]
            msg = PathMsg()
            msg.header.frame_id = "table"
            _stamp(msg.header.stamp, t)
            for tk, (x, y) in zip(ts, xy):
                ps = PoseStamped()
                ps.header.frame_id = "table"
                _stamp(ps.header.stamp, float(tk))
                ps.pose.position.x, ps.pose.position.y = float(x), float(y)
                ps.pose.orientation.w = 1.0
                msg.poses.append(ps)
            write("/left/puck_prediction", "nav_msgs/msg/Path", msg, t)
            written["predictions"].append((t, ts, xy))

        def plan(req, now):
            msg = to_msg(req)
            write("/left/hit_request", "trajectory_msgs/msg/MultiDOFJointTrajectory", msg, now)
            written["requests"].append(req)
            referee.add_hit_request(req)
            d = online.decide(req, now)
            if d.verdict == "execute":
                arr = d.trajectory
                traj = JointTrajectoryMsg(joint_names=joint_names("left"))
                _stamp(traj.header.stamp, int(arr.start_ns))
                for k in range(len(arr.times_from_start_ns)):
                    pt = JointTrajectoryPoint(
                        positions=arr.positions[k].tolist(),
                        velocities=arr.velocities[k].tolist(),
                        accelerations=arr.accelerations[k].tolist(),
                    )
                    pt.time_from_start.sec, pt.time_from_start.nanosec = divmod(
                        int(arr.times_from_start_ns[k]), 1_000_000_000
                    )
                    traj.points.append(pt)
                d = online.commit(d, now)
                assert d.verdict == "execute", d.reasons
                write("/left/joint_trajectory", "trajectory_msgs/msg/JointTrajectory", traj, now)
                pts = traj.points
                refs["left"].splice(
                    build_trajectory(
                        joint_names("left"),
                        traj.joint_names,
                        arr.start_ns,
                        [p.time_from_start.sec * 1_000_000_000 + p.time_from_start.nanosec for p in pts],
                        [p.positions for p in pts],
                        [p.velocities for p in pts],
                        [p.accelerations for p in pts],
                        joint_range["left"],
                    ),
                    int(round(now * 1e9)),
                    0.01,
                    0.1,
                    5_000_000,
                )
                written["trajectory"] = arr
            values = d.feasibility_values()
            write(
                "/left/feasibility",
                "diagnostic_msgs/msg/DiagnosticArray",
                _diag("left/deformation_planner", values, now, message=d.message),
                now,
            )
            written["feasibility"].append(dict(values))
            referee.add_feasibility(parse_feasibility("left", dict(values)))

        last_event = ""
        for _ in range(STEPS + 1):
            t_ns = sim.time_ns
            t = t_ns * 1e-9
            if t_ns == int(round(T_REQUEST * 1e9)):
                plan(HitRequest("left", T_REQUEST, T_HIT, np.array(PAPER_HIT), np.array(PAPER_HIT_VELOCITY)), t)
            if t_ns == int(round(STALE_AT * 1e9)):
                plan(HitRequest("left", STALE_AT, STALE_AT + 0.05, np.array([1.0, 0.4, 0.5]), np.zeros(3)), t)
            if t_ns == int(round(T_THROW * 1e9)):
                sim.set_puck_state(throw)
                od = Odometry()
                od.header.frame_id, od.child_frame_id = "table", "puck"
                _stamp(od.header.stamp, t_ns)
                od.pose.pose.position.x, od.pose.pose.position.y = throw.x, throw.y
                od.pose.pose.orientation.w = 1.0
                od.twist.twist.linear.x, od.twist.twist.linear.y = throw.vx, throw.vy
                write("/sim/puck/set_state", "nav_msgs/msg/Odometry", od, t)
                referee.add_set_state(t, throw.x, throw.y, throw.vx, throw.vy)
                publish_prediction(t, sim.puck_state())
            if t_ns == int(round((T_THROW + 0.1) * 1e9)):
                publish_prediction(t, sim.puck_state())
            s = sim.puck_state()
            od = Odometry()
            od.header.frame_id, od.child_frame_id = "table", "puck"
            _stamp(od.header.stamp, t_ns)
            od.pose.pose.position.x, od.pose.pose.position.y = s.x, s.y
            od.pose.pose.orientation.z, od.pose.pose.orientation.w = math.sin(s.yaw / 2), math.cos(s.yaw / 2)
            od.twist.twist.linear.x, od.twist.twist.linear.y, od.twist.twist.angular.z = s.vx, s.vy, s.wz
            write("/sim/puck/ground_truth", "nav_msgs/msg/Odometry", od, t)
            written["truth"].append((t, s.x, s.y))
            referee.add_puck(t, s.x, s.y, s.vx, s.vy)
            for r in ROBOTS:
                q, qd = sim.arm_state(r)
                names = joint_names(r)
                js = JointState(name=names, position=q.tolist(), velocity=qd.tolist(), effort=sim.torque[r].tolist())
                _stamp(js.header.stamp, t_ns)
                write(f"/{r}/joint_states", "sensor_msgs/msg/JointState", js, t)
                referee.add_paddle(r, t, q, qd)
                # ct_pd_controller_node._on_state
                d = refs[r].desired(t_ns)
                tau = np.clip(laws[r].torque(q, qd, d.q, d.qd, d.qdd), -cell.tau_nom, cell.tau_nom)
                cmd = JointState(name=names, effort=tau.tolist())
                _stamp(cmd.header.stamp, t_ns)
                write(f"/{r}/effort_command", "sensor_msgs/msg/JointState", cmd, t)
                referee.add_effort(r, t, tau)
                ref = JointState(
                    name=names,
                    position=d.q.tolist(),
                    velocity=d.qd.tolist(),
                    effort=laws[r].feed_forward(d.q, d.qd, d.qdd).tolist(),
                )
                _stamp(ref.header.stamp, t_ns)
                write(f"/{r}/reference", "sensor_msgs/msg/JointState", ref, t)
                err = JointState(name=names, position=(q - d.q).tolist(), velocity=(qd - d.qd).tolist())
                _stamp(err.header.stamp, t_ns)
                write(f"/{r}/tracking_error", "sensor_msgs/msg/JointState", err, t)
                written["effort"][r].append((t_ns, tau))
                written["error"][r].append((t_ns, q - d.q, qd - d.qd))
                sim.apply_effort(r, tau)
            events = referee.poll_events()
            if events:
                ev = events[-1]
                last_event = f"{ev.kind} {ev.robot or ''} t={ev.t:.3f}".replace("  ", " ")
                written["score"].append((t, [e.kind for e in events], referee.score()))
                write(
                    "/referee/score",
                    "diagnostic_msgs/msg/DiagnosticArray",
                    _diag("referee", _score_values(referee.score(), last_event), t),
                    t,
                )
            sim.step()
        referee.finish()
        written["referee_events"] = [(e.kind, e.robot, e.t) for e in referee.events]
    return written


def copy_bag(src: Path, dst: Path, drop: set) -> None:
    """The same bag without the topics in ``drop`` (raw bytes copied, nothing re-serialized)."""
    from rosbags.rosbag2 import Reader, StoragePlugin, Writer

    with Reader(src) as reader, Writer(dst, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {
            c.id: writer.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data, rihs01=c.digest)
            for c in reader.connections
            if c.topic not in drop
        }
        for c, t, raw in reader.messages():
            if c.id in conns:
                writer.write(conns[c.id], t, raw)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("report")
    bag = folder / "run"
    t0 = time.perf_counter()
    written = write_run_bag(bag)
    written["write_seconds"] = time.perf_counter() - t0
    return bag, written


@pytest.fixture(scope="module")
def made(run, tmp_path_factory):
    bag, _ = run
    out = tmp_path_factory.mktemp("out") / "report"
    t0 = time.perf_counter()
    res = report.make_report(bag, out, progress=False)
    res.wall = time.perf_counter() - t0
    print(f"\nreport of a {STEPS} ms bag: {res.wall:.2f} s")
    return res


# ------------------------------------------------------------------------------ the run itself
def test_the_run_is_what_the_figures_need(run):
    _, w = run
    verdicts = [f["verdict"] for f in w["feasibility"]]
    assert verdicts == ["execute", "stop"]
    kinds = [k for k, _, _ in w["referee_events"]]
    assert "throw" in kinds and "hit" in kinds, kinds  # the paddle met the thrown puck


# ------------------------------------------------------------------------------ data per figure
def test_torque_series_are_the_effort_commands_and_bounds_the_certified_ones(made, run):
    _, w = run
    d = made.figures["torques"].data["left"]
    t = np.array([t for t, _ in w["effort"]["left"]]) * 1e-9
    tau = np.array([v for _, v in w["effort"]["left"]])
    np.testing.assert_array_equal(d["t"], t)
    np.testing.assert_array_equal(d["tau"], tau)
    b = json.loads(w["feasibility"][0]["bounds"])
    (plan,) = d["plans"]
    assert plan["plan_id"] == "1" and plan["motion_id"] == "paper_example"
    np.testing.assert_array_equal(plan["edges"], b["t"])
    np.testing.assert_array_equal(plan["lo"], b["lo"])
    np.testing.assert_array_equal(plan["hi"], b["hi"])
    # every command stamped within [t_start, t_final] is checked against its interval
    in_plan = (t >= b["t"][0] - 1e-12) & (t <= b["t"][-1] + 1e-12)
    assert d["checked"] == int(in_plan.sum()) > 800
    i = np.clip(np.searchsorted(b["t"], t[in_plan], side="right") - 1, 0, len(b["lo"]) - 1)
    inside = (tau[in_plan] >= np.array(b["lo"])[i] - 1e-9) & (tau[in_plan] <= np.array(b["hi"])[i] + 1e-9)
    assert d["violations"] == [int((~inside[:, j]).sum()) for j in range(3)]
    # exact model: the certificate holds up to the puck's contact with the paddle, which the plan
    # does not assume (no hit_contact disturbance): only after the hit may torques leave it
    t_contact = min(t for k, r, t in w["referee_events"] if k == "hit")
    before = t[in_plan] < t_contact
    assert inside[before].all() and before.sum() > 300
    if d["first_violation"] is not None:
        assert d["first_violation"] >= t_contact
    assert d["labels"] == ["left_joint_1", "left_joint_2", "left_joint_3"]
    assert "right" not in made.figures["torques"].data  # no /right/feasibility in the bag
    assert any("right" in n and "/right/feasibility" in n for n in made.figures["torques"].notes)


def test_tracking_errors_and_their_bounds(made, run):
    _, w = run
    d = made.figures["tracking"].data["left"]
    e = np.array([v for _, v, _ in w["error"]["left"]])
    ed = np.array([v for _, _, v in w["error"]["left"]])
    np.testing.assert_array_equal(d["e"], e)
    np.testing.assert_array_equal(d["ed"], ed)
    b = json.loads(w["feasibility"][0]["bounds"])
    (plan,) = d["plans"]
    np.testing.assert_array_equal(plan["e"], b["e"])
    np.testing.assert_array_equal(plan["ed"], b["ed"])
    np.testing.assert_array_equal(plan["edges"], b["t"])
    te = np.array([t for t, _, _ in w["error"]["left"]]) * 1e-9
    in_plan = (te >= b["t"][0] - 1e-12) & (te <= b["t"][-1] + 1e-12)
    i = np.clip(np.searchsorted(b["t"], te[in_plan], side="right") - 1, 0, len(b["e"]) - 1)
    assert d["checked"] == int(in_plan.sum()) > 800
    assert d["violations_e"] == [int((np.abs(e[in_plan, j]) > np.array(b["e"])[i, j] + 1e-12).sum()) for j in range(3)]
    assert d["violations_ed"] == [
        int((np.abs(ed[in_plan, j]) > np.array(b["ed"])[i, j] + 1e-12).sum()) for j in range(3)
    ]
    np.testing.assert_array_equal(d["bound_e"][in_plan], np.array(b["e"])[i])
    assert np.abs(e).max() > 0  # the error is real, not zero by construction
    assert d["max_abs_e"] == [float(np.abs(e[in_plan, j]).max()) for j in range(3)]


def test_hit_paths_original_vs_deformed(made, run):
    from volley_description import load_cell
    from volley_planner.database.motion_database import MotionDatabase
    from volley_planner.database.optimal_motion import PAPER_HIT

    _, w = run
    (hit,) = made.figures["hits"].data
    assert hit["robot"] == "left" and hit["motion_id"] == "paper_example" and hit["plan_id"] == "1"
    arr = w["trajectory"]
    kin = load_cell().kinematics()
    np.testing.assert_allclose(hit["deformed"]["t"], arr.times)
    np.testing.assert_allclose(hit["deformed"]["x"], np.array([kin.forward(q) for q in arr.positions]))
    # the paper example at its own timing: phase 1 starts at t_start, the original is the stored motion shifted
    m = MotionDatabase.load()["paper_example"]
    assert hit["motion_start"] == pytest.approx(T_HIT - m.t_hit, abs=1e-9)
    np.testing.assert_allclose(hit["original"]["t"], hit["motion_start"] + m.dense.t, atol=1e-9)
    np.testing.assert_allclose(hit["original"]["x"], m.dense.x)
    # the deformed path passes the requested hit exactly; from rest the deformation is small here
    k = int(np.argmin(np.abs(arr.times - T_HIT)))
    np.testing.assert_allclose(hit["deformed"]["x"][k], PAPER_HIT, atol=1e-9)
    np.testing.assert_allclose(hit["requested"], PAPER_HIT)
    assert hit["actual"]["x"].shape[1] == 3 and len(hit["actual"]["t"]) > 800


def test_puck_prediction_and_hit_point(made, run):
    _, w = run
    d = made.figures["puck"].data
    truth = np.array(w["truth"])
    np.testing.assert_array_equal(d["actual"]["t"], truth[:, 0])
    np.testing.assert_array_equal(d["actual"]["xy"], truth[:, 1:])
    assert len(d["predictions"]) == 2
    for got, (t, ts, xy) in zip(d["predictions"], w["predictions"]):
        assert got["robot"] == "left" and got["stamp"] == pytest.approx(t)
        np.testing.assert_allclose(got["t"], ts, atol=1e-9)
        np.testing.assert_allclose(got["xy"], xy)
        # prediction error against the ground truth at the predicted times (mm): small for a free flight
        assert np.nanmax(got["error_mm"][got["t"] < T_HIT - 0.02]) < 10
    (h,) = d["hits"]
    np.testing.assert_allclose(h["requested_puck_xy"], w["puck_at_hit"], atol=1e-9)
    assert h["t_hit"] == pytest.approx(T_HIT)
    # the actual hit: the paddle really met the puck near the request
    assert abs(h["actual_t"] - T_HIT) < 0.03 and h["distance_mm"] < 30


def test_compute_times_and_timeline(made, run):
    _, w = run
    c = made.figures["compute"].data["left"]
    assert c["execute"] == [float(w["feasibility"][0]["compute_time_ms"])]
    assert c["stop"] == [float(w["feasibility"][1]["compute_time_ms"])]
    tl = made.figures["timeline"].data
    lanes = {(e["lane"], e["label"]) for e in tl["events"]}
    assert ("throws", "throw") in lanes
    throws = [e for e in tl["events"] if e["lane"] == "throws"]
    assert [e["t"] for e in throws] == [pytest.approx(T_THROW)]
    hits = [e for e in tl["events"] if e["lane"] == "hits"]
    ref_hits = [t for k, r, t in w["referee_events"] if k == "hit"]
    # timed by the score's last_event ("hit left t=0.676"), not by when the score went out
    assert [e["who"] for e in hits] == ["left"] and hits[0]["t"] == pytest.approx(ref_hits[0], abs=1e-3)
    assert all(e["label"] != "efforts" for e in tl["events"])  # running totals are not events
    (p,) = tl["plans"]
    assert p["t_start"] == pytest.approx(T_HIT - 0.375)
    assert p["t_final"] == pytest.approx(float(w["feasibility"][0]["t_final"]))
    (s,) = tl["stops"]
    assert s["t"] == pytest.approx(STALE_AT) and "stale" in s["reason"]


def test_html_references_every_png(made):
    html = (made.out / "index.html").read_text()
    pngs = sorted(p.name for p in made.out.glob("*.png"))
    assert len(pngs) >= 6 and sorted(made.images) == pngs
    for name in pngs:
        assert f'src="{name}"' in html
        assert (made.out / name).stat().st_size > 5000
    assert not made.missing


# ------------------------------------------------------------------------------ missing topics
def test_missing_topics_clear_error_and_the_other_figures_are_made(run, tmp_path, capsys):
    bag, _ = run
    partial = tmp_path / "partial"
    copy_bag(bag, partial, {"/left/effort_command", "/right/effort_command", "/referee/score"})
    out = tmp_path / "rep"
    code = report.main([str(partial), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 1
    assert "/left/effort_command" in err and "/referee/score" in err and "Traceback" not in err
    assert "torques" in err and "timeline" in err
    html = (out / "index.html").read_text()
    assert 'src="tracking_left.png"' in html and not (out / "torques_left.png").exists()
    assert "/left/effort_command" in html


def test_not_a_bag_and_empty_bag_exit_1_without_traceback(tmp_path):
    env = dict(os.environ)
    res = subprocess.run(
        [sys.executable, "-m", "volley_bringup.report", str(tmp_path / "nope")],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )
    assert res.returncode == 1 and "Traceback" not in res.stderr and "nope" in res.stderr
    empty = tmp_path / "empty"
    from rosbags.rosbag2 import StoragePlugin, Writer

    with Writer(empty, version=9, storage_plugin=StoragePlugin.MCAP):
        pass
    res = subprocess.run(
        [sys.executable, "-m", "volley_bringup.report", str(empty), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )
    assert res.returncode == 1 and "Traceback" not in res.stderr
    assert "/sim/puck/ground_truth" in res.stderr and "/<robot>/feasibility" in res.stderr
    assert set(report_data.ALL_FIGURE_TOPICS) >= {"/sim/puck/ground_truth", "/<robot>/feasibility"}


def test_register_adds_the_subcommand():
    import argparse

    p = argparse.ArgumentParser(prog="volley")
    sub = p.add_subparsers(dest="command")
    report.register(sub)
    args = p.parse_args(["report", "some/bag"])
    assert args.func is report.cmd_report and args.bag == "some/bag" and args.out is None
    assert report.default_out("some/bag") == Path("some/bag") / "report"


# ------------------------------------------------------------------------------ re-deformation (Fig. 8 timing)
def test_redeformation_motion_start_and_retimed_original_match_the_planner():
    """A second request mid-swing (hit moved by 2 cm and 15 ms): the planner keeps the swing's
    motion start and re-times the original onto [motion start, new t_hit, new t_final]. The
    report infers the same motion start from the two feasibility records alone, and its
    re-timed original equals the planner's own x_o (DeformedMotion.original) at its times."""
    from volley_description import load_cell
    from volley_planner.algorithm1.algorithm1 import Algorithm1
    from volley_common.hit_request import HitRequest
    from volley_planner.database.motion_database import MotionDatabase
    from volley_planner.online.online_planner import OnlineConfig, OnlinePlanner
    from volley_planner.database.optimal_motion import PAPER_HIT, PAPER_HIT_VELOCITY

    db = MotionDatabase.load()
    online = OnlinePlanner(Algorithm1(db, load_cell()), "left", OnlineConfig(compute_budget=BUDGET))
    first = online.handle(
        HitRequest("left", T_REQUEST, T_HIT, np.array(PAPER_HIT), np.array(PAPER_HIT_VELOCITY)), T_REQUEST
    )
    hit2 = np.array(PAPER_HIT) + np.array([0.02, 0.0, 0.0])
    second = online.handle(HitRequest("left", 0.35, T_HIT + 0.015, hit2, np.array(PAPER_HIT_VELOCITY)), 0.35)
    assert first.verdict == second.verdict == "execute", second.reasons
    assert second.motion_start_time == first.t_start < second.t_start
    plans = [
        report_data.parse_plan("left", t, i, dict(d.feasibility_values()))
        for i, (t, d) in enumerate(((T_REQUEST, first), (0.35, second)))
    ]
    report_data._motion_starts(plans)
    assert plans[1].motion_start == pytest.approx(second.motion_start_time, abs=1e-9)
    t_o, x_o = report_data.original_path(
        db[plans[1].motion_id], plans[1].motion_start, plans[1].t_hit, plans[1].t_final
    )
    sel = (t_o > plans[1].motion_start + 1e-6) & (t_o < plans[1].t_final - 1e-6)
    np.testing.assert_allclose(x_o[sel], second.result.motion.original(t_o[sel]), atol=1e-6)
    assert report_data.superseded(plans, 0) and not report_data.superseded(plans, 1)


SAMPLE_BAG = Path(__file__).resolve().parents[4] / "bags" / "human_rally"


@pytest.mark.slow
@pytest.mark.skipif(not (SAMPLE_BAG / "metadata.yaml").is_file(), reason="no sample bag in this checkout")
def test_report_of_the_sample_bag(tmp_path):
    """The committed sample bag (a `human` scenario run recorded by bag_recorder): every
    figure is made and its data is the bag's -- the torque series are the recorded effort
    commands, one hit figure per executed plan, the throws of the timeline the recorded
    set_state messages."""
    from rclpy.serialization import deserialize_message
    from rosbags.rosbag2 import Reader
    from sensor_msgs.msg import JointState
    from diagnostic_msgs.msg import DiagnosticArray

    res = report.make_report(SAMPLE_BAG, tmp_path / "report", progress=False)
    assert not res.missing, res.missing
    assert {"torques", "tracking", "hits", "puck", "compute", "timeline"} <= set(res.figures)
    efforts, verdicts, throws = [], [], 0
    with Reader(SAMPLE_BAG) as reader:
        for c, _, raw in reader.messages():
            if c.topic == "/left/effort_command":
                m = deserialize_message(raw, JointState)
                efforts.append(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9)
            elif c.topic == "/left/feasibility":
                m = deserialize_message(raw, DiagnosticArray)
                verdicts.append({kv.key: kv.value for kv in m.status[0].values}["verdict"])
            elif c.topic == "/sim/puck/set_state":
                throws += 1
    d = res.figures["torques"].data["left"]
    np.testing.assert_allclose(np.sort(d["t"]), np.sort(efforts), atol=1e-9)
    assert len(res.figures["hits"].images) == min(12, verdicts.count("execute"))
    assert throws >= 3 and (tmp_path / "report" / "index.html").is_file()
    html = (tmp_path / "report" / "index.html").read_text()
    assert all(name in html for name in res.images)


SAMPLE_BAGS = sorted(
    p.parent for p in (SAMPLE_BAG.parent).glob("*/metadata.yaml") if not p.parent.name.startswith("demo_")
)


@pytest.mark.parametrize("bag", SAMPLE_BAGS, ids=lambda p: p.name)
def test_every_sample_bag_opens_with_both_independent_readers(bag):
    """rosbags' Reader and the mcap package's reader agree on every committed sample bag:
    the same messages per topic as metadata.yaml says."""
    import yaml
    from collections import Counter
    from mcap.reader import make_reader
    from rosbags.rosbag2 import Reader

    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    declared = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    with Reader(bag) as reader:
        by_rosbags = Counter(c.topic for c, _, _ in reader.messages())
    by_mcap = Counter()
    for f in meta["relative_file_paths"]:
        with open(bag / f, "rb") as stream:
            for _, channel, _ in make_reader(stream).iter_messages():
                by_mcap[channel.topic] += 1
    assert by_rosbags == by_mcap == {k: v for k, v in declared.items() if v}


JUGGLE_BAG = SAMPLE_BAG.parent / "juggle"


@pytest.mark.slow
@pytest.mark.skipif(not (JUGGLE_BAG / "metadata.yaml").is_file(), reason="no juggling bag in this checkout")
def test_the_juggling_sample_bag_has_both_pucks_and_both_robots_hitting(tmp_path):
    """The committed juggling bag (`juggle` scenario): both pucks' ground truth and mocap
    streams, both robots' plans, and a report made from it."""
    from rosbags.rosbag2 import Reader

    with Reader(JUGGLE_BAG) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    for topic in (
        "/sim/puck/ground_truth",
        "/sim/puck2/ground_truth",
        "/mocap/puck/pose",
        "/mocap/puck2/pose",
        "/left/joint_trajectory",
        "/right/joint_trajectory",
        "/left/puck2/puck_prediction",
    ):
        assert counts.get(topic, 0) > 0, (topic, counts)
    res = report.make_report(JUGGLE_BAG, tmp_path / "report", progress=False)
    assert not res.missing and "torques" in res.figures


# ------------------------------------------------------------------------------ several pucks
def test_one_puck_figure_names_no_puck(made):
    """One puck: the legend and the hit labels are the single-puck ones (no puck names)."""
    f = made.figures["puck"]
    assert f.drawn["legend"] == [
        "net",
        "actual (ground truth)",
        "predicted (puck_prediction)",
        "requested hit",
        "actual hit (closest approach)",
    ]
    assert list(f.drawn["paths"]) == ["puck"] and list(f.data["pucks"]) == ["puck"]
    assert [h["puck"] for h in f.data["hits"]] == ["puck"]
    assert f.drawn["hit_labels"] and not any(lab.startswith("puck") for lab in f.drawn["hit_labels"])
    assert made.bag.puck_names == ["puck"] and made.bag.pucks["puck"] is made.bag.puck
    assert made.bag.predictions["left"] is made.bag.puck_predictions[("left", "puck")]


def _juggle_topics(topics) -> dict:
    """topic -> [(stamp s, x, y)] (Odometry) or [stamp s] (Path), deserialized with rclpy."""
    from nav_msgs.msg import Odometry, Path as PathMsg
    from rclpy.serialization import deserialize_message
    from rosbags.rosbag2 import Reader

    out = {t: [] for t in topics}
    with Reader(JUGGLE_BAG) as reader:
        for c, _, raw in reader.messages(connections=[c for c in reader.connections if c.topic in out]):
            if c.msgtype == "nav_msgs/msg/Odometry":
                m = deserialize_message(raw, Odometry)
                out[c.topic].append(
                    (m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, m.pose.pose.position.x, m.pose.pose.position.y)
                )
            else:
                m = deserialize_message(raw, PathMsg)
                out[c.topic].append(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9)
    return out


JUGGLE_TOPICS = (
    "/sim/puck/ground_truth",
    "/sim/puck2/ground_truth",
    "/sim/puck/set_state",
    "/sim/puck2/set_state",
    "/left/puck_prediction",
    "/left/puck2/puck_prediction",
    "/right/puck_prediction",
    "/right/puck2/puck_prediction",
)


@pytest.fixture(scope="module")
def juggle(tmp_path_factory):
    import yaml

    if not (JUGGLE_BAG / "metadata.yaml").is_file():
        pytest.skip("no juggling bag in this checkout")
    meta = yaml.safe_load((JUGGLE_BAG / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    res = report.make_report(JUGGLE_BAG, tmp_path_factory.mktemp("juggle") / "report", progress=False, max_hits=0)
    return res, counts, _juggle_topics(JUGGLE_TOPICS)


@pytest.mark.slow
def test_juggle_every_puck_is_read(juggle):
    """Both pucks' ground truth, set_state and per-robot predictions, as many samples as
    metadata.yaml counts and equal to the topics' messages; the first puck's API unchanged."""
    res, counts, msgs = juggle
    data = res.bag
    assert data.puck_names == ["puck", "puck2"] and list(data.pucks) == ["puck", "puck2"]
    assert data.puck is data.pucks["puck"] and data.set_states == data.puck_set_states["puck"]
    for n in ("puck", "puck2"):
        s, truth = data.pucks[n], np.array(msgs[f"/sim/{n}/ground_truth"])
        assert len(s.t) == counts[f"/sim/{n}/ground_truth"] == len(truth) > 6300  # 6.35 s at 1 kHz
        np.testing.assert_allclose(s.t, truth[:, 0], atol=1e-9)
        np.testing.assert_array_equal(s.v[:, :2], truth[:, 1:])
        states = data.puck_set_states[n]
        assert len(states) == counts[f"/sim/{n}/set_state"]
        np.testing.assert_allclose([st[:3] for st in states], msgs[f"/sim/{n}/set_state"], atol=1e-9)
    assert [len(data.puck_set_states[n]) for n in ("puck", "puck2")] == [1, 1]  # the bag's README run: no puck lost
    for r in ("left", "right"):
        assert data.predictions[r] is data.puck_predictions[(r, "puck")]
        for n, topic in (("puck", f"/{r}/puck_prediction"), ("puck2", f"/{r}/puck2/puck_prediction")):
            preds = data.puck_predictions[(r, n)]
            assert len(preds) == counts[topic] > 0 and all(p.puck == n and p.robot == r for p in preds)
            np.testing.assert_allclose([p.stamp for p in preds], msgs[topic], atol=1e-9)
    assert not data.wrong_type and not any("puck" in k for k in data.skipped), data.skipped


def test_juggle_puck_figure_draws_both_pucks_and_their_hits(juggle):
    res, counts, msgs = juggle
    f = res.figures["puck"]
    d = f.data
    # a drawn path per puck, its points (less the NaN breaks at teleports) the puck's ground truth
    assert list(f.drawn["paths"]) == ["puck", "puck2"]
    for n, xy in f.drawn["paths"].items():
        truth = np.array(msgs[f"/sim/{n}/ground_truth"])[:, 1:]
        drawn = xy[~np.isnan(xy[:, 0])]
        np.testing.assert_array_equal(drawn, truth)
        np.testing.assert_array_equal(d["pucks"][n]["xy"], truth)
    assert not np.array_equal(f.drawn["paths"]["puck"], f.drawn["paths"]["puck2"])
    np.testing.assert_array_equal(d["actual"]["xy"], d["pucks"]["puck"]["xy"])
    assert {
        "puck actual (ground truth)",
        "puck2 actual (ground truth)",
        "puck predicted (puck_prediction)",
        "puck2 predicted (puck2/puck_prediction)",
    } <= set(f.drawn["legend"])
    # every prediction, on its own puck
    per_puck = {
        n: sum(counts[f"/{r}/{t}"] for r in ("left", "right"))
        for n, t in (("puck", "puck_prediction"), ("puck2", "puck2/puck_prediction"))
    }
    assert {n: sum(p["puck"] == n for p in d["predictions"]) for n in per_puck} == per_puck
    for p in d["predictions"]:  # against its own puck the first 0.2 s of a prediction are close
        early = (p["t"] - p["stamp"]) < 0.2
        assert np.nanmedian(p["error_mm"][early]) < 20, (p["robot"], p["puck"], p["stamp"])
    # each hit on the puck passing nearest to its requested point within t_hit ± HIT_WINDOW
    truth = {n: np.array(msgs[f"/sim/{n}/ground_truth"]) for n in ("puck", "puck2")}
    near = {}
    for h in d["hits"]:
        dist = {}
        for n, tr in truth.items():
            sel = np.abs(tr[:, 0] - h["t_hit"]) <= report_data.HIT_WINDOW
            dist[n] = np.linalg.norm(tr[sel, 1:] - h["requested_puck_xy"], axis=1).min() if sel.any() else np.inf
        assert h["puck"] == min(dist, key=dist.get), (h["robot"], h["plan_id"], dist)
        if dist[h["puck"]] < 0.03:  # a hit that met its puck: the actual hit is on that puck, close to the request
            assert h["distance_mm"] < 30, h
            near.setdefault(h["puck"], []).append((h["robot"], h["plan_id"]))
    assert set(near) == {"puck", "puck2"} and len(near["puck2"]) >= 3 and len(near["puck"]) >= 4, near
    assert {r for r, _ in near["puck2"]} == {"left", "right"}
    labels = f.drawn["hit_labels"]
    assert sum(lab.startswith("puck2: ") for lab in labels) == sum(
        h["puck"] == "puck2" for h in d["hits"] if "actual_puck_xy" in h
    )
    assert sum(lab.startswith("puck: ") for lab in labels) >= 4


def test_juggle_timeline_has_every_pucks_throws_and_referee_events(juggle):
    res, counts, msgs = juggle
    tl = res.figures["timeline"].data
    for n in ("puck", "puck2"):
        throws = [e for e in tl["events"] if e["lane"] == "throws" and e["puck"] == n]
        assert len(throws) == counts[f"/sim/{n}/set_state"]
        np.testing.assert_allclose([e["t"] for e in throws], [t for t, _, _ in msgs[f"/sim/{n}/set_state"]], atol=1e-9)
    # the referee's per-puck counters (puck2/hits/<robot>, ...) are drawn on their lanes, by puck
    final = res.bag.scores[-1][1]
    for lane, base in (("hits", "hits"), ("returns", "returns")):
        for r in ("left", "right"):
            for n, key in (("puck", f"{base}/{r}"), ("puck2", f"puck2/{base}/{r}")):
                got = [e for e in tl["events"] if e["lane"] == lane and e["who"] == r and e["puck"] == n]
                assert len(got) == int(final[key]), (key, got)
    assert "puck2" not in tl["counters_not_drawn"]

"""ct_pd_controller against the MuJoCo sim, real processes in lockstep (issue #4)."""

from __future__ import annotations

import math
import os
import signal
import threading
import time

import numpy as np
import pytest
from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from volley_bringup import cells
from volley_bringup.orchestration import node_command
import pinocchio as pin

from volley_planner.bounds.torque_bounds import PDGains, tracking_error_bounds
from volley_planner.database.motion_database import MotionDatabase
from volley_description import joint_names, load_cell
from volley_description.arm_model import build_arm_model

pytestmark = pytest.mark.timeout(180)

RELIABLE = QoSProfile(depth=2000, reliability=ReliabilityPolicy.RELIABLE)
OK, WARN = DiagnosticStatus.OK, DiagnosticStatus.WARN
CELL = load_cell()
ROBOT = "left"
# The paper's example (Sec. V-D), optimal by direct collocation, from the motion database;
# its 1 ms samples (t, q, q̇, q̈) are sent as trajectory points.
MOTION = MotionDatabase.load()["paper_example"].dense


def ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class ArmRecorder:
    """Joint states of the arm by stamp, and the sim's counters from /diagnostics."""

    def __init__(self, node):
        self.q: dict[int, np.ndarray] = {}
        self.qd: dict[int, np.ndarray] = {}
        self.latest = 0
        self.sim_diag: dict[str, str] = {}
        self.lock = threading.Lock()
        node.create_subscription(JointState, f"/{ROBOT}/joint_states", self._on_state, RELIABLE)
        node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, RELIABLE)

    def _on_state(self, m: JointState) -> None:
        with self.lock:
            t = ns(m.header.stamp)
            self.q[t], self.qd[t] = np.array(m.position), np.array(m.velocity)
            self.latest = max(self.latest, t)

    def _on_diag(self, m: DiagnosticArray) -> None:
        for st in m.status:
            if st.name == "air_table_sim":
                self.sim_diag = {kv.key: kv.value for kv in st.values}

    def diag_after(self, t_ns: int, timeout: float = 30.0) -> dict[str, str]:
        """The sim's first /diagnostics report from sim time ``t_ns`` or later."""
        deadline = time.monotonic() + timeout
        while float(self.sim_diag.get("sim_time", "-1")) * 1e9 < t_ns - 1e6:
            assert time.monotonic() < deadline, f"no sim /diagnostics after {t_ns / 1e9:.3f} s: {self.sim_diag}"
            time.sleep(0.01)
        return dict(self.sim_diag)

    def wait_until(self, t_ns: int, timeout: float = 60.0) -> None:
        deadline = time.monotonic() + timeout
        while self.latest < t_ns:
            assert time.monotonic() < deadline, f"sim time stuck at {self.latest / 1e9:.3f} s"
            time.sleep(0.01)


def motion_message(start_ns: int, every: int = 1) -> JointTrajectory:
    """The test motion as a JointTrajectory, a point every ``every`` ms."""
    msg = JointTrajectory(joint_names=joint_names(ROBOT))
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(start_ns, 1_000_000_000)
    idx = list(range(0, len(MOTION.t), every))
    if idx[-1] != len(MOTION.t) - 1:
        idx.append(len(MOTION.t) - 1)
    hit = int(round(0.375 / 0.001))
    idx = sorted(set(idx) | {hit})  # the phase boundary must be a point
    for i in idx:
        tfs = int(round(MOTION.t[i] * 1e9))
        msg.points.append(
            JointTrajectoryPoint(
                positions=MOTION.q[i].tolist(),
                velocities=MOTION.qd[i].tolist(),
                accelerations=MOTION.qdd[i].tolist(),
                time_from_start=Duration(sec=tfs // 1_000_000_000, nanosec=tfs % 1_000_000_000),
            )
        )
    return msg


def start_cell(ros_graph, lockstep_timeout=1.0, **controller_params):
    sim = cells.sim_node()
    sim.parameters.update({"robots": [ROBOT], "lockstep_timeout": lockstep_timeout})
    ctl = cells.controller_nodes([ROBOT])[0]
    ctl.parameters.update(controller_params)
    ros_graph.start([sim, ctl])
    ros_graph.wait_for_topics([f"/{ROBOT}/joint_states", f"/{ROBOT}/effort_command"])
    return ctl


def run_motion(ros_graph, rec, pub, extra=None):
    """Send the motion to start 0.5 s of sim time after the probe's latest joint state (its
    subscription may match the sim a little after the sim started); return (t_ns, q).

    No command may be missed from before the motion to its end. Misses before that are not
    counted: the sim's very first joint state can go out before the controller's
    subscription has matched, and that step at t = 0 is then never answered. The trajectory
    is sent once the controller's subscription has matched the test's publisher: sent before
    that (volatile), it is lost (a clean-clone run: the controller accepted 0 trajectories and
    the arm held rest, 0.47 rad off the motion)."""
    ros_graph.wait_for_subscribers([pub])
    rec.wait_until(50_000_000)
    before = rec.diag_after(50_000_000)["missed/left"]
    start = rec.latest + 500_000_000
    pub.publish(motion_message(start))
    if extra:
        extra(start)
    end = start + int(round(MOTION.t[-1] * 1e9))
    rec.wait_until(end + 100_000_000)
    after = rec.diag_after(end + 100_000_000)
    assert after["missed/left"] == before, f"the controller missed steps ({before} before the motion): {after}"
    ts = start + np.round(MOTION.t * 1e9).astype(np.int64)
    with rec.lock:
        q = np.array([rec.q[t] for t in ts])
    return ts, q


def paddle_error_mm(q, q_des) -> np.ndarray:
    kin = CELL.kinematics()
    return np.array([1e3 * np.linalg.norm(kin.forward(a)[:2] - kin.forward(b)[:2]) for a, b in zip(q, q_des)])


def test_tracks_the_two_phase_motion_below_1mm_and_rejects_bad_trajectories_meanwhile(ros_graph):
    rec = ArmRecorder(ros_graph.node)
    pub = ros_graph.node.create_publisher(JointTrajectory, f"/{ROBOT}/joint_trajectory", RELIABLE)
    answers, lock = [], threading.Lock()

    def on_status(m):
        with lock:
            answers.extend((ns(m.header.stamp), st.level, {kv.key: kv.value for kv in st.values}) for st in m.status)

    ros_graph.node.create_subscription(
        DiagnosticArray,
        f"/{ROBOT}/trajectory_status",
        on_status,
        QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE),
    )
    start_cell(ros_graph)
    ros_graph.wait_for_topics([f"/{ROBOT}/trajectory_status"])

    def malformed(start):
        """Mid-motion: three bad trajectories; none may disturb the motion in progress. They
        are built before the motion runs and sent back to back (building one of 900 points
        takes the probe ~0.2 s: built in between, the third once reached the controller after
        its start, at 0.74x real time, and was refused as stale instead)."""
        t = start + 450_000_000  # mid-swing, and ahead of the sim even if the probe lags
        bad = motion_message(t)
        bad.joint_names = ["left_joint_1", "left_joint_2", "wrist"]
        nan = motion_message(t)
        nan.points[3].positions[1] = math.nan
        jump = motion_message(t)  # starts at rest while the arm is mid-swing
        rec.wait_until(start + 50_000_000)  # the motion is running
        for m in (bad, nan, jump):
            pub.publish(m)

    ts, q = run_motion(ros_graph, rec, pub, extra=malformed)
    err = paddle_error_mm(q, MOTION.q)
    print(f"\npaddle position error, exact model: max {err.max():.4f} mm, rms {np.sqrt((err**2).mean()):.4f} mm")
    assert err.max() < 1.0
    out = "\n".join(ros_graph.group.output(f"{ROBOT}/ct_pd_controller"))
    assert "rejected joint_trajectory: joint_names" in out
    assert "rejected joint_trajectory: points[3].positions: contains NaN" in out
    assert "rejected joint_trajectory: points[0].positions: jumps" in out
    assert out.count("accepted trajectory") == 1
    # one answer per trajectory, in arrival order, stamped with the trajectory's start: the
    # planner and the referee learn from it which motion the arm follows
    with lock:
        got = [
            (a["accepted"], a.get("field"), level, int(a["start_ns"]) == t, int(a["points"]))
            for t, level, a in answers
            if a.get("event") != "synchronised"  # the controller's own (re)synchronisation, not an answer
        ]
    n = len(motion_message(0).points)
    assert got == [
        ("true", None, OK, True, n),
        ("false", "joint_names", WARN, True, n),
        ("false", "points[3].positions", WARN, True, n),
        ("false", "points[0].positions", WARN, True, n),
    ], got
    reports = ros_graph.group.stop()
    assert all(r.clean and r.returncode == 0 for r in reports), reports
    for name in ("air_table_sim", f"{ROBOT}/ct_pd_controller"):
        text = "\n".join(ros_graph.group.output(name))
        assert "Traceback" not in text and "Error occurred" not in text, f"{name} was not clean at Ctrl-C"


def test_mass_mismatch_errors_stay_inside_the_planner_error_bounds(ros_graph):
    """+10 % link masses/inertias in the controller's model. The error dynamics get
    w = M⁻¹ τ_dist with τ_dist = ΔM (q̈_d + u) + ΔN (eqs. 28-29); the planner library's
    per-interval tracking-error bounds (volley_planner.bounds.torque_bounds.tracking_error_bounds,
    the sound form of eq. 30) are evaluated on 10 ms intervals with |w| bounded by the
    maximum over the motion's 1 ms samples in the interval plus 20 % (for the feedback term
    u and the error's effect on M, N; a sampled, not an interval, bound of w), w including
    the zero-order hold of the 1 kHz torque."""
    scale = 1.1
    true, model = build_arm_model(CELL, ROBOT), build_arm_model(CELL, ROBOT, mass_scale=scale)
    dt, dm = true.data(), model.data()
    w, tau_d, m_inv = [], [], []
    for q, qd, qdd in zip(MOTION.q, MOTION.qd, MOTION.qdd):
        tau = pin.rnea(true.model, dt, q, qd, qdd)
        m = pin.crba(true.model, dt, q)
        m_inv.append(np.abs(np.linalg.inv(np.triu(m) + np.triu(m, 1).T)))
        w.append(m_inv[-1] @ np.abs(pin.rnea(model.model, dm, q, qd, qdd) - tau))
        tau_d.append(tau)
    # The controller holds each torque for the 1 ms step (zero-order hold), so the plant
    # also sees the change of the commanded torque over a step as a disturbance.
    d_tau = np.abs(np.diff(np.array(tau_d), axis=0, append=np.array(tau_d)[-1:]))
    w = np.array(w) + np.einsum("kij,kj->ki", np.array(m_inv), d_tau)
    step = 10
    edges = np.arange(0, len(MOTION.t), step)
    w_bound = 1.2 * np.array([w[a : a + step + 1].max(0) for a in edges[:-1]])
    rec = ArmRecorder(ros_graph.node)
    pub = ros_graph.node.create_publisher(JointTrajectory, f"/{ROBOT}/joint_trajectory", RELIABLE)
    start_cell(ros_graph, mass_scale=scale)
    ts, q = run_motion(ros_graph, rec, pub)
    out = "\n".join(ros_graph.group.output(f"{ROBOT}/ct_pd_controller"))
    assert f"mass_scale={scale}" in out, "the controller did not get the mismatch"
    # Holding rest with the scaled gravity model leaves a steady error (M⁻¹ ΔG / K_p): the
    # motion starts from it, so the bound starts from the measured initial error.
    with rec.lock:
        qd0 = rec.qd[int(ts[0])]
    initial = (np.abs(q[0] - MOTION.q[0]), np.abs(qd0 - MOTION.qd[0]))
    e_bound, _ = tracking_error_bounds(MOTION.t[edges], w_bound, PDGains(), initial_error=initial)
    e = np.abs(q - MOTION.q)
    e_per_interval = np.array([e[a : a + step + 1].max(0) for a in edges[:-1]])
    ratio = e_per_interval / e_bound
    print(f"\n+10 % mass: max |e| per joint {e.max(0)} rad; max measured/bound per joint {ratio.max(0)}")
    worst = np.unravel_index(np.argmax(ratio), ratio.shape)
    assert np.all(ratio <= 1.0), (
        f"interval {worst[0]}, joint {worst[1] + 1}: |e| {e_per_interval[worst]} > {e_bound[worst]}"
    )
    assert ratio.max() >= 0.2, "the mismatch should be visible against the bound"


def test_killed_controller_is_waited_for_until_its_liveliness_lapses_and_a_restarted_one_brings_the_arm_to_rest(
    ros_graph,
):
    """SIGKILL mid-swing: the sim does not step past the dead controller's missing answer until
    its writer's liveliness lease (command_qos) has lapsed; then it drops it (one miss) and runs
    on; the restarted controller is waited for again and brings the arm back to rest."""
    rec = ArmRecorder(ros_graph.node)
    pub = ros_graph.node.create_publisher(JointTrajectory, f"/{ROBOT}/joint_trajectory", RELIABLE)
    ctl = start_cell(ros_graph, lockstep_timeout=0.05, return_to_rest_time=0.5)
    ros_graph.wait_for_subscribers([pub])
    rec.wait_until(50_000_000)
    start = rec.latest + 200_000_000
    pub.publish(motion_message(start))
    rec.wait_until(start + 250_000_000)  # mid-swing
    os.kill(ros_graph.group.pid(ctl.label), signal.SIGKILL)
    killed = time.monotonic()
    # Within the lease (COMMAND_LIVELINESS_LEASE, 2 s) the controller counts as there: sim time
    # stands still (from 0.3 s on: the probe may still be catching up on states until then).
    time.sleep(0.3)
    t_a = rec.latest
    time.sleep(max(0.0, killed + 1.0 - time.monotonic()))
    assert rec.latest == t_a, f"sim time ran on {(rec.latest - t_a) / 1e6:.0f} ms past a controller still in its lease"
    assert ros_graph.group.wait_for_output("air_table_sim", "controller for left gone (liveliness lost)", timeout=20)
    rec.wait_until(t_a + 200_000_000, timeout=60)  # dropped: the sim runs on
    assert int(rec.sim_diag.get("missed/left", "0")) == 1

    ros_graph.group.start_process("left/ct_pd_controller (restarted)", node_command(ctl))
    # dropped, the sim runs on at full speed: the 1.5 s to rest count from the resync
    assert ros_graph.group.wait_for_output("left/ct_pd_controller (restarted)", "synchronised at", timeout=60)
    t_restart = rec.latest
    rec.wait_until(t_restart + 1_500_000_000, timeout=120)
    with rec.lock:
        q_end, qd_end = rec.q[rec.latest], rec.qd[rec.latest]
    np.testing.assert_allclose(q_end, CELL.rest_q(ROBOT), atol=2e-3)
    assert np.abs(qd_end).max() < 0.01
    out = "\n".join(ros_graph.group.output("left/ct_pd_controller (restarted)"))
    assert "synchronised at" in out and "returning to rest" in out

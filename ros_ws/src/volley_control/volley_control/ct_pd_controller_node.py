"""ct_pd_controller: the 1 kHz computed-torque + PD controller of one arm (issue #4).

Run one per robot in its namespace: ``--ros-args -r __ns:=/left``. Topics (relative):
  in   joint_states      sensor_msgs/JointState   the arm state, every sim step
  in   joint_trajectory  trajectory_msgs/JointTrajectory  q, q̇, q̈ points; stamp = start (sim time)
  out  effort_command    sensor_msgs/JointState   answers each joint state, same stamp
  out  reference         sensor_msgs/JointState   q_d, q̇_d, feed-forward torque
  out  tracking_error    sensor_msgs/JointState   e = q - q_d (position), ė (velocity)
  out  trajectory_status diagnostic_msgs/DiagnosticArray  one answer per joint_trajectory received,
                         in arrival order: accepted (OK) or rejected (WARN, the field and why);
                         stamp = the trajectory's stamp (its start); keys in
                         volley_common.trajectory_status. The planner and the referee
                         learn from it which motion the arm really follows.
  out  /diagnostics      counters: clips, rejected trajectories, missed/late joint states, and
                         trajectory_publishers: the writers this node's joint_trajectory reader
                         has matched (0: a plan published now would not reach it; DDS
                         discovery matches both ends separately, and on a loaded machine it
                         took seconds, so tests wait for this before their first plan)

Time is the joint states' stamps: the controller needs no clock on its hot path, and in
lockstep its answers are exactly paired with the sim's steps. A joint state stamped like the
previous one is the sim sending it again (until a new controller has answered once): the same
command goes out again. ``realtime_priority`` / ``cpu_affinity`` /
``lock_memory``: real-time scheduling as ros2_control's controller manager does it
(``volley_common.realtime``).
"""

from __future__ import annotations

import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory as JointTrajectoryMsg

from volley_description import ROBOTS, joint_names, load_cell
from volley_description.arm_model import build_arm_model
from volley_common.stamps import FutureStamps
from volley_common.node_runtime import (
    ThrottledWarnings,
    apply_realtime_parameters,
    command_qos,
    quiet_at_shutdown,
    run_node,
    stamp_ns,
    stream_qos,
)
from volley_common.trajectory_status import status_qos, status_values, synchronised_values

from .ct_pd import ComputedTorquePD
from .parameters import CONTROLLER_PARAMETERS
from .reference import Reference, TrajectoryError, build_trajectory, move_to


class CtPdControllerNode(Node):
    def __init__(self, **node_options):
        super().__init__("ct_pd_controller", **node_options)  # node_options: cli_args etc. (container, volley docs)
        p = self._declare_parameters()
        robot = p["robot"] or self.get_namespace().strip("/")
        if robot not in ROBOTS:
            raise ValueError(f"robot must be one of {ROBOTS} (parameter 'robot' or the node namespace), got {robot!r}")
        self.robot = robot
        cell = load_cell(p["cell_file"] or None)
        self.joint_names = joint_names(robot)
        self.rest_q = cell.rest_q(robot)
        arm = build_arm_model(cell, robot, mass_scale=p["mass_scale"])
        self.joint_range = arm.joint_range
        self.tau_nom = cell.tau_nom
        self.law = ComputedTorquePD(arm, p["kp"], p["kv"])
        self.tol_q, self.tol_qd = p["continuity_tolerance_position"], p["continuity_tolerance_velocity"]
        self.max_start_lag_ns = int(p["max_start_lag"] * 1e9)
        self.return_time = p["return_to_rest_time"]
        self.watchdog_timeout = p["watchdog_timeout"]
        self.dist_bound = np.full(3, p["disturbance_bound"])
        self.rng = np.random.default_rng(p["disturbance_seed"])
        self.dt_ns = int(round(cell.params["timestep"] * 1e9))

        self.reference: Reference | None = None  # set on the first joint state (synchronisation)
        self.last_state_ns: int | None = None
        self.last_state_wall = None
        self.lost = False
        self.counters = {
            "steps": 0,
            "clips": [0, 0, 0],
            "trajectories_accepted": 0,
            "trajectories_rejected": 0,
            "missed_joint_states": 0,
            "resyncs": 0,
            "bad_joint_states": 0,
        }
        self._warn = ThrottledWarnings(self.get_logger(), 1.0)
        self.future = FutureStamps(self, p["max_future"])

        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        stream = stream_qos()
        self.pub_cmd = self.create_publisher(JointState, "effort_command", command_qos())
        self.pub_ref = self.create_publisher(JointState, "reference", stream)
        self.pub_err = self.create_publisher(JointState, "tracking_error", stream)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", qos)
        self.pub_status = self.create_publisher(DiagnosticArray, "trajectory_status", status_qos())
        self.create_subscription(JointState, "joint_states", self._on_state, qos)
        self.sub_traj = self.create_subscription(JointTrajectoryMsg, "joint_trajectory", self._on_trajectory, qos)
        self.create_timer(0.1, self._watchdog)  # wall clock: it watches for sim time stopping
        self._cmd = JointState(name=self.joint_names)
        self._ref = JointState(name=self.joint_names)
        self._err = JointState(name=self.joint_names)
        self.diag_every = max(1, int(round(p["diagnostics_period"] / cell.params["timestep"])))
        self.get_logger().info(
            f"CT+PD for {robot}: Kp={self.law.kp.tolist()}, Kv={self.law.kv.tolist()}, "
            f"mass_scale={p['mass_scale']}, disturbance_bound={p['disturbance_bound']} Nm; "
            f"waiting for {self.resolve_topic_name('joint_states')}"
        )
        self.realtime = apply_realtime_parameters(self, p)

    def _declare_parameters(self) -> dict:
        return CONTROLLER_PARAMETERS.declare(self)

    # --- inputs --------------------------------------------------------------------------
    def _synchronise(self, t_ns: int, q, qd, why: str) -> None:
        """Start from what the arm does now: a smooth move from the measured state to rest."""
        self.reference = Reference(move_to(t_ns, q, qd, self.rest_q, self.return_time))
        self.counters["resyncs"] += 1
        self.get_logger().info(
            f"synchronised at t={t_ns / 1e9:.3f} s ({why}): returning to rest in {self.return_time:.2f} s"
        )
        # every trajectory before is gone: the planner and the referee must not assume it
        until = t_ns + int(round(self.return_time * 1e9))
        self._publish_status(t_ns, synchronised_values(t_ns, self.last_state_ns, until), "synchronised: to rest", True)

    @quiet_at_shutdown
    def _on_state(self, msg: JointState) -> None:
        t = stamp_ns(msg.header.stamp)
        try:
            if sorted(msg.name) != sorted(self.joint_names) or len(msg.position) != 3 or len(msg.velocity) != 3:
                raise TrajectoryError("joint_states", f"names {list(msg.name)} / sizes do not match {self.joint_names}")
            order = [list(msg.name).index(j) for j in self.joint_names]
            q = np.asarray(msg.position, float)[order]
            qd = np.asarray(msg.velocity, float)[order]
            if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
                raise TrajectoryError("joint_states", "NaN or inf")
            if (why := self.future.check(t)) is not None:
                raise TrajectoryError("joint_states.header.stamp", why)
        except TrajectoryError as err:
            self.counters["bad_joint_states"] += 1
            self._warn("bad_state", f"ignoring joint state: {err}")
            return
        self.last_state_wall = time.monotonic()
        if self.reference is not None and t == self.last_state_ns and not self.lost:
            self.pub_cmd.publish(self._cmd)  # the sim asks again: the same answer
            return
        if self.reference is None:
            self._synchronise(t, q, qd, "first joint state")
        elif t <= self.last_state_ns:
            self._synchronise(t, q, qd, f"time went back from {self.last_state_ns / 1e9:.3f} s (sim restarted?)")
        elif self.lost and t != self.last_state_ns + self.dt_ns:
            self._synchronise(t, q, qd, "joint states resumed after a gap in sim time")
        elif t > self.last_state_ns + self.dt_ns:
            self.counters["missed_joint_states"] += (t - self.last_state_ns) // self.dt_ns - 1
        if self.lost:
            self.get_logger().info("joint states are back")
            self.lost = False
        self.last_state_ns = t

        d = self.reference.desired(t)
        tau = self.law.torque(q, qd, d.q, d.qd, d.qdd)
        if self.dist_bound.any():
            tau = tau + self.rng.uniform(-self.dist_bound, self.dist_bound)
        clipped = np.clip(tau, -self.tau_nom, self.tau_nom)
        if np.any(clipped != tau):
            for i in np.flatnonzero(clipped != tau):
                self.counters["clips"][i] += 1
            self._warn(
                "clip",
                f"torque clipped to +/-{self.tau_nom} Nm: {np.round(tau, 2).tolist()} "
                f"(clips so far {self.counters['clips']})",
            )
        self._cmd.header.stamp = msg.header.stamp
        self._cmd.effort = clipped.tolist()
        self.pub_cmd.publish(self._cmd)  # first: the sim is waiting for it
        self.counters["steps"] += 1

        self._ref.header.stamp = msg.header.stamp
        self._ref.position, self._ref.velocity = d.q.tolist(), d.qd.tolist()
        self._ref.effort = self.law.feed_forward(d.q, d.qd, d.qdd).tolist()
        self.pub_ref.publish(self._ref)
        self._err.header.stamp = msg.header.stamp
        self._err.position, self._err.velocity = (q - d.q).tolist(), (qd - d.qd).tolist()
        self.pub_err.publish(self._err)
        if self.counters["steps"] % self.diag_every == 0:
            self.pub_diag.publish(self._diagnostics(msg.header.stamp))

    @quiet_at_shutdown
    def _on_trajectory(self, msg: JointTrajectoryMsg) -> None:
        try:
            if self.reference is None:
                raise TrajectoryError("joint_states", "no joint state received yet: nothing to splice onto")
            if (why := self.future.check(stamp_ns(msg.header.stamp))) is not None:
                raise TrajectoryError("header.stamp", why)
            pts = msg.points
            traj = build_trajectory(
                self.joint_names,
                msg.joint_names,
                stamp_ns(msg.header.stamp),
                [stamp_ns(p.time_from_start) for p in pts],
                [p.positions for p in pts],
                [p.velocities for p in pts],
                [p.accelerations for p in pts],
                self.joint_range,
            )
            self.reference.splice(traj, self.last_state_ns, self.tol_q, self.tol_qd, self.max_start_lag_ns)
        except TrajectoryError as err:
            self.counters["trajectories_rejected"] += 1
            self.get_logger().warning(f"rejected joint_trajectory: {err}; keeping the current motion")
            self._answer(msg, err)
            return
        self.counters["trajectories_accepted"] += 1
        self.get_logger().info(
            f"accepted trajectory: {len(msg.points)} points from t={traj.start_ns / 1e9:.3f} s "
            f"to {traj.end_ns / 1e9:.3f} s"
        )
        self._answer(msg, None)

    def _answer(self, msg: JointTrajectoryMsg, err: TrajectoryError | None) -> None:
        """trajectory_status: what became of one joint_trajectory (module docstring)."""
        field, reason = (err.field, str(err)) if err is not None else ("", "")
        t = stamp_ns(msg.header.stamp)
        values = status_values(t, len(msg.points), self.last_state_ns, field, reason)
        text = "accepted" if err is None else f"rejected: {err}; keeping the current motion"
        self._publish_status(t, values, text, err is None)

    def _publish_status(self, t_ns: int, values, message: str, ok: bool) -> None:
        st = DiagnosticStatus(
            level=DiagnosticStatus.OK if ok else DiagnosticStatus.WARN,
            name=f"{self.robot}/ct_pd_controller/trajectory",
            hardware_id=self.robot,
            message=message,
            values=[KeyValue(key=k, value=v) for k, v in values],
        )
        out = DiagnosticArray(status=[st])
        out.header.stamp.sec, out.header.stamp.nanosec = divmod(int(t_ns), 1_000_000_000)
        self.pub_status.publish(out)

    def _watchdog(self) -> None:
        if self.last_state_wall is None or self.lost:
            return
        if time.monotonic() - self.last_state_wall > self.watchdog_timeout:
            self.lost = True
            self.get_logger().warning(
                f"no joint state for {self.watchdog_timeout:.1f} s (last at sim "
                f"t={self.last_state_ns / 1e9:.3f} s): publishing nothing until they resume"
            )

    def _diagnostics(self, stamp) -> DiagnosticArray:
        c = self.counters
        values = {
            "steps": c["steps"],
            "trajectories_accepted": c["trajectories_accepted"],
            "trajectories_rejected": c["trajectories_rejected"],
            "missed_joint_states": c["missed_joint_states"],
            "bad_joint_states": c["bad_joint_states"],
            "resyncs": c["resyncs"],
            "realtime": self.realtime.describe(),
            "trajectory_publishers": self.sub_traj.get_publisher_count(),
        }
        values.update({f"clips/{j}": n for j, n in zip(self.joint_names, c["clips"])})
        trouble = any(c["clips"]) or c["missed_joint_states"] or c["trajectories_rejected"]
        st = DiagnosticStatus(
            level=DiagnosticStatus.WARN if trouble else DiagnosticStatus.OK,
            name=f"{self.robot}/ct_pd_controller",
            hardware_id="volley_cell",
            message="counters since start",
            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()],
        )
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = stamp
        return arr

    def summary(self) -> str:
        c = self.counters
        return (
            f"summary: {c['steps']} commands, clips {c['clips']}, trajectories accepted "
            f"{c['trajectories_accepted']} / rejected {c['trajectories_rejected']}, missed joint states "
            f"{c['missed_joint_states']}, resyncs {c['resyncs']}, scheduling: {self.realtime.describe()}"
        )


def main(args=None) -> int:
    return run_node(CtPdControllerNode, "ct_pd_controller", args)


if __name__ == "__main__":
    raise SystemExit(main())

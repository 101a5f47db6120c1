"""mocap_tracker: a 250 Hz marker-based motion-capture system for the puck (issue #5).

  in   /sim/<puck>/ground_truth  nav_msgs/Odometry     1 kHz, frame 'table', sim-time stamps
  in   /<robot>/joint_states     sensor_msgs/JointState  paddle poses (occlusion)
  out  /mocap/<puck>/pose        geometry_msgs/PoseStamped  frame 'table', stamp = capture time,
                                                            sensor-data QoS
  out  /diagnostics              counters: captured, published, dropped by cause, rejected input

``<puck>`` is the read-only parameter ``puck`` (default ``puck``): one tracker per puck, e.g.
a second one with ``puck:=puck2`` (and a node name of its own) in a cell with two pucks.

Time is the ground truth's stamps (like the controller uses its joint states'): a frame is
captured from the ground-truth message whose stamp reaches the next multiple of the capture
period (4 ms at 250 Hz) and published when the ground-truth stamps reach capture time +
``latency``. So in lockstep the output is deterministic for a given seed. The noise model is
volley_perception.mocap (pure numpy); this node only adapts messages.

Cost per message. Both inputs come at 1 kHz (three topics), but only every fourth ground
truth (a capture instant) and the paddle poses at that instant are used. So the
subscriptions are raw (serialized bytes): a ground-truth message is deserialized and
checked only at a capture instant (the others give just their stamp, read from the CDR
header: ``cdr_stamp_ns``), and the joint states are not spun at all: a keep-last-1
subscription per robot on a helper node that no executor spins (``<name>_paddle_poll``)
is polled for its newest message at a capture and turned into a paddle pose (no Python
callback for the 2 kHz of joint states). Deserializing and checking every message made the node
fall behind the sim on a loaded machine (a publish lag of 50-70 ms of sim time median in a
juggling run on two cores), and the strategies then planned late. Bad input is rejected,
counted and warned about when it is used (DESIGN.md §7); a malformed stamp at any time.
"""

from __future__ import annotations

import math
from collections import Counter, deque

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from volley_description import ROBOTS, joint_names, load_cell
from volley_description.mjcf import PUCK_NAME
from volley_common.stamps import FutureStamps
from volley_common.node_runtime import (
    ThrottledWarnings,
    quiet_at_shutdown,
    run_node,
    take_newest,
    unspun_helper_node,
)
from volley_common.node_runtime import cdr_stamp_ns as raw_stamp_ns

from .mocap import DROP_CAUSES, MOCAP_TRACKER_PARAMETERS, MocapConfig, MocapEmulator, MocapFrame, Occluder


def _set_stamp(stamp, ns: int) -> None:
    stamp.sec, stamp.nanosec = divmod(int(ns), 1_000_000_000)


def cdr_stamp_ns(data: bytes) -> int:
    """node_runtime.cdr_stamp_ns, its errors as this node's InputError on header.stamp."""
    try:
        return raw_stamp_ns(data)
    except ValueError as err:
        raise InputError("header.stamp", str(err)) from None


class InputError(ValueError):
    def __init__(self, field: str, problem: str):
        super().__init__(f"{field}: {problem}")
        self.field = field


class MocapTrackerNode(Node):
    def __init__(self, **node_options):
        super().__init__("mocap_tracker", **node_options)  # node_options: cli_args etc. (container, volley docs)
        p = MOCAP_TRACKER_PARAMETERS.declare(self)
        if not PUCK_NAME.fullmatch(p["puck"]):
            raise ValueError(f"parameter puck: {p['puck']!r} is not a puck name of the form [a-z][a-z0-9_]*")
        self.puck = p["puck"]
        self.truth_topic = f"/sim/{self.puck}/ground_truth"
        self.pose_topic = f"/mocap/{self.puck}/pose"
        self.config = MocapConfig.from_parameters(p)
        self.emu = MocapEmulator(self.config)
        self.period_ns = int(round(1e9 / p["rate"]))
        self.latency_ns = int(round(p["latency"] * 1e9))
        self.occlusion = p["occlusion"]
        self.occlusion_margin = p["occlusion_margin"]
        self.warn_period = p["warn_throttle"]
        self.diag_period_ns = int(round(p["diagnostics_period"] * 1e9))
        self.resync_after = p["time_reversal_resync"]
        self.future = FutureStamps(self, p["max_future"])
        self._load_cell(load_cell(p["cell_file"] or None))
        self.paddles: dict[str, Occluder] = {}
        self._poll_node: Node | None = None
        self._paddle_polls: dict = {}  # robot -> polled joint_states subscription

        self.last_gt_ns: int | None = None
        self.next_capture_ns: int | None = None
        self.next_diag_ns = 0
        self.reversals = 0
        self.pending: deque[MocapFrame] = deque()
        self.rejected: Counter = Counter()
        self.published = 0
        self.publish_lag_ms: list[float] = []  # sim clock at publish - (capture time + latency)
        self._warn = ThrottledWarnings(self.get_logger(), p["warn_throttle"])
        self._create_interfaces(p["robots"])
        self._msg = PoseStamped()
        self._msg.header.frame_id = "table"
        self.get_logger().info(
            f"mocap tracker: {self.truth_topic} -> {self.pose_topic}, {p['rate']:.0f} Hz, latency {self.latency_ns / 1e6:.1f} ms, "
            f"{len(self.config.markers)} markers sigma={self.config.noise_sigma * 1e3:.2f} mm, "
            f"min_markers={self.config.min_markers}, seed={self.config.seed}, occlusion={'on' if self.occlusion else 'off'}"
        )

    def _load_cell(self, cell) -> None:
        """What the tracker needs of the cell: the table (bounds, surface), the arms (paddles)."""
        self.surface_z = float(cell.params["table"]["surface_z"])
        half = cell.params["table"]["width"] / 2
        self.table_box = (half + 0.1, -0.1, cell.params["table"]["length"] + 0.1)
        self.kin = cell.kinematics()
        hx, hy, _ = cell.params["arm"]["paddle_half_size"]
        self.paddle_half = (float(hx), float(hy))
        self.bases = {r: cell.base_pose(r) for r in ROBOTS}
        self.robot_joints = {r: joint_names(r) for r in ROBOTS}

    def _create_interfaces(self, robots) -> None:
        self.pub_pose = self.create_publisher(PoseStamped, self.pose_topic, qos_profile_sensor_data)
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", reliable)
        # Every ground-truth sample of a capture instant matters: a deep reliable queue rides
        # out a stall of the node (up to 1 s of sim time) without losing frames.
        self.create_subscription(
            Odometry,
            self.truth_topic,
            self._on_ground_truth,
            QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE),
            raw=True,
        )
        if not self.occlusion:
            return
        for r in robots:
            if r not in ROBOTS:
                raise ValueError(f"robots: unknown robot {r!r}; expected some of {ROBOTS}")
            # Only the latest paddle pose matters for occlusion: polled at a capture
            # (_update_paddles) from a node no executor spins.
            if self._poll_node is None:
                self._poll_node = unspun_helper_node(self, "paddle_poll")
            self._paddle_polls[r] = self._poll_node.create_subscription(
                JointState,
                f"/{r}/joint_states",
                lambda _: None,
                QoSProfile(depth=1, reliability=qos_profile_sensor_data.reliability),
                raw=True,
            )

    def _reject(self, topic: str, err: InputError) -> None:
        self.rejected[f"{topic}: {err.field}"] += 1
        self._warn(f"{topic}:{err.field}", f"rejected {topic}: {err}")

    # --- inputs --------------------------------------------------------------------------
    def _update_paddles(self) -> None:
        """The paddle poses from the newest joint state of each robot (at a capture); a robot
        with no new joint state since the last capture keeps its paddle pose."""
        for robot, sub in self._paddle_polls.items():
            data = take_newest(sub, JointState, raw=True)
            if data is None:
                continue
            try:
                msg = deserialize_message(data, JointState)
            except Exception as err:  # noqa: BLE001 - rclpy raises several types on bad bytes
                self._reject(f"/{robot}/joint_states", InputError("message", f"not a JointState ({err})"))
                continue
            self._on_joint_state(robot, msg)

    def _on_joint_state(self, robot: str, msg: JointState) -> None:
        topic = f"/{robot}/joint_states"
        try:
            names = list(msg.name)
            if sorted(names) != sorted(self.robot_joints[robot]) or len(msg.position) != len(names):
                raise InputError("name/position", f"expected {self.robot_joints[robot]} with one position each")
            q = np.array([msg.position[names.index(n)] for n in self.robot_joints[robot]])
            if not np.all(np.isfinite(q)):
                raise InputError("position", "contains NaN or inf")
        except InputError as err:
            self._reject(topic, err)
            return
        x, y, phi = self.kin.forward(q)
        pos, rotm = self.bases[robot]
        c = pos[:2] + rotm[:2, :2] @ (x, y)
        axis = rotm[:2, :2] @ (math.cos(phi), math.sin(phi))
        self.paddles[robot] = Occluder(
            float(c[0]), float(c[1]), math.atan2(axis[1], axis[0]), *self.paddle_half, margin=self.occlusion_margin
        )

    def _parse_ground_truth(self, msg: Odometry) -> tuple[float, float, float]:
        if msg.header.frame_id != "table":
            raise InputError("header.frame_id", f"{msg.header.frame_id!r}, expected 'table'")
        p, o = msg.pose.pose.position, msg.pose.pose.orientation
        if not (math.isfinite(p.x) and math.isfinite(p.y)):
            raise InputError("pose.pose.position", "contains NaN or inf")
        q = (o.x, o.y, o.z, o.w)
        if not all(math.isfinite(v) for v in q):
            raise InputError("pose.pose.orientation", "contains NaN or inf")
        if abs(math.sqrt(sum(v * v for v in q)) - 1.0) > 1e-3:
            raise InputError("pose.pose.orientation", "not a unit quaternion")
        xl, yl, yh = self.table_box
        if abs(p.x) > xl or not yl <= p.y <= yh:
            raise InputError("pose.pose.position", f"({p.x:.3f}, {p.y:.3f}) is off the table")
        yaw = math.atan2(2 * (o.w * o.z + o.x * o.y), 1 - 2 * (o.y * o.y + o.z * o.z))
        return p.x, p.y, yaw

    def _check_stamp(self, t: int) -> None:
        """Far ahead of the clock: rejected (volley_common.stamps). Time reversal: rejected,
        until ``time_reversal_resync`` in a row (a restarted sim)."""
        if (why := self.future.check(t)) is not None:
            raise InputError("header.stamp", why)
        if self.last_gt_ns is not None and t <= self.last_gt_ns:
            self.reversals += 1
            if self.reversals < self.resync_after:
                raise InputError("header.stamp", f"time reversal: {t / 1e9:.3f} s after {self.last_gt_ns / 1e9:.3f} s")
            self.get_logger().warning(
                f"{self.reversals} time-reversed ground-truth messages: the sim restarted? "
                f"following the new time line from {t / 1e9:.3f} s"
            )
            self.pending.clear()
            self.next_capture_ns = None
        self.reversals = 0

    @quiet_at_shutdown
    def _on_ground_truth(self, data: bytes) -> None:
        try:
            t = cdr_stamp_ns(data)
            self._check_stamp(t)
            capture = self.next_capture_ns is None or t >= self.next_capture_ns
            if capture:
                x, y, yaw = self._parse_ground_truth(deserialize_message(data, Odometry))  # t: from the CDR
        except InputError as err:
            self._reject(self.truth_topic, err)
            return
        self.last_gt_ns = t
        # publish what the latency releases, oldest first
        while self.pending and self.pending[0].capture_time_ns + self.latency_ns <= t:
            self._publish(self.pending.popleft())
        if self.next_capture_ns is None:
            self.next_capture_ns = -(-t // self.period_ns) * self.period_ns  # first multiple >= t
        if t > self.next_capture_ns:
            # The ground truth of the capture instant never arrived (the node fell behind):
            # a camera does not capture late, so that frame is lost, and counted.
            self.emu.counters["late_captures"] += 1
            self.next_capture_ns = -(-t // self.period_ns) * self.period_ns
        if t == self.next_capture_ns:
            if self.occlusion:
                self._update_paddles()
            occ = list(self.paddles.values()) if self.occlusion else []
            out = self.emu.capture(t, x, y, yaw, occ)
            self.next_capture_ns = (t // self.period_ns + 1) * self.period_ns
            if isinstance(out, MocapFrame):
                if self.latency_ns == 0:
                    self._publish(out)
                else:
                    self.pending.append(out)
        if t >= self.next_diag_ns:
            self.pub_diag.publish(self.diagnostics())
            self.next_diag_ns = t + self.diag_period_ns

    def _publish(self, f: MocapFrame) -> None:
        m = self._msg
        _set_stamp(m.header.stamp, f.capture_time_ns)
        m.pose.position.x, m.pose.position.y, m.pose.position.z = f.x, f.y, self.surface_z
        m.pose.orientation.z, m.pose.orientation.w = math.sin(f.yaw / 2), math.cos(f.yaw / 2)
        self.pub_pose.publish(m)
        self.published += 1
        self.publish_lag_ms.append((self.get_clock().now().nanoseconds - f.capture_time_ns - self.latency_ns) * 1e-6)
        if len(self.publish_lag_ms) > 5000:
            del self.publish_lag_ms[:2500]

    # --- reporting -----------------------------------------------------------------------
    def counter_values(self) -> dict:
        c = self.emu.counters
        v = {
            "frames_captured": c["captured"],
            "frames_published": self.published,
            "frames_pending": len(self.pending),
            "late_captures": c["late_captures"],
            "ghost_markers": c["ghost_markers"],
            "outlier_markers": c["outlier_markers"],
        }
        v.update({f"dropped/{k}": c[f"dropped/{k}"] for k in DROP_CAUSES})
        v.update({f"rejected/{k}": n for k, n in sorted(self.rejected.items())})
        if self.publish_lag_ms:
            median, p99 = np.percentile(np.array(self.publish_lag_ms), [50, 99])
            v["publish_lag_ms_median"], v["publish_lag_ms_p99"] = round(float(median), 1), round(float(p99), 1)
        return v

    def diagnostics(self) -> DiagnosticArray:
        v = self.counter_values()
        st = DiagnosticStatus(
            level=DiagnosticStatus.WARN if self.rejected else DiagnosticStatus.OK,
            name="mocap_tracker",
            hardware_id="volley_cell",
            message="counters since start" + (" (rejected input present)" if self.rejected else ""),
            values=[KeyValue(key=k, value=str(n)) for k, n in v.items()],
        )
        arr = DiagnosticArray(status=[st])
        if self.last_gt_ns is not None:
            _set_stamp(arr.header.stamp, self.last_gt_ns)
        return arr

    def destroy_node(self) -> None:
        if self._poll_node is not None:
            self._poll_node.destroy_node()
            self._poll_node = None
        super().destroy_node()

    def final_diagnostics(self) -> None:
        self.pub_diag.publish(self.diagnostics())

    def summary(self) -> str:
        v = self.counter_values()
        dropped = {k: n for k, n in v.items() if k.startswith("dropped/") and n}
        t = (self.last_gt_ns or 0) / 1e9
        return (
            f"summary: {v['frames_captured']} frames captured, {v['frames_published']} published up to "
            f"t={t:.3f} s sim time, dropped={dropped or 0}, rejected={dict(self.rejected) or 0}, "
            f"publish lag (sim clock - due) median {v.get('publish_lag_ms_median', 0)} ms "
            f"p99 {v.get('publish_lag_ms_p99', 0)} ms"
        )


def main(args=None) -> int:
    return run_node(MocapTrackerNode, "mocap_tracker", args)


if __name__ == "__main__":
    raise SystemExit(main())

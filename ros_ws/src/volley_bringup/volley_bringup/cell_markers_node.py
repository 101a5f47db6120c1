"""cell_markers: the cell as visualization_msgs/MarkerArray on /cell/markers (issue #7).

  in   /sim/<puck>/ground_truth     nav_msgs/Odometry            per puck of ``pucks`` (default [puck]);
                                                                the first puck's stamps drive the rate
  in   /<robot>/joint_states        sensor_msgs/JointState       arms and paddles (forward kinematics)
  in   /<robot>/puck_prediction     nav_msgs/Path (frame table)  predicted puck path
  in   /<robot>/joint_trajectory    trajectory_msgs/JointTrajectory  planned paddle path (FK of positions)
  out  /cell/markers                visualization_msgs/MarkerArray, frame `table`, reliable +
                                    transient local (a late subscriber gets the last array)
  out  /diagnostics                 counters: arrays published, rejected input per topic and field

Everything is in the `table` frame: the project has no tf (tf2 is not installable in the
pip environment, DESIGN.md §2), so set the 3D panel's display frame to `table`.

Static markers (namespaces table, boards, net, mounts) are published at start and again every
``static_period`` wall seconds, so a viewer that joins late (or a paused sim) still gets them.
Dynamic markers (arms, joints, paddles, puck, predicted_path, planned_path) are published
whenever the ground-truth stamps cross a multiple of 1/``rate`` of sim time, so in lockstep
the output follows sim time exactly, however fast the sim runs. Each marker carries the stamp
of the data it shows: the puck and the paths that ground-truth stamp, the arms, joints and
paddles the stamp of the joint state they were computed from. Geometry comes from
volley_description (volley_bringup.cell_geometry); this node only adapts messages. With
several pucks (``pucks:=[puck, puck2]``) each is a disc in namespace ``puck`` with id = its
index in ``pucks`` and the sim's colour for that index.
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter

import numpy as np
from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point
from nav_msgs.msg import Odometry, Path
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import Marker, MarkerArray

from volley_description import ROBOTS, load_cell, validate_pucks
from volley_description.mjcf import puck_rgba
from volley_common.node_runtime import (
    ThrottledWarnings,
    quiet_at_shutdown,
    run_node,
    stamp_ns,
)

from volley_common.params import Param, ParameterSpec

from .cell_geometry import (
    FRAME,
    ROBOT_RGBA,
    Box,
    CellGeometry,
    Disc,
    GeometryInputError,
    HeldPath,
    decimate,
    path_end_ns,
)

STATIC_NAMESPACES = ("table", "boards", "net", "mounts")
DYNAMIC_NAMESPACES = ("arms", "joints", "paddles", "puck", "predicted_path", "planned_path")
ROBOT_ID = {r: i for i, r in enumerate(ROBOTS)}
SPEC = ParameterSpec(
    Param("rate", 30.0, "dynamic markers per second of sim time (on the ground-truth stamps)", range=(1.0, 1000.0)),
    Param("static_period", 1.0, "wall seconds between re-publications of the static markers", range=(0.05, 3600.0)),
    Param("robots", list(ROBOTS), "arms to draw (joint states, predictions, plans)"),
    Param(
        "pucks",
        ["puck"],
        "pucks to draw (/sim/<name>/ground_truth); the first one's stamps drive the rate",
        constraints="non-empty, unique, each matching [a-z][a-z0-9_]*",
    ),
    Param("max_path_points", 200, "predicted/planned paths are thinned to at most this many points", range=(2, 100000)),
    Param(
        "plan_linger",
        0.5,
        "keep drawing a planned path this long (s sim time) after its last point",
        range=(0.0, 600.0),
    ),
    Param(
        "prediction_horizon",
        2.0,
        "draw a predicted path whose poses carry no times this long (s sim time)",
        range=(0.01, 600.0),
    ),
    Param("line_width", 0.01, "width of the path line strips, m", range=(0.001, 0.2)),
    Param("warn_throttle", 1.0, "wall seconds between repeated warnings about the same field", range=(0.0, 60.0)),
    Param("diagnostics_period", 1.0, "sim seconds between /diagnostics reports", range=(0.001, 60.0)),
    Param("cell_file", "", "cell.yaml; empty: volley_description's default"),
)


def _set_stamp(stamp, ns: int) -> None:
    stamp.sec, stamp.nanosec = divmod(int(ns), 1_000_000_000)


def _rgba(c) -> ColorRGBA:
    return ColorRGBA(r=float(c[0]), g=float(c[1]), b=float(c[2]), a=float(c[3]))


class CellMarkersNode(Node):
    def __init__(self, **node_options):
        super().__init__("cell_markers", **node_options)  # node_options: cli_args etc. (container, volley docs)
        p = SPEC.declare(self)
        for r in p["robots"]:
            if r not in ROBOTS:
                raise ValueError(f"robots: unknown robot {r!r}; expected some of {ROBOTS}")
        self.robots = tuple(p["robots"])
        self.pucks = validate_pucks(p["pucks"])
        self.geo = CellGeometry(load_cell(p["cell_file"] or None))
        self.period_ns = int(round(1e9 / p["rate"]))
        self.linger_ns = int(round(p["plan_linger"] * 1e9))
        self.horizon_ns = int(round(p["prediction_horizon"] * 1e9))
        self.max_points = int(p["max_path_points"])
        self.line_width = float(p["line_width"])
        self.warn_period = float(p["warn_throttle"])
        self.diag_period_ns = int(round(p["diagnostics_period"] * 1e9))

        self.next_pub_ns: int | None = None
        self.next_diag_ns = 0
        self.last_truth_ns: int | None = None
        self.puck_xy: dict[str, tuple[float, float]] = {}  # puck name -> latest (x, y)
        self.joint_msgs: dict[str, JointState] = {}
        self.q: dict[str, tuple[np.ndarray, int]] = {}
        self.predictions: dict[str, HeldPath] = {}
        self.plans: dict[str, HeldPath] = {}
        self.shown: set[tuple[str, int]] = set()
        self.published = 0
        self.static_published = 0
        self.rejected: Counter = Counter()
        self._warn = ThrottledWarnings(self.get_logger(), float(p["warn_throttle"]))

        latched = QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
        )
        self.pub = self.create_publisher(MarkerArray, "/cell/markers", latched)
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", reliable)
        for n in self.pucks:
            self.create_subscription(Odometry, f"/sim/{n}/ground_truth", lambda m, n=n: self._on_truth(n, m), reliable)
        latest = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
        for r in self.robots:
            self.create_subscription(
                JointState, f"/{r}/joint_states", lambda m, r=r: self.joint_msgs.__setitem__(r, m), latest
            )
            self.create_subscription(Path, f"/{r}/puck_prediction", lambda m, r=r: self._on_prediction(r, m), reliable)
            self.create_subscription(
                JointTrajectory, f"/{r}/joint_trajectory", lambda m, r=r: self._on_trajectory(r, m), reliable
            )
        self.static_array = self._static_markers()
        self._publish_static()
        # Wall clock: static markers keep coming while the sim is paused or not started.
        self.create_timer(p["static_period"], self._publish_static, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f"cell markers on /cell/markers (frame '{FRAME}'): dynamic at {p['rate']:g} Hz of sim time, "
            f"static every {p['static_period']:g} s, robots {list(self.robots)}"
        )

    # --- warnings ----------------------------------------------------------------------------
    def _reject(self, topic: str, err: GeometryInputError) -> None:
        self.rejected[f"{topic}: {err.field}"] += 1
        self._warn(f"{topic}:{err.field}", f"rejected {topic}: {err}")

    # --- inputs ------------------------------------------------------------------------------
    @quiet_at_shutdown
    def _on_truth(self, puck: str, msg: Odometry) -> None:
        topic = f"/sim/{puck}/ground_truth"
        p = msg.pose.pose.position
        try:
            if msg.header.frame_id != FRAME:
                raise GeometryInputError("header.frame_id", f"{msg.header.frame_id!r}, expected {FRAME!r}")
            if not (math.isfinite(p.x) and math.isfinite(p.y)):
                raise GeometryInputError("pose.pose.position", "contains NaN or inf")
        except GeometryInputError as err:
            self._reject(topic, err)
            return
        self.puck_xy[puck] = (p.x, p.y)
        if puck != self.pucks[0]:
            return
        t = stamp_ns(msg.header.stamp)
        if self.next_pub_ns is None or t < self.next_pub_ns - 2 * self.period_ns:
            self.next_pub_ns = t  # first message, or time went back (a restarted sim)
            self.next_diag_ns = t
        self.last_truth_ns = t
        if t >= self.next_pub_ns:
            self._publish_dynamic(t)
            self.next_pub_ns = (t // self.period_ns + 1) * self.period_ns
        if t >= self.next_diag_ns:
            self.pub_diag.publish(self.diagnostics())
            self.next_diag_ns = t + self.diag_period_ns

    @quiet_at_shutdown
    def _on_prediction(self, robot: str, msg: Path) -> None:
        topic = f"/{robot}/puck_prediction"
        try:
            if msg.header.frame_id != FRAME:
                raise GeometryInputError("header.frame_id", f"{msg.header.frame_id!r}, expected {FRAME!r}")
            pts, stamps = [], []
            for i, ps in enumerate(msg.poses):
                if ps.header.frame_id not in ("", FRAME):
                    raise GeometryInputError(
                        f"poses[{i}].header.frame_id", f"{ps.header.frame_id!r}, expected {FRAME!r}"
                    )
                q = ps.pose.position
                if not all(math.isfinite(v) for v in (q.x, q.y, q.z)):
                    raise GeometryInputError(f"poses[{i}].pose.position", "contains NaN or inf")
                pts.append((q.x, q.y, q.z or self.geo.surface_z))
                stamps.append(stamp_ns(ps.header.stamp))
        except GeometryInputError as err:
            self._reject(topic, err)
            return
        start = stamp_ns(msg.header.stamp)
        self.predictions[robot] = HeldPath(
            np.array(pts).reshape(-1, 3), start, path_end_ns(start, stamps, self.horizon_ns)
        )

    @quiet_at_shutdown
    def _on_trajectory(self, robot: str, msg: JointTrajectory) -> None:
        topic = f"/{robot}/joint_trajectory"
        try:
            ts, pts = self.geo.trajectory_points(robot, msg.joint_names, msg.points)
        except GeometryInputError as err:
            self._reject(topic, err)
            return
        start = stamp_ns(msg.header.stamp)
        self.plans[robot] = HeldPath(pts, start, start + int(round(ts[-1] * 1e9)))

    def _joint_angles(self, robot: str) -> tuple[np.ndarray, int] | None:
        """(q, stamp) of the latest good joint state of ``robot``."""
        msg = self.joint_msgs.pop(robot, None)
        if msg is not None:
            try:
                self.q[robot] = (self.geo.joint_vector(robot, msg.name, msg.position), stamp_ns(msg.header.stamp))
            except GeometryInputError as err:
                self._reject(f"/{robot}/joint_states", err)  # keep drawing the last good pose
        return self.q.get(robot)

    # --- markers -----------------------------------------------------------------------------
    def _marker(self, ns: str, mid: int, mtype: int, stamp_ns: int) -> Marker:
        m = Marker()
        m.header.frame_id = FRAME
        _set_stamp(m.header.stamp, stamp_ns)
        m.ns, m.id, m.type, m.action = ns, mid, mtype, Marker.ADD
        m.pose.orientation.w = 1.0
        m.lifetime = Duration()
        return m

    def _box(self, ns: str, mid: int, b: Box, stamp_ns: int) -> Marker:
        m = self._marker(ns, mid, Marker.CUBE, stamp_ns)
        m.pose.position.x, m.pose.position.y, m.pose.position.z = b.center
        m.pose.orientation.z, m.pose.orientation.w = math.sin(b.yaw / 2), math.cos(b.yaw / 2)
        m.scale.x, m.scale.y, m.scale.z = (2 * v for v in b.half_size)
        m.color = _rgba(b.rgba)
        return m

    def _disc(self, ns: str, mid: int, d: Disc, stamp_ns: int) -> Marker:
        m = self._marker(ns, mid, Marker.CYLINDER, stamp_ns)
        m.pose.position.x, m.pose.position.y, m.pose.position.z = d.center
        m.scale.x = m.scale.y = 2 * d.radius
        m.scale.z = 2 * d.half_height
        m.color = _rgba(d.rgba)
        return m

    def _line(
        self, ns: str, mid: int, pts, width: float, rgba, stamp_ns: int, mtype: int = Marker.LINE_STRIP
    ) -> Marker:
        m = self._marker(ns, mid, mtype, stamp_ns)
        m.points = [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in pts]
        m.scale.x = width
        if mtype == Marker.SPHERE_LIST:
            m.scale.y = m.scale.z = width
        m.color = _rgba(rgba)
        return m

    def _static_markers(self) -> MarkerArray:
        arr = MarkerArray()
        boards = 0
        for b in self.geo.static_boxes():
            if b.name == "surface":
                arr.markers.append(self._box("table", 0, b, 0))
            elif b.name == "net":
                arr.markers.append(self._box("net", 0, b, 0))
            else:
                arr.markers.append(self._box("boards", boards, b, 0))
                boards += 1
        for i, d in enumerate(self.geo.mounts()):
            arr.markers.append(self._disc("mounts", i, d, 0))
        return arr

    def _publish_static(self) -> None:
        try:
            self.pub.publish(self.static_array)
            self.static_published += 1
        except Exception:  # noqa: BLE001 - the context went down under the timer (Ctrl-C)
            if self.context.ok():
                raise

    def dynamic_markers(self, t_ns: int) -> MarkerArray:
        arr = MarkerArray()
        g = self.geo
        for r in self.robots:
            rid = ROBOT_ID[r]
            state = self._joint_angles(r)
            if state is not None:  # arm markers carry the stamp of the joint state they show
                q, tq = state
                pts = g.arm_points(r, q)
                arr.markers.append(self._line("arms", rid, pts, 2 * g.link_radius[0], ROBOT_RGBA[r], tq))
                arr.markers.append(
                    self._line(
                        "joints", rid, pts[:3], 2.4 * g.link_radius[0], (0.25, 0.25, 0.25, 1.0), tq, Marker.SPHERE_LIST
                    )
                )
                arr.markers.append(self._box("paddles", rid, g.paddle_box(r, q), tq))
            for ns, held, rgba in (
                ("predicted_path", self.predictions.get(r), (0.1, 0.7, 0.2, 1.0)),
                ("planned_path", self.plans.get(r), (*ROBOT_RGBA[r][:3], 0.6)),
            ):
                key = (ns, rid)
                if held is not None and held.visible(t_ns, self.linger_ns) and len(held.points) >= 2:
                    arr.markers.append(
                        self._line(ns, rid, decimate(held.points, self.max_points), self.line_width, rgba, t_ns)
                    )
                    self.shown.add(key)
                elif key in self.shown:
                    m = self._marker(ns, rid, Marker.LINE_STRIP, t_ns)
                    m.action = Marker.DELETE
                    arr.markers.append(m)
                    self.shown.discard(key)
        for i, n in enumerate(self.pucks):
            if n in self.puck_xy:
                disc = g.puck(*self.puck_xy[n])  # the first puck keeps cell_geometry's colour
                if i > 0:
                    disc = dataclasses.replace(disc, rgba=puck_rgba(i))
                arr.markers.append(self._disc("puck", i, disc, t_ns))
        return arr

    def _publish_dynamic(self, t_ns: int) -> None:
        self.pub.publish(self.dynamic_markers(t_ns))
        self.published += 1

    # --- reporting ---------------------------------------------------------------------------
    def counter_values(self) -> dict:
        v = {"arrays_published": self.published, "static_published": self.static_published}
        v.update({f"rejected/{k}": n for k, n in sorted(self.rejected.items())})
        return v

    def diagnostics(self) -> DiagnosticArray:
        st = DiagnosticStatus(
            level=DiagnosticStatus.WARN if self.rejected else DiagnosticStatus.OK,
            name="cell_markers",
            hardware_id="volley_cell",
            message="counters since start" + (" (rejected input present)" if self.rejected else ""),
            values=[KeyValue(key=k, value=str(n)) for k, n in self.counter_values().items()],
        )
        arr = DiagnosticArray(status=[st])
        if self.last_truth_ns is not None:
            _set_stamp(arr.header.stamp, self.last_truth_ns)
        return arr

    def final_diagnostics(self) -> None:
        self.pub_diag.publish(self.diagnostics())

    def summary(self) -> str:
        t = (self.last_truth_ns or 0) / 1e9
        return (
            f"summary: {self.published} marker arrays up to t={t:.3f} s sim time, "
            f"{self.static_published} static, rejected={dict(self.rejected) or 0}"
        )


def main(args=None) -> int:
    return run_node(CellMarkersNode, "cell_markers", args)


if __name__ == "__main__":
    raise SystemExit(main())

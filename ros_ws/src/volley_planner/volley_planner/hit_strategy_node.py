"""hit_strategy: puck estimation + flight prediction + eq. 40 strategy for one robot (issue #5).

  in   /mocap/<puck>/pose        geometry_msgs/PoseStamped, frame 'table', stamp = capture time
                                 (parameter ``puck``, default 'puck'; juggling runs one node
                                 per robot and puck, the second as /<robot>/puck2/hit_strategy
                                 with ``puck:=puck2``)
  out  hit_request               trajectory_msgs/MultiDOFJointTrajectory (volley_common.hit_request):
                                 /<robot>/hit_request, /<robot>/puck2/hit_request for the second
                                 puck (the planner's ``pucks`` parameter)
  in   /<robot>/feasibility      diagnostic_msgs/DiagnosticArray: the planner's verdicts; a request it
                                 did not execute ('stop', stop_kind 'infeasible', 'compute_budget'
                                 or 'late': request_filter.REPLAN_STOP_KINDS) is avoided and another hit chosen
                                 for the same flight (``replan_on_infeasible``;
                                 the puck2 node remaps it to the robot's: one planner per robot);
                                 with ``hit_spacing`` (juggling) the 'execute' verdicts for the
                                 other pucks' requests are the robot's other hits, which a hit
                                 keeps that far from in time while some admissible hit can
  out  /<robot>/puck_prediction  nav_msgs/Path, frame 'table': the predicted incoming flight up to
                                 t_h, then the planned return up to its landing (one pose per
                                 ``path_dt``, each stamped with its predicted time)
  in   other pucks' predictions   nav_msgs/Path: /<robot>/puck_prediction (first puck) or
                                 /<robot>/<puck>/puck_prediction of both robots, for every puck of
                                 ``avoid_pucks`` (juggling): a return that passes closer than
                                 ``puck_clearance`` to one is not chosen if another one can be
  out  /diagnostics              counters: frames by estimator outcome, rejected input by field,
                                 requests issued/updated/suppressed/frozen, plans that failed
                                 (by reason), compute time per frame

Run one per robot in its namespace: ``volley run volley_planner hit_strategy --ros-args -r
__ns:=/left``. The estimator (volley_perception.puck_estimator, a Kalman filter with board
bounces) fuses every frame; once it has ``min_frames`` frames and its velocity σ is below
``max_velocity_sigma``, each frame's estimate goes through ``request_filter.RequestFilter``
(flight prediction + eq. 40 + hysteresis), which decides whether a request is (re)issued.
The state and the decisions are ``strategy.session.StrategySession``'s; this node only
translates messages and parameters (``strategy.config.STRATEGY_PARAMETERS``).
"""

from __future__ import annotations

import math

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from trajectory_msgs.msg import MultiDOFJointTrajectory

from volley_common.stamps import FutureStamps
from volley_common import hit_request
from volley_common.node_runtime import ThrottledWarnings, quiet_at_shutdown, run_node, stamp_ns
from volley_description import ROBOTS
from volley_planner.strategy.config import STRATEGY_PARAMETERS
from volley_planner.strategy.session import PredictedPath, StrategySession, Update, prediction_topic


def _stamp(stamp, t: float) -> None:
    stamp.sec, stamp.nanosec = divmod(int(round(t * 1e9)), 1_000_000_000)


def _seconds(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


class HitStrategyNode(Node):
    def __init__(self, **node_options):
        super().__init__("hit_strategy", **node_options)  # node_options: cli_args etc. (container, volley docs)
        p = STRATEGY_PARAMETERS.declare(self)
        self.session = StrategySession.from_parameters(
            p, self.get_namespace(), clock=lambda: self.get_clock().now().nanoseconds
        )
        self.robot, self.puck = self.session.config.robot, self.session.config.puck
        self.pose_topic = self.session.config.pose_topic
        self._warn = ThrottledWarnings(self.get_logger(), p["warn_throttle"])
        self.future = FutureStamps(self, p["max_future"])

        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_request = self.create_publisher(MultiDOFJointTrajectory, "hit_request", reliable)
        self.pub_path = self.create_publisher(Path, "puck_prediction", reliable)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", reliable)
        # Best effort like the tracker's publisher, but deep: a frame that arrives while a plan
        # is computed waits instead of being dropped (the node's output is then a function of
        # the frames alone, so a replayed bag reproduces the requests).
        frames = QoSProfile(
            depth=200, reliability=qos_profile_sensor_data.reliability, durability=qos_profile_sensor_data.durability
        )
        self.create_subscription(PoseStamped, self.pose_topic, self._on_pose, frames)
        for puck in self.session.config.avoid_pucks:
            for r in ROBOTS:
                self.create_subscription(
                    Path,
                    prediction_topic(r, puck),
                    lambda m, puck=puck, r=r: self._on_other_prediction(puck, r, m),
                    reliable,
                )
        if p["replan_on_infeasible"]:
            deep = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
            self.create_subscription(DiagnosticArray, "feasibility", self._on_feasibility, deep)
        self.get_logger().info(self.session.describe())

    # --- input ---------------------------------------------------------------------------
    @quiet_at_shutdown
    def _on_pose(self, msg: PoseStamped) -> None:
        if msg.header.frame_id != "table":
            self._apply(self.session.reject_pose("header.frame_id", f"{msg.header.frame_id!r}, expected 'table'"))
            return
        o = msg.pose.orientation
        q = (o.x, o.y, o.z, o.w)
        if not all(math.isfinite(v) for v in q) or abs(math.sqrt(sum(v * v for v in q)) - 1.0) > 1e-3:
            self._apply(self.session.reject_pose("pose.orientation", f"not a finite unit quaternion: {q}"))
            return
        if (why := self.future.check(stamp_ns(msg.header.stamp))) is not None:
            self._apply(self.session.reject_pose("header.stamp", why))
            return
        yaw = math.atan2(2 * (o.w * o.z + o.x * o.y), 1 - 2 * (o.y * o.y + o.z * o.z))
        p = msg.pose.position
        self._apply(self.session.on_pose(stamp_ns(msg.header.stamp), p.x, p.y, yaw))

    @quiet_at_shutdown
    def _on_other_prediction(self, puck: str, robot: str, msg: Path) -> None:
        topic = prediction_topic(robot, puck)
        if msg.header.frame_id != "table":
            key = f"{topic}: header.frame_id"
            self._apply(self.session.reject(key, f"{key} {msg.header.frame_id!r}, expected 'table'"))
            return
        if (why := self.future.check(stamp_ns(msg.header.stamp))) is not None:
            key = f"{topic}: header.stamp"
            self._apply(self.session.reject(key, f"{key} {why}"))
            return
        t = np.array([_seconds(ps.header.stamp) for ps in msg.poses])
        xy = np.array([(ps.pose.position.x, ps.pose.position.y) for ps in msg.poses]).reshape(-1, 2)
        self._apply(self.session.on_other_traffic(puck, robot, _seconds(msg.header.stamp), t, xy))

    @quiet_at_shutdown
    def _on_feasibility(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            self._apply(self.session.on_feasibility({kv.key: kv.value for kv in st.values}))

    # --- output --------------------------------------------------------------------------
    def _apply(self, update: Update) -> None:
        """Publish and log what the session decided."""
        log = self.get_logger()
        if update.rejected is not None:
            self._warn(update.rejected.key, f"rejected {update.rejected.message}")
        for text in update.debug:
            log.debug(text)
        if update.request is not None:
            self.pub_request.publish(hit_request.to_msg(update.request))
        if update.path is not None:
            self.pub_path.publish(self._path(update.path))
        for text in update.info:
            log.info(text)
        if update.diagnostics_due:
            self.pub_diag.publish(self.diagnostics())

    @staticmethod
    def _path(path: PredictedPath) -> Path:
        msg = Path()
        msg.header.frame_id = "table"
        _stamp(msg.header.stamp, path.stamp)
        for t, (x, y) in zip(path.times, path.xy):
            ps = PoseStamped()
            ps.header.frame_id = "table"
            _stamp(ps.header.stamp, t)
            ps.pose.position.x, ps.pose.position.y = float(x), float(y)
            ps.pose.orientation.w = 1.0
            msg.poses.append(ps)
        return msg

    # --- reporting -----------------------------------------------------------------------
    def diagnostics(self) -> DiagnosticArray:
        rejected = bool(self.session.rejected)
        st = DiagnosticStatus(
            level=DiagnosticStatus.WARN if rejected else DiagnosticStatus.OK,
            name=f"{self.robot}/hit_strategy",
            hardware_id=self.robot,
            message="counters since start" + (" (rejected input present)" if rejected else ""),
            values=[KeyValue(key=k, value=str(n)) for k, n in self.session.counter_values().items()],
        )
        arr = DiagnosticArray(status=[st])
        if self.session.last_frame_ns is not None:
            arr.header.stamp.sec, arr.header.stamp.nanosec = divmod(self.session.last_frame_ns, 1_000_000_000)
        return arr

    def final_diagnostics(self) -> None:
        self.pub_diag.publish(self.diagnostics())

    def summary(self) -> str:
        return self.session.summary()


def main(args=None) -> int:
    return run_node(HitStrategyNode, "hit_strategy", args)


if __name__ == "__main__":
    raise SystemExit(main())

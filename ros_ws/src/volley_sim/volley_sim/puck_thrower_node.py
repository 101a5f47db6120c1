"""puck_thrower: the human opponent (issue #5). Throws the puck from the far side into a
robot's field through /sim/<puck>/set_state, with seeded human-like throws (volley_sim.throws).
``<puck>`` is the read-only parameter ``puck`` (default ``puck``; ``puck2`` throws the second
puck of a two-puck cell).

Time is the sim's: the node follows /sim/<puck>/ground_truth stamps, so in lockstep the throws
land on the same sim steps on every run. mode=schedule throws every ``period`` s of sim time;
mode=per_rally throws once the last rally is over (volley_sim.throws.RallyWatch: the puck
rested for ``settle_time``, touched the bottom board ``settle_time`` ago, or ``rally_timeout``
passed).
"""
from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from volley_description import load_cell
from volley_description.mjcf import PUCK_NAME
from volley_description.node_runtime import float_range, quiet_at_shutdown, run_node

from .throws import RallyWatch, Thrower


class PuckThrowerNode(Node):
    def __init__(self):
        super().__init__("puck_thrower")

        specs = {
            "target": ("left", ParameterDescriptor(description="robot to throw at: left, right or alternate",
                                                   read_only=True, additional_constraints="left, right, alternate")),
            "mode": ("per_rally", ParameterDescriptor(description="schedule (every period) or per_rally",
                                                      read_only=True, additional_constraints="schedule, per_rally")),
            "period": (2.0, ParameterDescriptor(description="schedule: sim seconds between throws",
                                                floating_point_range=float_range(0.2, 600.0))),
            "first_throw_at": (0.5, ParameterDescriptor(description="sim time of the first throw (s)",
                                                        floating_point_range=float_range(0.0, 600.0))),
            "settle_time": (0.3, ParameterDescriptor(description="per_rally: the puck rests this long (s) "
                                                                 "before the next throw", floating_point_range=float_range(0.0, 60.0))),
            "rest_speed": (0.05, ParameterDescriptor(description="per_rally: below this speed (m/s) the puck "
                                                                 "counts as resting (juggling: a puck sliding on the "
                                                                 "bottom board is lost long before it stops)",
                                                     floating_point_range=float_range(0.0, 5.0))),
            "lost_below_y": (0.0, ParameterDescriptor(description="per_rally: a puck whose centre comes below "
                                                                  "this y (m) touched the bottom board and is lost: "
                                                                  "thrown again settle_time later (juggling); 0: off",
                                                      floating_point_range=float_range(0.0, 1.0))),
            "rally_timeout": (6.0, ParameterDescriptor(description="per_rally: throw again after this long (s) "
                                                                   "whatever the puck does", floating_point_range=float_range(0.5, 600.0))),
            "max_throws": (0, ParameterDescriptor(description="stop after this many throws; 0: no limit",
                                                  integer_range=[IntegerRange(from_value=0, to_value=1_000_000, step=1)])),
            "seed": (0, ParameterDescriptor(description="seed of the throw distribution", read_only=True)),
            "puck": ("puck", ParameterDescriptor(description="the puck thrown: publishes /sim/<puck>/set_state, "
                                                             "follows /sim/<puck>/ground_truth", read_only=True,
                                                 additional_constraints="a name of the form [a-z][a-z0-9_]*")),
            "cell_file": ("", ParameterDescriptor(description="cell.yaml; empty: volley_description's default",
                                                  read_only=True)),
        }
        p = {name: self.declare_parameter(name, default, d).value for name, (default, d) in specs.items()}
        if p["target"] not in ("left", "right", "alternate"):
            raise ValueError(f"parameter target must be left, right or alternate, got {p['target']!r}")
        if p["mode"] not in ("schedule", "per_rally"):
            raise ValueError(f"parameter mode must be schedule or per_rally, got {p['mode']!r}")
        if not PUCK_NAME.fullmatch(p["puck"]):
            raise ValueError(f"parameter puck: {p['puck']!r} is not a puck name of the form [a-z][a-z0-9_]*")
        self.p = p
        cell = load_cell(p["cell_file"] or None)
        self.thrower = Thrower(cell.gravity_in_plane, cell.params["puck"]["linear_damping"], seed=p["seed"])
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.pub = self.create_publisher(Odometry, f"/sim/{p['puck']}/set_state", qos)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", qos)
        self.create_subscription(Odometry, f"/sim/{p['puck']}/ground_truth", self._on_truth, qos)
        self.throws = 0
        self.next_throw_ns = int(p["first_throw_at"] * 1e9)
        self.rally = RallyWatch(p["settle_time"], p["rest_speed"], p["lost_below_y"], p["rally_timeout"])
        self.last_stamp_ns = -1
        self.get_logger().info(f"throwing {p['puck']} at {p['target']} ({p['mode']}), "
                               f"first at t={p['first_throw_at']:.2f} s, seed {p['seed']}")

    @quiet_at_shutdown
    def _on_truth(self, msg: Odometry) -> None:
        t = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if t <= self.last_stamp_ns:
            return  # a repeated or reordered ground-truth stamp: nothing new to decide on
        self.last_stamp_ns = t
        if self.p["max_throws"] and self.throws >= self.p["max_throws"]:
            return
        if self.p["mode"] == "per_rally":
            v = msg.twist.twist.linear
            if self.rally.over(t, math.hypot(v.x, v.y), msg.pose.pose.position.y):
                self.next_throw_ns = min(self.next_throw_ns, t)
        if t >= self.next_throw_ns:
            self._throw(t)

    def _throw(self, t_ns: int) -> None:
        target = self.p["target"]
        if target == "alternate":
            target = "left" if self.throws % 2 == 0 else "right"
        s = self.thrower.throw(target)
        msg = Odometry()
        msg.header.frame_id, msg.child_frame_id = "table", self.p["puck"]
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
        msg.pose.pose.position.x, msg.pose.pose.position.y = s.x, s.y
        msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = math.sin(s.yaw / 2), math.cos(s.yaw / 2)
        msg.twist.twist.linear.x, msg.twist.twist.linear.y, msg.twist.twist.angular.z = s.vx, s.vy, s.wz
        self.pub.publish(msg)
        self.throws += 1
        self.rally.thrown(t_ns)
        if self.p["mode"] == "schedule":
            # on the schedule's own grid: a throw that came a few steps late (ground truth lost
            # on a loaded machine) does not shift the ones after it
            period_ns = int(round(self.p["period"] * 1e9))
            while self.next_throw_ns <= t_ns:
                self.next_throw_ns += period_ns
        else:
            self.next_throw_ns = 2 ** 62
        self.get_logger().info(f"throw {self.throws} at {target} t={t_ns / 1e9:.3f} s: from ({s.x:.2f}, {s.y:.2f}) "
                               f"v=({s.vx:.2f}, {s.vy:.2f}) m/s, spin {s.wz:.1f} rad/s")
        diag = DiagnosticArray(status=[DiagnosticStatus(
            level=DiagnosticStatus.OK, name="puck_thrower", hardware_id="volley_cell", message="throws so far",
            values=[KeyValue(key="throws", value=str(self.throws)), KeyValue(key="last_target", value=target)])])
        diag.header.stamp = msg.header.stamp
        self.pub_diag.publish(diag)

    def summary(self) -> str:
        return f"summary: {self.throws} throws"


def main(args=None) -> int:
    return run_node(PuckThrowerNode, "puck_thrower", args)


if __name__ == "__main__":
    raise SystemExit(main())

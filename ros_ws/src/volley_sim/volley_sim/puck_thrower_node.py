"""puck_thrower: the human opponent (issue #5). Throws the puck from the far side into a
robot's field through /sim/<puck>/set_state, with seeded human-like throws (volley_sim.throws).
``<puck>`` is the read-only parameter ``puck`` (default ``puck``; ``puck2`` throws the second
puck of a two-puck cell).

Time is the sim's: the node follows /sim/<puck>/ground_truth stamps, so in lockstep the throws
land on the same sim steps on every run. mode=schedule throws every ``period`` s of sim time;
mode=per_rally throws once the last rally is over (volley_sim.throws.RallyWatch: the puck
rested for ``settle_time``, touched the bottom board ``settle_time`` ago, or ``rally_timeout``
passed).

With ``avoid_pucks`` (juggling) the thrower also follows those pucks' ground truth and waits
for a clear moment: of up to ``max_draws`` throws it takes the first whose free flight keeps
``throw_clearance`` from every other puck's over ``clearance_horizon``
(volley_sim.throws.closest_approach); if none does, it tries again ``retry_after`` later.
With ``turn_band`` > 0 a throw after the first also waits, at most ``turn_max_wait``, until
every other puck in play moves away from the target robot within the band from
``turn_band_start`` to ``turn_band_start + turn_band`` m past the net
(volley_sim.throws.in_turn): a puck lost while juggling comes back half a cycle from the
other one, not at whatever phase its loss left it.
"""

from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from volley_description import load_cell
from volley_description.mjcf import PUCK_NAME
from volley_common.stamps import FutureStamps
from volley_common.node_runtime import ThrottledWarnings, fast_subscription, quiet_at_shutdown, run_node, stamp_ns

from volley_description import validate_pucks

from .sim_core import PuckState
from .parameters import THROWER_PARAMETERS
from .throws import RallyWatch, Thrower, ThrowRanges, closest_approach, in_turn


def _range(p: dict, name: str, lo: float, hi: float) -> tuple[float, float]:
    """Parameter ``name`` as a (lo, hi) range strictly inside (``lo``, ``hi``)."""
    v = [float(x) for x in p[name]]
    if len(v) != 2 or not all(math.isfinite(x) for x in v) or not lo < v[0] <= v[1] < hi:
        raise ValueError(f"parameter {name}: {list(p[name])} is not [lo, hi] with {lo:g} < lo <= hi < {hi:g}")
    return v[0], v[1]


class PuckThrowerNode(Node):
    def __init__(self, **node_options):
        super().__init__("puck_thrower", **node_options)  # node_options: cli_args etc. (container, volley docs)

        p = THROWER_PARAMETERS.declare(self)
        if not PUCK_NAME.fullmatch(p["puck"]):
            raise ValueError(f"parameter puck: {p['puck']!r} is not a puck name of the form [a-z][a-z0-9_]*")
        avoid = [a for a in p["avoid_pucks"] if a]
        if avoid:
            validate_pucks(avoid)
        if p["puck"] in avoid:
            raise ValueError(f"parameter avoid_pucks: {avoid} contains the thrown puck {p['puck']!r}")
        self.p = p
        cell = load_cell(p["cell_file"] or None)
        t = cell.params["table"]
        ranges = ThrowRanges(
            target_x=_range(p, "target_x", -float(t["width"]) / 2, 0.0),
            target_y=_range(p, "target_y", 0.0, float(t["length"])),
        )
        self.table = (float(t["width"]) / 2, float(t["length"]), float(cell.params["puck"]["radius"]))
        self.others: dict[str, bytes | None] = {a: None for a in avoid}
        self.waits = 0
        self.turn_waits = 0
        self.due_since_ns: int | None = None  # the throw is due since (turn_band waits)
        self.thrower = Thrower(
            cell.gravity_in_plane, cell.params["puck"]["linear_damping"], seed=p["seed"], ranges=ranges
        )
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.pub = self.create_publisher(Odometry, f"/sim/{p['puck']}/set_state", qos)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", qos)
        # Shallow on purpose: a stalled thrower catches up with the newest ground truth (its throw
        # then comes late by the samples it lost) instead of working through a backlog and
        # throwing, with a schedule-true stamp, into a sim that has moved on.
        fast_subscription(self, Odometry, f"/sim/{p['puck']}/ground_truth", self._on_truth, qos)
        for other in avoid:
            # raw: 1 kHz each, and only the newest one matters when a throw is due
            self.create_subscription(
                Odometry,
                f"/sim/{other}/ground_truth",
                lambda data, other=other: self.others.__setitem__(other, data),
                qos,
                raw=True,
            )
        self.throws = 0
        self.next_throw_ns = int(p["first_throw_at"] * 1e9)
        self.rally = RallyWatch(p["settle_time"], p["rest_speed"], p["lost_below_y"], p["rally_timeout"])
        self.last_stamp_ns = -1
        self.future = FutureStamps(self, p["max_future"])
        self._warn = ThrottledWarnings(self.get_logger(), 1.0)
        self.get_logger().info(
            f"throwing {p['puck']} at {p['target']} ({p['mode']}), "
            f"first at t={p['first_throw_at']:.2f} s, seed {p['seed']}, passing x in "
            f"[{ranges.target_x[0]:+.2f}, {ranges.target_x[1]:+.2f}] m (for the left robot; "
            f"mirrored for the right), y in [{ranges.target_y[0]:.2f}, {ranges.target_y[1]:.2f}] m"
            + (f"; keeps {p['throw_clearance']:.2f} m from {avoid}" if avoid else "")
        )

    def _other_states(self) -> list[PuckState]:
        """The other pucks' newest ground truth (serialized until now); unreadable or
        non-finite ones are left out (the sim publishes them; nothing to reject here)."""
        out = []
        for data in self.others.values():
            if data is None:
                continue
            try:
                m = deserialize_message(data, Odometry)
            except Exception:  # noqa: BLE001 - rclpy raises several types on bad bytes
                continue
            p, v = m.pose.pose.position, m.twist.twist.linear
            s = PuckState(p.x, p.y, 0.0, v.x, v.y, m.twist.twist.angular.z)
            if all(math.isfinite(a) for a in (s.x, s.y, s.vx, s.vy)):
                out.append(s)
        return out

    @quiet_at_shutdown
    def _on_truth(self, msg: Odometry) -> None:
        t = stamp_ns(msg.header.stamp)
        if t <= self.last_stamp_ns:
            return  # a repeated or reordered ground-truth stamp: nothing new to decide on
        if (why := self.future.check(t)) is not None:
            self._warn("future", f"ignoring ground truth: {why} (ignored so far: {self.future.rejected})")
            return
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
        if self._waits_for_turn(t_ns, target):
            return
        s = self._clear_throw(t_ns, target)
        if s is None:
            return
        msg = Odometry()
        msg.header.frame_id, msg.child_frame_id = "table", self.p["puck"]
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
        msg.pose.pose.position.x, msg.pose.pose.position.y = s.x, s.y
        msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = math.sin(s.yaw / 2), math.cos(s.yaw / 2)
        msg.twist.twist.linear.x, msg.twist.twist.linear.y, msg.twist.twist.angular.z = s.vx, s.vy, s.wz
        self.pub.publish(msg)
        self.throws += 1
        waited = ""
        if self.due_since_ns is not None:
            w = (t_ns - self.due_since_ns) / 1e9
            in_time = w < self.p["turn_max_wait"]
            waited = f" (in turn after {w:.2f} s)" if in_time else f" (not in turn after {w:.2f} s: thrown anyway)"
        self.due_since_ns = None
        self.rally.thrown(t_ns)
        if self.p["mode"] == "schedule":
            # on the schedule's own grid: a throw that came a few steps late (ground truth lost
            # on a loaded machine) does not shift the ones after it
            period_ns = int(round(self.p["period"] * 1e9))
            while self.next_throw_ns <= t_ns:
                self.next_throw_ns += period_ns
        else:
            self.next_throw_ns = 2**62
        self.get_logger().info(
            f"throw {self.throws} at {target} t={t_ns / 1e9:.3f} s: from ({s.x:.2f}, {s.y:.2f}) "
            f"v=({s.vx:.2f}, {s.vy:.2f}) m/s, spin {s.wz:.1f} rad/s{waited}"
        )
        self._publish_throw_count(msg.header.stamp, target)

    def _waits_for_turn(self, t_ns: int, target: str) -> bool:
        """turn_band: a throw after the first waits (retrying every retry_after) until the
        other pucks are in turn (throws.in_turn), at most turn_max_wait."""
        if not (self.others and self.p["turn_band"] > 0 and self.throws > 0):
            return False
        self.due_since_ns = t_ns if self.due_since_ns is None else self.due_since_ns
        waited = t_ns - self.due_since_ns
        p = self.p
        if waited >= p["turn_max_wait"] * 1e9 or in_turn(
            self._other_states(), target, p["turn_band"], p["rest_speed"], p["lost_below_y"], p["turn_band_start"]
        ):
            return False
        if waited == 0:
            self.turn_waits += 1
            a = p["turn_band_start"]
            self.get_logger().info(
                f"throw due at t={t_ns / 1e9:.3f} s: waiting for {list(self.others)} to move away from {target} "
                f"between {a:+.2f} and {a + p['turn_band']:+.2f} m past the net (at most {p['turn_max_wait']:.1f} s)"
            )
        self.next_throw_ns = t_ns + int(round(p["retry_after"] * 1e9))
        return True

    def _clear_throw(self, t_ns: int, target: str):
        """A throw at ``target`` whose flight keeps throw_clearance from the other pucks'
        (max_draws tries), or None: then it is retried retry_after later."""
        s = self.thrower.throw(target)
        if not self.others:
            return s
        others, g, c = self._other_states(), self.thrower.g, self.thrower.c
        clear = lambda st: closest_approach(st, others, g, c, *self.table, self.p["clearance_horizon"])  # noqa: E731
        draws, gap = 1, clear(s)
        while gap < self.p["throw_clearance"] and draws < self.p["max_draws"]:
            s, draws = self.thrower.throw(target), draws + 1
            gap = clear(s)
        if gap >= self.p["throw_clearance"]:
            return s
        self.waits += 1
        self.next_throw_ns = t_ns + int(round(self.p["retry_after"] * 1e9))
        if self.waits % 20 == 1:
            self.get_logger().info(
                f"no throw of {draws} clear of {list(self.others)} at t={t_ns / 1e9:.3f} s: "
                f"waiting (waits so far: {self.waits})"
            )
        return None

    def _publish_throw_count(self, stamp, target: str) -> None:
        st = DiagnosticStatus(
            level=DiagnosticStatus.OK,
            name="puck_thrower",
            hardware_id="volley_cell",
            message="throws so far",
            values=[KeyValue(key="throws", value=str(self.throws)), KeyValue(key="last_target", value=target)],
        )
        diag = DiagnosticArray(status=[st])
        diag.header.stamp = stamp
        self.pub_diag.publish(diag)

    def summary(self) -> str:
        return (
            f"summary: {self.throws} throws"
            + (f", {self.waits} waits for a clear throw" if self.others else "")
            + (f", {self.turn_waits} throws waited for their turn" if self.p["turn_band"] > 0 else "")
        )


def main(args=None) -> int:
    return run_node(PuckThrowerNode, "puck_thrower", args)


if __name__ == "__main__":
    raise SystemExit(main())

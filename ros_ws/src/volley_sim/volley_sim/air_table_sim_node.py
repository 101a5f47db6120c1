"""air_table_sim: the MuJoCo air table as a ROS 2 node; it owns time (DESIGN.md §6).

Publishes (every 1 ms step): /clock, /<robot>/joint_states, /sim/<puck>/ground_truth per
puck (nav_msgs/Odometry, child_frame_id = the puck's name); /diagnostics every
``diagnostics_period`` of sim time; /sim/<robot>/paddle_wrench (geometry_msgs/WrenchStamped,
``paddle_contact``) for every step in which a puck touches that paddle, stamped with the
step's start, and one zero wrench at the first step without. Subscribes /<robot>/effort_command and
/sim/<puck>/set_state per puck; serves /sim/reset (std_srvs/Trigger: every puck back to its
rest position).

``pucks`` (read-only, default ``[puck]``) names the pucks: ``pucks:=[puck, puck2]`` gives a
cell with two pucks (juggling), each with its own topics (/sim/puck2/ground_truth,
/sim/puck2/set_state), the same physical spec (cell.yaml ``puck:``), its own rest position
(cell.yaml ``puck.extra_initial_positions``) and contacts with the other pucks. A set_state
is validated per puck (rejected, counted under its topic: off the table, NaN/inf,
implausibly fast, overlapping another puck) and moves only that puck.

The 1 kHz cycle (``command_cycle``): publish the state of step k, integrate k -> k+1 with
the command that answers it. sync_mode=lockstep: wait for every *active* controller's answer
(a controller is active while its effort_command writer is on the graph, alive, and hears
our joint states; one that joins is waited for from the next step on); every
``lockstep_timeout`` of wall time without it, the sim checks the controller: still there, it
goes on waiting (no miss: a slow controller never changes the run) and sends the state again
(DDS matches the two ends one at a time, and a sample that reached a reader not yet matched to
the writer is dropped: a joining or respawned controller may not have it); gone, it is dropped (one miss; the brake of
``AirTableSim.engage_brake`` holds its arm) and waited for again once it is back. sync_mode=realtime: step on the wall clock (scaled by
``real_time_factor``); the answer must arrive before the next step's tick, else the newest
accepted command is held and the step counts as a miss; the summary gives each robot's
command-age histogram and round-trip latency. Falling behind the wall clock counts as an
overrun. ``realtime_priority`` / ``cpu_affinity`` / ``lock_memory``: as ros2_control's
controller manager (``volley_common.realtime``).

Ground-truth twist is expressed in the ``table`` frame (not the puck's spinning body
frame): that is what predictors and the referee need.
"""

from __future__ import annotations

import math
import time


import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from volley_description import joint_names, validate_pucks
from volley_common.node_runtime import (
    ThrottledWarnings,
    apply_realtime_parameters,
    command_qos,
    quiet_at_shutdown,
    run_node,
    spin_once,
    stamp_ns,
    stream_qos,
)

from .command_cycle import CommandAges
from .paddle_contact import PaddleContacts
from .parameters import SIM_PARAMETERS
from .sim_core import AirTableSim, CommandError, PuckState


def _set_stamp(stamp, ns: int) -> None:
    stamp.sec, stamp.nanosec = divmod(ns, 1_000_000_000)


#: wall s a controller that joined may take to give its first answer before it is dropped again
JOIN_TIMEOUT = 2.0
#: s an ending run waits at most for its subscribers to acknowledge the last samples
FINAL_ACK_TIMEOUT = 3.0


class AirTableSimNode(Node):
    def __init__(self, **node_options):
        super().__init__("air_table_sim", **node_options)  # node_options: cli_args etc. (container, volley docs)
        p = self._declare_parameters()
        self._refuse_a_second_sim(p["another_sim_check"])
        self.sync_mode = p["sync_mode"]
        self.sim = AirTableSim(p["cell_file"] or None, robots=p["robots"], pucks=p["pucks"])
        self.robots = self.sim.robots
        self.pucks = self.sim.pucks
        self.lockstep_timeout = p["lockstep_timeout"]
        self.command_max_age_ns = int(p["command_max_age"] * 1e9)
        self.command_timeout_ns = int(round(p["command_timeout"] * 1e9))
        self.command_timeouts = {r: 0 for r in self.robots}  # brakes engaged by the command timeout
        self.real_time_factor = p["real_time_factor"]
        self.max_sim_time_ns = int(p["max_sim_time"] * 1e9)
        self.diag_period_steps = max(1, int(round(p["diagnostics_period"] / self.sim.dt)))
        self.clock_period_ns = max(1, int(round(p["clock_period"] / self.sim.dt))) * self.sim.dt_ns
        self._warn = ThrottledWarnings(self.get_logger(), p["warn_throttle"])
        self.wait_for_controllers = p["wait_for_controllers"]

        self.answered = {r: False for r in self.robots}  # lockstep: command for step k arrived
        self.last_cmd_ns = {r: -1 for r in self.robots}  # stamp of the latest accepted command
        self.active = set()
        self.alive = {r: True for r in self.robots}  # effort writer's liveliness (QoS event)
        self.slow_waits = {r: 0 for r in self.robots}  # lockstep timeouts with the controller still there
        self.joined_ns = {r: 0 for r in self.robots}  # sim time a controller (last) joined
        self._create_interfaces()
        self.paddle_contacts = PaddleContacts(self.sim.cell, self.robots)
        self._touching: set[str] = set()  # robots whose paddle a puck touched in the last step

        self._js_msgs = {r: JointState(name=joint_names(r)) for r in self.robots}
        self._clock_msg = Clock()
        self._gt_msgs = {}
        for n in self.pucks:
            g = self._gt_msgs[n] = Odometry()
            g.header.frame_id = "table"
            g.child_frame_id = n
            g.pose.pose.position.z = float(self.sim.cell.params["table"]["surface_z"])
        self._next_graph_check = 0.0
        self._next_diag_wall = 0.0
        self.overruns = 0
        # Where the wall time goes (perf_counter seconds), for the summary and bench/sim_rtf.py.
        self.timing = {"physics": 0.0, "publish": 0.0, "wait": 0.0}
        # per robot: the applied command's age per step, and the state -> command round trip
        self.ages = CommandAges(self.robots, self.sim.dt_ns)
        self.wall_start = None
        self.realtime = apply_realtime_parameters(self, p)
        self.get_logger().info(
            f"air table ready: sync_mode={self.sync_mode}, robots={list(self.robots)}, pucks={list(self.pucks)}, "
            f"dt={self.sim.dt * 1e3:.1f} ms, /clock every {self.clock_period_ns / 1e6:g} ms, tau_nom={self.sim.tau_nom} Nm, "
            f"in-plane gravity={self.sim.cell.gravity_in_plane:.3f} m/s^2"
            + (f", stops at {p['max_sim_time']:.3f} s sim time" if self.max_sim_time_ns else "")
        )

    def _create_interfaces(self) -> None:
        """/clock, ground truth, joint states, diagnostics; effort commands (with their
        liveliness), set_state per puck and /sim/reset."""
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        stream = stream_qos()
        self.pub_clock = self.create_publisher(Clock, "/clock", stream)
        self.pub_gt = {n: self.create_publisher(Odometry, f"/sim/{n}/ground_truth", stream) for n in self.pucks}
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", reliable)
        self.pub_js = {}
        self.cmd_topic = {}
        for r in self.robots:
            self.pub_js[r] = self.create_publisher(JointState, f"/{r}/joint_states", stream)
            self.cmd_topic[r] = f"/{r}/effort_command"
            events = SubscriptionEventCallbacks(liveliness=lambda info, r=r: self._on_liveliness(r, info))
            self.create_subscription(
                JointState,
                self.cmd_topic[r],
                lambda msg, r=r: self._on_effort(r, msg),
                command_qos(),
                event_callbacks=events,
            )
        for n in self.pucks:
            self.create_subscription(
                Odometry, f"/sim/{n}/set_state", lambda msg, n=n: self._on_set_state(n, msg), reliable
            )
        self.create_service(Trigger, "/sim/reset", self._on_reset)
        # every sample of a contact (~15 per hit) for the contact model: reliable, deep
        deep = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_wrench = {
            r: self.create_publisher(WrenchStamped, f"/sim/{r}/paddle_wrench", deep) for r in self.robots
        }

    # --- parameters ----------------------------------------------------------------------
    def _declare_parameters(self) -> dict:
        values = SIM_PARAMETERS.declare(self)
        try:
            values["pucks"] = validate_pucks(values["pucks"])
        except ValueError as err:
            raise ValueError(f"parameter {err}") from None
        return values

    def _refuse_a_second_sim(self, wait: float) -> None:
        """One sim per domain (DESIGN.md §7): another /clock publisher or another node of this
        name on the graph, seen within ``wait`` wall s (DDS discovery takes a few hundred ms),
        is a ValueError: a FATAL line and exit 2 (node_runtime), before this sim publishes."""
        deadline = time.monotonic() + wait
        name, ns = self.get_name(), self.get_namespace()
        while True:
            clocks = self.count_publishers("/clock")
            same = sum(1 for n, s in self.get_node_names_and_namespaces() if (n, s) == (name, ns))
            if clocks or same > 1:
                raise ValueError(
                    f"another simulator is on ROS domain {self.context.get_domain_id()}: {clocks} /clock publisher(s), "
                    f"{same} node(s) named {self.get_fully_qualified_name()}; one sim per domain: stop it or use "
                    "another ROS_DOMAIN_ID"
                )
            if time.monotonic() >= deadline:
                return
            time.sleep(0.05)

    # --- inputs --------------------------------------------------------------------------
    @quiet_at_shutdown
    def _on_effort(self, robot: str, msg: JointState) -> None:
        topic = self.cmd_topic[robot]
        try:
            tau = self.sim.parse_effort(robot, msg.name, msg.effort)
            stamp = stamp_ns(msg.header.stamp)
            now = self.sim.time_ns
            if self.sync_mode == "lockstep":
                if stamp == self.last_cmd_ns[robot] and stamp < now:
                    return  # its answer to a state sent again, already applied
                if stamp < now and robot not in self.active:
                    self._join(robot)  # its answer to a step the sim did not wait for
                    return
                if stamp < now:
                    raise CommandError(
                        "header.stamp", f"stale: answers t={stamp / 1e9:.3f} s, sim is at {now / 1e9:.3f} s"
                    )
                if stamp > now:
                    raise CommandError(
                        "header.stamp", f"in the future: t={stamp / 1e9:.3f} s, sim is at {now / 1e9:.3f} s"
                    )
            else:
                if stamp < self.last_cmd_ns[robot]:
                    raise CommandError("header.stamp", "time reversal: older than the previous command")
                if now - stamp > self.command_max_age_ns:
                    raise CommandError("header.stamp", f"stale by {(now - stamp) / 1e6:.1f} ms")
                if stamp > now:
                    raise CommandError("header.stamp", f"in the future by {(stamp - now) / 1e6:.1f} ms")
        except CommandError as err:
            self.sim.reject(topic, err)
            self._warn(f"{topic}:{err.field}", f"rejected {topic}: {err}")
            return
        clipped = self.sim.apply_effort(robot, tau)
        if clipped:
            names = ", ".join(f"{robot}_joint_{i + 1} {tau[i]:+.2f}" for i in clipped)
            self._warn(
                f"{topic}:clip",
                f"clipped to +/-{self.sim.tau_nom} Nm: {names} (clips so far: {sum(self.sim.counters.clips.values())})",
            )
        self.ages.accepted(robot, stamp, now, time.perf_counter())
        self.last_cmd_ns[robot] = stamp
        self.answered[robot] = True
        if robot not in self.active:
            self._join(robot)

    @quiet_at_shutdown
    def _on_set_state(self, puck: str, msg: Odometry) -> None:
        topic = f"/sim/{puck}/set_state"
        try:
            if msg.header.frame_id not in ("", "table"):
                raise CommandError("header.frame_id", f"{msg.header.frame_id!r}, expected 'table'")
            o = msg.pose.pose.orientation
            if not all(math.isfinite(v) for v in (o.x, o.y, o.z, o.w)):
                raise CommandError("pose.orientation", "contains NaN or inf")
            yaw = math.atan2(2 * (o.w * o.z + o.x * o.y), 1 - 2 * (o.y * o.y + o.z * o.z))
            p, v, w = msg.pose.pose.position, msg.twist.twist.linear, msg.twist.twist.angular
            self.sim.set_puck_state(PuckState(p.x, p.y, yaw, v.x, v.y, w.z), puck)
        except CommandError as err:
            self.sim.reject(topic, err)
            self._warn(f"{topic}:{err.field}", f"rejected {topic}: {err}")
            return
        self.get_logger().info(
            f"{puck} set to ({p.x:.3f}, {p.y:.3f}) m, v=({v.x:.2f}, {v.y:.2f}) m/s, "
            f"w={w.z:.1f} rad/s at t={self.sim.time_ns / 1e9:.3f} s"
        )

    @quiet_at_shutdown
    def _on_reset(self, request, response):
        self.sim.reset()  # (not the answers of this step: the loop clears them per step)
        response.success = True
        response.message = f"cell reset at t={self.sim.time_ns / 1e9:.3f} s (reset #{self.sim.counters.resets})"
        self.get_logger().info(response.message)
        return response

    # --- outputs -------------------------------------------------------------------------
    def publish_state(self) -> None:
        ns = self.sim.time_ns
        # Joint states first: the controllers' answers are on the lockstep critical path,
        # and a controller with use_sim_time would otherwise handle /clock before them.
        for r in self.robots:
            q, v = self.sim.arm_state(r)
            m = self._js_msgs[r]
            _set_stamp(m.header.stamp, ns)
            m.position, m.velocity, m.effort = q.tolist(), v.tolist(), self.sim.torque[r].tolist()
            self.pub_js[r].publish(m)
        self.ages.published(ns, time.perf_counter())
        if ns % self.clock_period_ns == 0:
            _set_stamp(self._clock_msg.clock, ns)
            self.pub_clock.publish(self._clock_msg)
        for n in self.pucks:
            s = self.sim.puck_state(n)
            g = self._gt_msgs[n]
            _set_stamp(g.header.stamp, ns)
            g.pose.pose.position.x, g.pose.pose.position.y = s.x, s.y
            g.pose.pose.orientation.z, g.pose.pose.orientation.w = math.sin(s.yaw / 2), math.cos(s.yaw / 2)
            g.twist.twist.linear.x, g.twist.twist.linear.y, g.twist.twist.angular.z = s.vx, s.vy, s.wz
            self.pub_gt[n].publish(g)

    def _publish_paddle_wrenches(self, step_ns: int) -> None:
        """The pucks' push on each paddle during the step that began at ``step_ns``, in the
        robot's base frame (``<robot>_base``), the torque about the paddle centre."""
        now = self.paddle_contacts.wrenches(self.sim.data) if self.sim.data.ncon else {}
        for r in self.robots:
            w = now.get(r)
            if w is None and r not in self._touching:
                continue
            msg = WrenchStamped()
            msg.header.frame_id = f"{r}_base"
            _set_stamp(msg.header.stamp, step_ns)
            if w is not None:
                msg.wrench.force.x, msg.wrench.force.y = float(w.force[0]), float(w.force[1])
                msg.wrench.torque.z = float(w.torque)
            self.pub_wrench[r].publish(msg)
        self._touching = set(now)

    def diagnostics(self) -> DiagnosticArray:
        c = self.sim.counters
        values = {
            "sim_time": f"{self.sim.time_ns / 1e9:.3f}",
            "steps": str(c.steps),
            "sync_mode": self.sync_mode,
            "resets": str(c.resets),
            "instabilities": str(c.instabilities),
            "overruns": str(self.overruns),
            "active_controllers": ",".join(sorted(self.active)),
        }
        values.update({f"missed/{r}": str(c.missed[r]) for r in self.robots})
        values.update({f"slow_waits/{r}": str(self.slow_waits[r]) for r in self.robots})
        values.update({f"command_timeouts/{r}": str(self.command_timeouts[r]) for r in self.robots})
        for r in self.robots:
            values.update(self.ages.values(r))
        values["realtime"] = self.realtime.describe()
        values.update({f"clips/{j}": str(c.clips[j]) for r in self.robots for j in joint_names(r)})
        values.update({f"rejected/{k}": str(n) for k, n in sorted(c.rejected.items())})
        trouble = c.instabilities or any(c.missed.values()) or any(c.clips.values()) or c.rejected
        st = DiagnosticStatus(
            level=DiagnosticStatus.WARN if trouble else DiagnosticStatus.OK,
            name="air_table_sim",
            hardware_id="volley_cell",
            message="counters since start" + (" (misses/clips/rejections present)" if trouble else ""),
            values=[KeyValue(key=k, value=v) for k, v in values.items()],
        )
        arr = DiagnosticArray(status=[st])
        _set_stamp(arr.header.stamp, self.sim.time_ns)
        return arr

    def final_diagnostics(self) -> None:
        """At the end of a run that ended by itself (``max_sim_time``; after Ctrl-C the
        context is gone and this is not called): the last report, then wait until every
        subscriber has acknowledged what was published. A reliable sample that a reader has
        not yet received is lost when the writer's process exits: a recorder that was busy
        subscribing to the controllers' topics as the sim stopped got 854 of its 1000 steps
        (a clean-clone run of tests/test_bags.py). At most ``FINAL_ACK_TIMEOUT`` in all."""
        self.pub_diag.publish(self.diagnostics())
        deadline = time.monotonic() + FINAL_ACK_TIMEOUT
        pubs = [self.pub_clock, *self.pub_gt.values(), *self.pub_js.values(), self.pub_diag]
        unacked = []
        for pub in pubs:
            left = deadline - time.monotonic()
            if left <= 0 or not pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
                unacked.append(pub.topic_name)
        if unacked:
            self.get_logger().warning(
                f"not every subscriber acknowledged the last samples of {unacked} within "
                f"{FINAL_ACK_TIMEOUT:.0f} s: a slow one may miss the end of the run"
            )

    def summary(self) -> str:
        c = self.sim.counters
        t = self.sim.time_ns / 1e9
        wall = time.monotonic() - self.wall_start if self.wall_start else 0.0
        clips = {k: v for k, v in c.clips.items() if v}
        per_step = {k: f"{1e6 * v / max(c.steps, 1):.0f}" for k, v in self.timing.items()}
        cycle = "; ".join(f"{r}: {self.ages.describe(r)}" for r in self.robots)
        return (
            f"summary: {c.steps} steps, {t:.3f} s sim time in {wall:.2f} s wall "
            f"(RTF {t / wall if wall > 0 else float('nan'):.2f}), sync_mode={self.sync_mode}, "
            f"active controllers={sorted(self.active) or 'none'}, "
            f"missed commands={dict((r, c.missed[r]) for r in self.robots)}, "
            f"torque clips={clips or 0}, rejected={dict(c.rejected) or 0}, "
            f"resets={c.resets}, instabilities={c.instabilities}, overruns={self.overruns}, "
            f"us/step physics={per_step['physics']} publish={per_step['publish']} "
            f"wait+callbacks={per_step['wait']}, slow controller waits={self.slow_waits}, "
            f"command timeouts={self.command_timeouts}, "
            f"scheduling: {self.realtime.describe()}, command cycle: {cycle}"
        )

    # --- the loop ------------------------------------------------------------------------
    def _on_liveliness(self, robot: str, info) -> None:
        """The effort writer's liveliness (command_qos: a lease the controller's process renews
        while it runs, so a killed or frozen controller is noticed without waiting for DDS
        to drop its participant)."""
        self.alive[robot] = info.alive_count > 0

    def _controller_present(self, robot: str) -> bool:
        """Publishes effort commands, alive, AND already hears our joint states (waiting on a
        controller whose subscription is not matched yet would wait for nothing)."""
        return (
            self.alive[robot]
            and self.count_publishers(self.cmd_topic[robot]) > 0
            and self.pub_js[robot].get_subscription_count() > 0
        )

    def _refresh_active(self) -> None:
        """Controllers are active while present (graph checked every 0.1 s of wall time)."""
        now = time.monotonic()
        if now < self._next_graph_check:
            return
        self._next_graph_check = now + 0.1
        for r in self.robots:
            if self._controller_present(r):
                if r not in self.active:
                    self._join(r)
                    # this step's state may have gone out before its reader matched: it is
                    # waited for from the next step on
                    self.answered[r] = True
            elif r in self.active:
                self._drop_controller(r)

    def _join(self, robot: str) -> None:
        """A controller (back) on the graph, seen by the graph check or by an answer before
        it: lockstep waits for it (from the next step on, when it joins during a step)."""
        self.active.add(robot)
        self.joined_ns[robot] = self.sim.time_ns
        self.get_logger().info(f"controller for {robot} present: lockstep waits for it")

    def _drop_controller(self, robot: str, why: str = "") -> None:
        """A controller gone: step without it, its arm held by the brake (sim_core) until a
        command comes again."""
        self.active.discard(robot)
        self.sim.engage_brake(robot)
        why = why or (
            "liveliness lost"
            if not self.alive[robot]
            else f"no writer on {self.cmd_topic[robot]} / reader of its joint states"
        )
        self.get_logger().warning(
            f"controller for {robot} gone ({why}) at t={self.sim.time_ns / 1e9:.3f} s: "
            "stepping without it, its arm held by the brake; waited for again once it is back"
        )

    def _await_controllers(self, executor) -> None:
        deadline = time.monotonic() + self.wait_for_controllers
        while rclpy.ok(context=self.context) and time.monotonic() < deadline:
            self._next_graph_check = 0.0
            self._refresh_active()
            if self.active == set(self.robots):
                return
            spin_once(executor, self.context, 0.05)
        missing = sorted(set(self.robots) - self.active)
        self.get_logger().warning(
            f"no controller for {missing} after {self.wait_for_controllers:.1f} s: "
            "starting without them (their arms get zero torque)"
        )

    def run(self, executor) -> None:
        """The sim's loop; Ctrl-C shuts the context down (node_runtime), after which a
        publish in flight fails: that ends the loop quietly, not with a traceback."""
        try:
            self._run(executor)
        except Exception:
            if rclpy.ok(context=self.context):
                raise

    def _run(self, executor) -> None:
        if self.wait_for_controllers > 0:
            self._await_controllers(executor)
        dt_wall = self.sim.dt / self.real_time_factor
        t0 = self.wall_start = time.monotonic()
        clock, timing = time.perf_counter, self.timing
        while rclpy.ok(context=self.context):
            if self.max_sim_time_ns and self.sim.time_ns >= self.max_sim_time_ns:
                break
            step_k = self.sim.time_ns
            ta = clock()
            for r in self.robots:
                self.answered[r] = False  # (answers are taken in the wait below)
            self.publish_state()
            # Every diagnostics_period of sim time, and at least twice a wall second so
            # that a held sim (missing controller) still reports its misses.
            if self.sim.step_index % self.diag_period_steps == 0 or time.monotonic() > self._next_diag_wall:
                self.pub_diag.publish(self.diagnostics())
                self._next_diag_wall = time.monotonic() + 0.5
            self._refresh_active()
            tb = clock()
            if self.sync_mode == "lockstep":
                self._wait_lockstep(executor)
            else:
                t0 = self._wait_realtime(executor, t0, dt_wall, step_k)
            self._record_cycle(step_k)
            tc = clock()
            problem = self.sim.step()
            self._publish_paddle_wrenches(step_k)
            timing["publish"] += tb - ta
            timing["wait"] += tc - tb
            timing["physics"] += clock() - tc
            if problem:
                self.get_logger().error(
                    f"{problem} at t={self.sim.time_ns / 1e9:.3f} s: cell reset, "
                    f"simulation goes on (instabilities: {self.sim.counters.instabilities})"
                )

    def _wait_lockstep(self, executor) -> None:
        if not self.active:
            # Nobody to wait for: one non-blocking pass for set_state / reset / graph events.
            # (With controllers the blocking spins below serve those too; a spin_once(0)
            # costs ~90 µs, a tenth of a step, so it is not done unconditionally.)
            spin_once(executor, self.context, 0.0)
            return
        started = time.monotonic()
        deadline = started + self.lockstep_timeout
        while True:
            waiting = [r for r in self.active if not self.answered[r]]
            if not waiting:
                return
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                self._lockstep_timeout(waiting, time.monotonic() - started)
                deadline = time.monotonic() + self.lockstep_timeout
                continue
            spin_once(executor, self.context, remaining)
            if not rclpy.ok(context=self.context):
                return

    def _lockstep_timeout(self, waiting: list[str], waited: float) -> None:
        """No answer within lockstep_timeout: a controller that is gone is dropped (a miss);
        one still there is slow, and the sim goes on waiting, sending the state again (module
        docstring; the controller answers a repeat)."""
        t = self.sim.time_ns / 1e9
        for r in waiting:
            unanswered = self.last_cmd_ns[r] < self.joined_ns[r]
            if unanswered and waited > JOIN_TIMEOUT:
                # never answered since it joined: the graph may still count a dead one's
                # reader (its participant's lease); not live yet, it joins by its first answer
                self._drop_controller(r, f"no answer in {waited:.1f} s since it joined")
                self.sim.count_miss(r)
            elif self._controller_present(r):
                # The state again: a live controller answers a repeat with the same command
                # (applied once); one that replaced a killed one within its liveliness lease
                # (a respawn) never saw the first send, and synchronises on this one.
                self.slow_waits[r] += 1
                self.pub_js[r].publish(self._js_msgs[r])
                self._warn(
                    f"slow:{r}",
                    f"lockstep: waiting {waited:.2f} s for the controller of {r} at t={t:.3f} s "
                    f"(still there; slow waits so far: {self.slow_waits[r]})",
                )
            else:
                self._drop_controller(r)
                self.sim.count_miss(r)
        if time.monotonic() > self._next_diag_wall:  # a held sim still reports
            self.pub_diag.publish(self.diagnostics())
            self._next_diag_wall = time.monotonic() + 0.5

    def _wait_realtime(self, executor, t0: float, dt_wall: float, step_ns: int) -> float:
        target = t0 + (self.sim.step_index + 1) * dt_wall
        while True:
            remaining = target - time.monotonic()
            if remaining <= 0:
                break
            spin_once(executor, self.context, remaining)
            if not rclpy.ok(context=self.context):
                return t0
        spin_once(executor, self.context, 0.0)
        late = time.monotonic() - target
        if late > dt_wall:
            self.overruns += 1
            if late > 0.05:  # far behind: re-anchor instead of bursting to catch up
                self._warn(
                    "overrun",
                    f"{late * 1e3:.0f} ms behind the wall clock: re-anchoring (overruns so far: {self.overruns})",
                )
                t0 += late
        return t0

    def _record_cycle(self, step_ns: int) -> None:
        """The age of the command each active controller's arm gets at this step; in realtime
        an answer that missed its tick is a miss (in lockstep only a dropped controller is).
        A command older than ``command_timeout`` is not held: the brake takes the arm."""
        for r in self.active:
            age = self.ages.applied(r, step_ns, self.last_cmd_ns[r])
            if age != 0 and self.sync_mode == "realtime":
                self.sim.count_miss(r)
            last = self.last_cmd_ns[r]
            if last >= 0 and step_ns - last > self.command_timeout_ns and r not in self.sim.braked:
                self._command_timed_out(r, step_ns - last)

    def _command_timed_out(self, robot: str, age_ns: int) -> None:
        self.sim.engage_brake(robot)
        self.command_timeouts[robot] += 1
        self.get_logger().warning(
            f"command timeout for {robot} at t={self.sim.time_ns / 1e9:.3f} s: its newest command is "
            f"{age_ns / 1e6:.0f} ms old (command_timeout {self.command_timeout_ns / 1e6:g} ms); the brake holds "
            f"the arm until a fresh command (timeouts so far: {self.command_timeouts[robot]})"
        )


def main(args=None) -> int:
    return run_node(AirTableSimNode, "air_table_sim", args)


if __name__ == "__main__":
    raise SystemExit(main())

"""deformation_planner: Algorithm 1 of the paper online, one node per robot (issue #6).

Run one per robot in its namespace: ``--ros-args -r __ns:=/left``. Topics (relative):
  in   hit_request       trajectory_msgs/MultiDOFJointTrajectory  (volley_common.hit_request)
  in   <puck>/hit_request  the same for every other puck of the ``pucks`` parameter (juggling:
                         puck2/hit_request from /<robot>/puck2/hit_strategy)
  in   trajectory_status diagnostic_msgs/DiagnosticArray  the controller's answer to each trajectory:
                         a refused plan gives way to the one the arm still follows, and a
                         request waits for the answer to the active plan (online_planner,
                         *Waiting for that answer*)
  in   tracking_error    sensor_msgs/JointState  the controller's e, ė (1 kHz): a plan is certified
                         from the newest one (online_planner, *Inherited tracking error*); its
                         stamp is also the planner's sub-step sim time. Not spun: a keep-last-1
                         subscription on a helper node no executor spins (``<name>_error_poll``)
                         is read on demand, so the 1 kHz stream costs no Python callback
  out  joint_trajectory  trajectory_msgs/JointTrajectory  q, q̇, q̈ points; stamp = start (sim time);
                         published first, as CDR bytes written from the plan's arrays
                         (volley_planner.trajectory_cdr; ``VOLLEY_TRAJECTORY_MESSAGE=objects``:
                         rclpy message objects instead, the same message, for comparison)
  out  feasibility       diagnostic_msgs/DiagnosticArray  one status per plan: verdict, motion,
                         bound margins, compute time, certified torque bounds (see below)
  out  /diagnostics      counters: requests, plans by verdict, rejected input by field, and
                         trajectory_subscribers: the readers the joint_trajectory writer has
                         matched (the controller's among them before a plan can reach it)

Sim time: the newer of /clock (use_sim_time, cell_common.yaml; the sim sends it every
``clock_period``, 10 ms by default) and the stamp of the controller's newest tracking_error
(the state of the sim step it answered), read on demand, so "now" and the compute budget
stay within a step of the sim's time however slowly /clock comes. The planning itself
(start time, start state, re-deformation, stops, thresholds) is volley_planner.online.online_planner;
this node only translates messages and parameters.

/<robot>/feasibility: header.stamp = sim time of the verdict; one DiagnosticStatus, name
"<robot>/deformation_planner", hardware_id "<robot>", level OK (execute) or WARN (stop),
message = PlanningResult.summary(); values "plan_id", "verdict" (execute|stop), "motion_id",
"return_scale" (execute: the return's duration / the motion's own, parameter
return_duration_scales; empty on stop), "bound_method", "compute_time_ms" (wall ms from
receipt of the request to the verdict), "t_request", "t_start", "t_hit", "t_final" (sim s),
"min_margin" (JSON list of 3, Nm; nulls on stop), "reasons" (JSON list of strings, empty on
execute), "stop_kind" (why it stopped: infeasible | compute_budget | stale | late |
no_controller; empty on execute), "initial_error" (JSON {"e": 3, "ed": 3}: the |e|, |ė|
bounds at t_start the plan was certified from, or null: zero assumed), "bounds" (execute
only: JSON {"t": K+1 interval edges in sim s, "lo": K×3, "hi": K×3}, the certified
commanded-torque enclosure per interval).
"""

from __future__ import annotations

import math
import os
import time
from collections import Counter

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint, MultiDOFJointTrajectory

from volley_description import ROBOTS, joint_names, validate_pucks
from volley_common.stamps import FutureStamps
from volley_common import float_json
from volley_common.feasibility import StopKind
from volley_common.hit_request import HitRequestError, from_msg
from volley_common.node_runtime import (
    ThrottledWarnings,
    cdr_stamp_ns,
    quiet_at_shutdown,
    run_node,
    stamp_ns,
    take_newest,
    unspun_helper_node,
)
from volley_common.trajectory_status import TrajectoryStatusError, parse_status, status_qos

from volley_planner import trajectory_cdr
from volley_planner.algorithm1.algorithm1 import EXECUTE
from volley_planner.online.config import PLANNER_PARAMETERS
from volley_planner.online.decision import HELD, IGNORED, QUEUED, Decision, TrackingError, TrajectoryArrays
from volley_common import kernels
from volley_planner.algorithm1.warm_up import compilations, warm_up_kernels
from volley_planner.online.build import planner_from_parameters, startup_summary


def _set_stamp(stamp, ns: int) -> None:
    stamp.sec, stamp.nanosec = divmod(int(ns), 1_000_000_000)


#: how a plan's trajectory becomes what is published: ``cdr`` (default), its serialized bytes
#: written from the arrays (volley_planner.trajectory_cdr), or ``objects``, rclpy's message
#: objects (:func:`trajectory_message`, one per point; bench/planner_latency.py compares them)
TRAJECTORY_ENCODING_ENV = "VOLLEY_TRAJECTORY_MESSAGE"
TRAJECTORY_ENCODINGS = ("cdr", "objects")


def trajectory_encoder(names: list[str], encoding: str | None = None):
    """``arrays -> what pub_traj publishes`` for ``encoding`` (default: the environment's
    ``VOLLEY_TRAJECTORY_MESSAGE``, else ``cdr``): bytes or a JointTrajectory, the same message."""
    encoding = encoding or os.environ.get(TRAJECTORY_ENCODING_ENV) or "cdr"
    if encoding not in TRAJECTORY_ENCODINGS:
        raise ValueError(f"{TRAJECTORY_ENCODING_ENV} must be one of {TRAJECTORY_ENCODINGS}, got {encoding!r}")
    names = list(names)
    if encoding == "objects":
        return lambda arrays: trajectory_message(arrays, names)
    return lambda arrays: trajectory_cdr.encode(arrays, names)


def trajectory_message(arrays: TrajectoryArrays, names: list[str]) -> JointTrajectory:
    """The JointTrajectory of ``arrays`` as rclpy objects (one per point: ~10x the time of
    ``trajectory_cdr.encode``, which the node publishes; kept as its reference)."""
    msg = JointTrajectory()
    _set_stamp(msg.header.stamp, arrays.start_ns)
    msg.joint_names = list(names)
    pts = []
    for tfs, q, qd, qdd in zip(
        arrays.times_from_start_ns.tolist(),
        arrays.positions.tolist(),
        arrays.velocities.tolist(),
        arrays.accelerations.tolist(),
    ):
        p = JointTrajectoryPoint()
        p.positions, p.velocities, p.accelerations = q, qd, qdd
        p.time_from_start.sec, p.time_from_start.nanosec = divmod(tfs, 1_000_000_000)
        pts.append(p)
    msg.points = pts
    return msg


def feasibility_message(d: Decision, robot: str, stamp_ns: int) -> DiagnosticArray:
    st = DiagnosticStatus(
        level=DiagnosticStatus.OK if d.verdict == EXECUTE else DiagnosticStatus.WARN,
        name=f"{robot}/deformation_planner",
        hardware_id=robot,
        message=d.message,
        values=[KeyValue(key=k, value=v) for k, v in d.feasibility_values()],
    )
    arr = DiagnosticArray(status=[st])
    _set_stamp(arr.header.stamp, stamp_ns)
    return arr


def tracking_error_from_msg(msg: JointState, joints: list[str]) -> TrackingError:
    """The controller's ``tracking_error`` (position = e, velocity = ė by joint name) in
    ``joints`` order; ValueError naming the field for anything else."""
    names = list(msg.name)
    missing = [j for j in joints if j not in names]
    if missing:
        raise ValueError(f"name: {missing} missing (got {names})")
    if len(msg.position) != len(names) or len(msg.velocity) != len(names):
        raise ValueError(f"position/velocity: {len(msg.position)}/{len(msg.velocity)} values for {len(names)} names")
    e = [float(msg.position[names.index(j)]) for j in joints]
    ed = [float(msg.velocity[names.index(j)]) for j in joints]
    if not all(math.isfinite(v) for v in e + ed):
        raise ValueError("position/velocity: contains NaN or inf")
    return TrackingError(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, e, ed)


class DeformationPlannerNode(Node):
    def __init__(self, **node_options):
        super().__init__("deformation_planner", **node_options)  # node_options: cli_args etc. (container, volley docs)
        p = PLANNER_PARAMETERS.declare(self)
        robot = p["robot"] or self.get_namespace().strip("/")
        if robot not in ROBOTS:
            raise ValueError(f"robot must be one of {ROBOTS} (parameter 'robot' or the node namespace), got {robot!r}")
        if any(v > 0 for v in p["disturbance_torque"]) and p["bound_method"] != "analytic":
            self.get_logger().warning(
                f"disturbance_torque {list(p['disturbance_torque'])} Nm with {p['bound_method']} bounds: these "
                "enclose M^-1 by its largest eigenvalue (mixed) or row sums (inf_norm) and certified no plan at "
                "0.01 Nm in bench/disturbance_methods.py; bound_method:=analytic certified all of them"
            )
        self.robot = robot
        self.joint_names = joint_names(robot)
        self._encode_trajectory = trajectory_encoder(self.joint_names)
        float_json.warm_up()  # the feasibility bounds' compiled JSON writer, before the first plan
        if p["kernels"] == "numpy" or not kernels.compiled():
            kernels.select("numpy")  # either this parameter or VOLLEY_KERNELS asked for the reference
        self._warm_up_kernels()
        t0 = time.perf_counter()
        self.online = planner_from_parameters(p, robot)
        t_init = time.perf_counter() - t0
        self.config = self.online.config
        self.rejected: Counter = Counter()
        self._warn = ThrottledWarnings(self.get_logger(), p["warn_throttle"])
        self.future = FutureStamps(self, p["max_future"])
        self._create_interfaces(p)
        if not self.get_parameter("use_sim_time").value:
            self.get_logger().warning("use_sim_time is false: hit requests are stamped in sim time")
        self.get_logger().info(
            f"deformation planner for {robot}: {startup_summary(self.online)} ({t_init:.2f} s); "
            f"waiting for {self.resolve_topic_name('hit_request')}"
        )

    def _warm_up_kernels(self) -> None:
        """Compile or load the certificate's kernels now, before the node says it is ready:
        the first hit request of a run is then as fast as the hundredth."""
        if not kernels.compiled():
            self.get_logger().info("kernels: numpy (the reference implementation)")
            return
        t0 = time.perf_counter()
        n = warm_up_kernels()
        self.get_logger().info(
            f"kernels: compiled, {n} warmed up and {compilations()} signatures ready in "
            f"{time.perf_counter() - t0:.2f} s"
        )

    def _create_interfaces(self, p: dict) -> None:
        """Publishers, subscriptions and the diagnostics timer (module docstring: topics)."""
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        deep = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_traj = self.create_publisher(JointTrajectory, "joint_trajectory", qos)
        self.pub_feas = self.create_publisher(DiagnosticArray, "feasibility", deep)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", qos)
        # one request topic per puck: hit_request for the first, <puck>/hit_request for the
        # others (juggling), so the planner knows which puck a request is for
        validate_pucks(p["pucks"])
        self.pucks = list(p["pucks"])
        for i, puck in enumerate(self.pucks):
            topic = "hit_request" if i == 0 else f"{puck}/hit_request"
            self.create_subscription(
                MultiDOFJointTrajectory, topic, lambda m, puck=puck: self._on_request(m, puck), qos
            )
        # also read on demand before each plan (_take_waiting_answers)
        self._status_sub = self.create_subscription(
            DiagnosticArray, "trajectory_status", self._on_trajectory_status, status_qos()
        )
        # The latest /clock, also while a plan is being computed (the executor is busy then):
        # commit() peeks at this keep-last-1 queue (see _latest_sim_ns).
        self._clock_ns = 0
        self._clock_peek = self.create_subscription(
            ClockMsg, "/clock", self._on_clock_tick, QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
        )
        # The controller's tracking error, read on demand: the initial error of a plan (when
        # initial_error_from_tracking) and, by its stamp, sim time between /clock messages.
        self._use_tracking_error = p["initial_error_from_tracking"]
        self._error_poll_node = unspun_helper_node(self, "error_poll")
        best_effort = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        self._error_poll = self._error_poll_node.create_subscription(
            JointState, "tracking_error", lambda _: None, best_effort, raw=True
        )
        self._error_raw: bytes | None = None  # newest tracking_error, not yet decoded
        self._error_stamp_ns = 0
        self._tracking_error: TrackingError | None = None
        # wall clock: the counters are reported also when sim time stands still
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(p["diagnostics_period"], self._on_diagnostics_timer, clock=steady)

    def _sim_now_ns(self) -> int:
        return max(self.get_clock().now().nanoseconds, self._clock_ns, self._error_stamp_ns)

    def _poll_tracking_error(self) -> None:
        """Take the newest tracking_error off its queue: its stamp is sim time at once, its
        content is decoded only when a plan needs it (:meth:`_latest_tracking_error`)."""
        taken = take_newest(self._error_poll, JointState, raw=True)
        if taken is None:
            return
        try:
            self._error_stamp_ns = max(self._error_stamp_ns, cdr_stamp_ns(taken))
        except ValueError as err:
            self.rejected["tracking_error"] += 1
            self._warn("bad:tracking_error", f"rejected tracking_error: header.stamp: {err}")
            return
        self._error_raw = taken

    def _on_clock(self, msg: ClockMsg) -> None:
        self._clock_ns = max(self._clock_ns, stamp_ns(msg.clock))

    @quiet_at_shutdown
    def _on_clock_tick(self, msg: ClockMsg) -> None:
        """/clock from the executor: also plans a held request or a queued next hit once due."""
        self._on_clock(msg)
        self._plan_due()

    def _plan_due(self) -> None:
        """Plans the held or queued request once it is due (OnlinePlanner.handle_due)."""
        if self.online.pending is not None or self.online.held is not None:
            now = self._latest_sim_ns() * 1e-9
            self._take_waiting_answers()
            self._report(self.online.handle_due(now, **self._handle_arguments(time.perf_counter())))

    def _latest_sim_ns(self) -> int:
        """The latest sim time seen, including a /clock that arrived while this callback ran:
        taken from the subscription's queue directly (the executor finds it empty later)."""
        taken = take_newest(self._clock_peek, ClockMsg, raw=False)
        if taken is not None:
            self._on_clock(taken)
        self._poll_tracking_error()
        return self._sim_now_ns()

    # --- input -----------------------------------------------------------------------------
    @quiet_at_shutdown
    def _on_request(self, msg: MultiDOFJointTrajectory, puck: str = "puck") -> None:
        wall = time.perf_counter()
        # the newest /clock, not the executor's: on a loaded machine this callback may run
        # well after the request came, and t_start = now + compute_budget must lie ahead
        now_ns = self._latest_sim_ns()
        try:
            req = from_msg(msg, self.robot, puck)
            if (why := self.future.check(stamp_ns(msg.header.stamp))) is not None:
                raise HitRequestError("header.stamp", why)
        except HitRequestError as err:
            self.rejected[err.field] += 1
            self._warn(f"bad:{err.field}", f"rejected hit_request: {err}")
            self._publish_diagnostics()
            return
        if now_ns == 0:
            self.rejected["clock"] += 1
            self._warn("clock", "rejected hit_request: no sim time yet (/clock)")
            return
        self._plan(req, wall, now_ns)

    def _latest_tracking_error(self) -> TrackingError | None:
        """The newest tracking_error (kept until a newer one comes); bad ones are rejected and
        counted (DESIGN.md §7) and the plan then assumes what it had before."""
        if not self._use_tracking_error:
            return None
        self._poll_tracking_error()
        taken, self._error_raw = self._error_raw, None
        if taken is not None:
            try:
                self._tracking_error = tracking_error_from_msg(deserialize_message(taken, JointState), self.joint_names)
            except Exception as err:  # noqa: BLE001 - bytes (rclpy raises several types) or content
                self.rejected["tracking_error"] += 1
                self._warn("bad:tracking_error", f"rejected tracking_error: {err}")
        return self._tracking_error

    def _handle_arguments(self, wall: float) -> dict:
        """What :meth:`OnlinePlanner.handle` reads from the node: clocks, the tracking error,
        whether the controller listens, and how a trajectory becomes a message."""
        return dict(
            wall_received=wall,
            sim_clock=lambda: self._latest_sim_ns() * 1e-9,
            tracking_error=self._latest_tracking_error(),
            controller_listening=lambda: self.pub_traj.get_subscription_count() > 0,
            encode=self._encode_trajectory,
        )

    def _plan(self, req, wall: float, now_ns: int) -> None:
        self._take_waiting_answers()
        self._report(self.online.handle(req, now_ns * 1e-9, **self._handle_arguments(wall)))

    def _report(self, d: Decision | None) -> None:
        """Publishes the decision's trajectory (execute) and feasibility record, and logs it."""
        if d is None or d.verdict == IGNORED:
            return
        if d.verdict == QUEUED:
            # held: rare (the answer normally comes 1-2 ms of sim time after the plan)
            (self.get_logger().info if d.kind == HELD else self.get_logger().debug)(
                f"hit request for t={d.request.t_hit:.3f} s {d.reasons[0]}"
            )
            return
        if d.verdict == EXECUTE:
            self.pub_traj.publish(d.encoded)  # first: nothing else between the plan and the arm
        self.pub_feas.publish(feasibility_message(d, self.robot, self._latest_sim_ns()))
        if d.verdict == EXECUTE:
            self.get_logger().info(
                f"plan {d.plan_id}: {d.message}; {d.trajectory.times_from_start_ns.size} points from "
                f"t={d.t_start:.3f} s, hit t={d.request.t_hit:.3f} s, end t={d.t_final:.3f} s"
            )
        else:
            if d.kind == StopKind.STALE:
                self.rejected["points[0].time_from_start (stale)"] += 1
            self._warn(f"stop:{d.kind}", f"plan {d.plan_id} stopped ({d.kind}): {d.reasons[0]}")

    @quiet_at_shutdown
    def _on_trajectory_status(self, msg: DiagnosticArray) -> None:
        """The controller's answer to a published trajectory (online_planner, *The controller's
        answer*): a refused plan is no longer the one the next request is deformed from."""
        self._take_answer(msg)
        self._plan_due()  # a request held for this answer

    def _take_waiting_answers(self) -> None:
        """Answers already in the subscription's queue, before a request is planned: the
        executor runs callbacks in arrival order, so an answer that came while the plan before
        was computing would otherwise wait behind the request -- which would then be held for
        it (one juggling run: 4 holds, one of them for an answer already waiting)."""
        for _ in range(100):  # the queue's depth
            msg = take_newest(self._status_sub, DiagnosticArray, raw=False)
            if msg is None:
                return
            self._take_answer(msg)

    def _take_answer(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            try:
                a = parse_status({kv.key: kv.value for kv in st.values})
                if a.points is None:
                    raise TrajectoryStatusError("points", "missing")
            except TrajectoryStatusError as err:
                self.rejected["trajectory_status"] += 1
                self._warn(
                    "bad:trajectory_status",
                    f"ignored a trajectory_status without start_ns, points and accepted true/false: {err}",
                )
                continue
            if a.synchronised:
                dropped = self.online.controller_synchronised(a.start_ns, a.until_ns)
                if dropped is not None:
                    self.get_logger().warning(
                        f"the controller synchronised at t={a.start_ns / 1e9:.3f} s (restarted?): plan "
                        f"{dropped.plan_id} is gone; the next request is planned from rest"
                    )
                continue
            refused = self.online.controller_answered(a.start_ns, a.points, a.accepted)
            if refused is not None:
                back = self.online.active
                self.get_logger().warning(
                    f"the controller refused plan {refused.plan_id} ({a.reason or 'no reason given'}): it goes "
                    f"on with "
                    + (f"plan {back.plan_id}" if back is not None else "rest")
                    + "; the next request is planned from there"
                )

    # --- reporting -------------------------------------------------------------------------
    def counter_values(self) -> dict:
        v = {f"plans/{k}": n for k, n in self.online.counts.items()}
        v.update({f"rejected/{k}": n for k, n in sorted(self.rejected.items())})
        v["trajectory_subscribers"] = self.pub_traj.get_subscription_count()
        return v

    @quiet_at_shutdown
    def _on_diagnostics_timer(self) -> None:
        self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        v = self.counter_values()
        trouble = bool(self.rejected) or any(
            self.online.counts[k] for k in (StopKind.LATE, StopKind.COMPUTE_BUDGET, "refused")
        )
        st = DiagnosticStatus(
            level=DiagnosticStatus.WARN if trouble else DiagnosticStatus.OK,
            name=f"{self.robot}/deformation_planner",
            hardware_id="volley_cell",
            message="counters since start",
            values=[KeyValue(key=k, value=str(n)) for k, n in v.items()],
        )
        arr = DiagnosticArray(status=[st])
        _set_stamp(arr.header.stamp, self._sim_now_ns())
        self.pub_diag.publish(arr)

    def final_diagnostics(self) -> None:
        self._publish_diagnostics()

    def destroy_node(self) -> None:
        if self._error_poll_node is not None:
            self._error_poll_node.destroy_node()
            self._error_poll_node = self._error_poll = None
        super().destroy_node()

    def summary(self) -> str:
        c = self.online.counts
        return (
            f"summary: {c['requests']} requests, {c[EXECUTE]} executed, stopped: {c['infeasible']} infeasible, "
            f"{c['stale']} stale, {c['late']} late, {c['compute_budget']} over budget; {c[IGNORED]} ignored "
            f"(within thresholds), {c[QUEUED]} queued behind an active hit, {c[HELD]} held for the controller's answer, "
            f"{c['refused']} refused by the controller, "
            f"rejected {dict(self.rejected) or 0}"
        )


def main(args=None) -> int:
    return run_node(DeformationPlannerNode, "deformation_planner", args)


if __name__ == "__main__":
    raise SystemExit(main())

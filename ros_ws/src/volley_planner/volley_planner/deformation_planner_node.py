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
  out  joint_trajectory  trajectory_msgs/JointTrajectory  q, q̇, q̈ points; stamp = start (sim time)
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
import time
from collections import Counter

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import IntegerRange
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint, MultiDOFJointTrajectory

from volley_description import ROBOTS, joint_names, load_cell, validate_pucks
from volley_common.node_runtime import (
    ThrottledWarnings,
    cdr_stamp_ns,
    declare_read_only,
    float_range,
    quiet_at_shutdown,
    run_node,
    stamp_ns,
    take_newest,
    unspun_helper_node,
)
from volley_common.feasibility import StopKind
from volley_common.trajectory_status import TrajectoryStatusError, parse_status

from volley_planner.algorithm1.algorithm1 import EXECUTE, Algorithm1, Disturbance
from volley_common.hit_request import HitRequestError, from_msg
from volley_planner.database.motion_database import MotionDatabase
from volley_planner.online.online_planner import (
    HELD,
    IGNORED,
    QUEUED,
    Decision,
    OnlineConfig,
    OnlinePlanner,
    ReplanThresholds,
    TrackingError,
    TrajectoryArrays,
)
from volley_planner.bounds.sampled_loop import SampledLoop
from volley_planner.bounds.torque_bounds import TORQUE_BOUND_METHODS


def _set_stamp(stamp, ns: int) -> None:
    stamp.sec, stamp.nanosec = divmod(int(ns), 1_000_000_000)


def trajectory_message(arrays: TrajectoryArrays, names: list[str]) -> JointTrajectory:
    """The JointTrajectory of ``arrays`` (a few hundred points: plain attribute assignment)."""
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
        p = self._declare_parameters()
        robot = p["robot"] or self.get_namespace().strip("/")
        if robot not in ROBOTS:
            raise ValueError(f"robot must be one of {ROBOTS} (parameter 'robot' or the node namespace), got {robot!r}")
        if p["bound_method"] not in TORQUE_BOUND_METHODS:
            raise ValueError(f"bound_method must be one of {sorted(TORQUE_BOUND_METHODS)}, got {p['bound_method']!r}")
        dist = p["disturbance_torque"]
        if len(dist) not in (1, 3) or not all(math.isfinite(v) and v >= 0 for v in dist):
            raise ValueError(f"disturbance_torque must be 1 or 3 finite values >= 0 (Nm), got {list(dist)}")
        if any(v > 0 for v in dist) and p["bound_method"] != "analytic":
            self.get_logger().warning(
                f"disturbance_torque {list(dist)} Nm with {p['bound_method']} bounds: these enclose M^-1 by its "
                "largest eigenvalue (mixed) or row sums (inf_norm) and certified no plan at 0.01 Nm in "
                "bench/disturbance_methods.py; bound_method:=analytic certified all of them"
            )
        self.robot = robot
        self.joint_names = joint_names(robot)
        cell = load_cell(p["cell_file"] or None)
        db = MotionDatabase.load(p["motion_database"] or None)
        t0 = time.perf_counter()
        loop = (
            SampledLoop(point_period=p["trajectory_point_period"], relative_margin=p["sampled_loop_margin"])
            if p["sampled_loop_error"]
            else None
        )
        planner = Algorithm1(
            db,
            cell,
            warm_start=p["warm_start"],
            warm_start_torque_fraction=p["warm_start_torque_fraction"],
            sampled_loop=loop,
        )
        t_init = time.perf_counter() - t0
        # phase 2 is re-timed by s = 1 / scale, which Algorithm 1 allows within time_scale_range
        scales, (lo, hi) = list(p["return_duration_scales"]), planner.time_scale_range
        if not scales or not all(math.isfinite(v) and 1.0 / hi <= v <= 1.0 / lo for v in scales):
            raise ValueError(
                f"return_duration_scales must be 1 or more factors in [{1.0 / hi:g}, {1.0 / lo:g}] "
                f"(Algorithm 1's time_scale_range), got {scales}"
            )
        self.config = OnlineConfig(
            compute_budget=p["compute_budget"],
            bound_method=p["bound_method"],
            disturbance=Disturbance(tau_dist=list(dist) if len(dist) == 3 else dist[0]),
            max_candidates=p["max_candidates"] or None,
            point_period=p["trajectory_point_period"],
            max_real_time_factor=p["max_real_time_factor"],
            publish_reserve=p["publish_reserve"],
            budget_clock=p["budget_clock"],
            min_real_time_factor=p["min_real_time_factor"],
            max_compute_budget=p["max_compute_budget"],
            min_start_lead=p["min_start_lead"],
            max_swing_duration=p["max_swing_duration"],
            contact_force=p["contact_force"],
            contact_offset=p["contact_offset"],
            same_hit_window=p["same_hit_window"],
            hit_done_after=p["hit_done_after"],
            min_swing_from_rest=p["min_swing_from_rest"],
            inherit_tracking_error=p["initial_error_from_tracking"],
            tracking_error_max_age=p["tracking_error_max_age"],
            answer_timeout=p["controller_answer_timeout"],
            return_duration_scales=tuple(p["return_duration_scales"]),
            thresholds=ReplanThresholds(
                p["replan_position_threshold"],
                p["replan_angle_threshold"],
                p["replan_velocity_threshold"],
                p["replan_angular_velocity_threshold"],
                p["replan_time_threshold"],
            ),
        )
        self.online = OnlinePlanner(planner, robot, self.config)
        self.warn_period = p["warn_throttle"]
        self.rejected: Counter = Counter()
        self._warn = ThrottledWarnings(self.get_logger(), p["warn_throttle"])

        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_traj = self.create_publisher(JointTrajectory, "joint_trajectory", qos)
        self.pub_feas = self.create_publisher(
            DiagnosticArray, "feasibility", QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        )
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", qos)
        # one request topic per puck: hit_request for the first, <puck>/hit_request for the
        # others (juggling), so the planner knows which puck a request is for
        validate_pucks(p["pucks"])
        self.pucks = list(p["pucks"])
        for i, puck in enumerate(self.pucks):
            self.create_subscription(
                MultiDOFJointTrajectory,
                "hit_request" if i == 0 else f"{puck}/hit_request",
                lambda m, puck=puck: self._on_request(m, puck),
                qos,
            )
        # also read on demand before each plan (_take_waiting_answers)
        self._status_sub = self.create_subscription(
            DiagnosticArray,
            "trajectory_status",
            self._on_trajectory_status,
            QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE),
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
        self._error_poll = self._error_poll_node.create_subscription(
            JointState,
            "tracking_error",
            lambda _: None,
            QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT),
            raw=True,
        )
        self._error_raw: bytes | None = None  # newest tracking_error, not yet decoded
        self._error_stamp_ns = 0
        self._tracking_error: TrackingError | None = None
        # wall clock: the counters are reported also when sim time stands still
        self.create_timer(
            p["diagnostics_period"], self._on_diagnostics_timer, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        if not self.get_parameter("use_sim_time").value:
            self.get_logger().warning("use_sim_time is false: hit requests are stamped in sim time")
        self.get_logger().info(
            f"deformation planner for {robot}: {len(db)} motions ({', '.join(db.names)}), "
            f"{p['bound_method']} bounds"
            + (
                f" with the 1 kHz loop's own error (margin {p['sampled_loop_margin']:g})"
                if loop
                else " (continuous-time loop only)"
            )
            + f", compute budget {p['compute_budget'] * 1e3:.1f} ms, points every "
            f"{p['trajectory_point_period'] * 1e3:.0f} ms, warm start "
            + (
                f"on, refined to {p['warm_start_torque_fraction']:.2f} tau_nom (hints of "
                f"{min(r[1] for r in planner.warm_start_report)}-{max(r[1] for r in planner.warm_start_report)} "
                f"intervals)"
                if p["warm_start"]
                else "off"
            )
            + f" ({t_init:.2f} s); waiting for {self.resolve_topic_name('hit_request')}"
        )

    def _declare_parameters(self) -> dict:
        def fr(lo, hi):
            return dict(floating_point_range=float_range(lo, hi))

        specs = {
            "robot": ("", "left or right; empty: taken from the namespace", {}),
            "max_swing_duration": (
                0.45,
                "from rest, start the swing at most this long before the hit, s "
                "(wait at rest before; the stored swings last 0.375-0.44 s)",
                fr(0.05, 2.0),
            ),
            "same_hit_window": (
                0.15,
                "a request whose hit time is within this of the active hit (s) updates "
                "it; a later one is the next hit and waits (juggling)",
                fr(0.01, 5.0),
            ),
            "hit_done_after": (0.03, "the next hit is planned this long (s) after the active hit", fr(0.0, 1.0)),
            "min_swing_from_rest": (
                0.3,
                "chain from rest after the active motion when that leaves a swing of "
                "at least this (s); else re-deform from the returning arm",
                fr(0.05, 2.0),
            ),
            "return_duration_scales": (
                [1.0],
                "the returns to rest tried in turn, as factors of each stored "
                "motion's own return duration: a motion that failed only after "
                "the hit is tried again with the next, slower one (algorithm1, "
                "Slower returns); [1.0]: the paper's fixed return",
                {},
            ),
            "contact_force": (
                0.0,
                "peak force of the puck on the paddle at the hit, N (eq. 27 contact in the "
                "torque bounds); 0: no contact term",
                fr(0.0, 1000.0),
            ),
            "contact_offset": (0.03, "contact point at most this far from the paddle centre, m", fr(0.0, 0.2)),
            "compute_budget": (
                0.04,
                "Δt_comp: sim s between receiving a request and the start of the new "
                "motion (Fig. 4); Algorithm 1 gets it in wall time",
                fr(0.001, 1.0),
            ),
            "bound_method": (
                "mixed",
                "torque bounds of the certificate: mixed, analytic or inf_norm (Sec. IV); "
                "with an assumed disturbance use analytic; inf_norm certified none of "
                "bench/disturbance_methods.py's requests with the shipped database",
                dict(additional_constraints="mixed, analytic, inf_norm"),
            ),
            "disturbance_torque": (
                [0.0, 0.0, 0.0],
                "assumed |tau_dist| per joint, Nm (eq. 29); one value "
                "or three (> 0: use bound_method analytic, "
                "bench/disturbance_methods.py)",
                {},
            ),
            "trajectory_point_period": (
                0.005,
                "spacing of the joint_trajectory points, s (the 1 ms samples "
                "before the hit, the hit and the end are always points)",
                fr(0.001, 0.05),
            ),
            "sampled_loop_error": (
                True,
                "include the 1 kHz loop's own tracking error (torque held for 1 ms "
                "on the simulator's semi-implicit steps, volley_planner.bounds.sampled_loop) "
                "in the torque bounds; false: the continuous-time loop of Sec. IV-C "
                "only, whose bounds the commanded torque can leave by ~0.02 Nm",
                {},
            ),
            "sampled_loop_margin": (
                0.05,
                "relative widening of the predicted loop error (the prediction is "
                "within 3e-4 of MuJoCo's; test_sampled_loop.py)",
                fr(0.0, 1.0),
            ),
            "warm_start": (
                True,
                "certify every database motion once at start-up and reuse its refinement grid (algorithm1)",
                {},
            ),
            "warm_start_torque_fraction": (
                0.8,
                "the warm start refines each motion's grid further as if the "
                "torque limit were this fraction of tau_nom, so a request near "
                "it needs no refinement pass of its own (Algorithm1._learn_grid)",
                fr(0.05, 1.0),
            ),
            "max_candidates": (
                0,
                "i_max of Algorithm 1: motions tried per request; 0: all",
                dict(integer_range=[IntegerRange(from_value=0, to_value=1000, step=1)]),
            ),
            "max_real_time_factor": (
                1.0,
                "sim s per wall s at most (lockstep ~0.8, realtime 1.0): "
                "Algorithm 1's wall budget is compute_budget / this",
                fr(0.01, 100.0),
            ),
            "budget_clock": (
                "sim",
                "sim: Algorithm 1 may compute until compute_budget - min_start_lead - "
                "publish_reserve sim s passed (read from /clock while it computes); wall: "
                "for compute_budget / max_real_time_factor - publish_reserve wall s",
                dict(additional_constraints="one of: sim, wall"),
            ),
            "max_compute_budget": (
                0.2,
                "sim s: a motion that starts later than now + compute_budget (a swing "
                "from rest) may compute until its start, at most this long; 0: "
                "compute_budget only",
                fr(0.0, 5.0),
            ),
            "min_real_time_factor": (
                0.05,
                "budget_clock sim: count at least this many sim s per wall s (a "
                "stalled sim still ends the computation)",
                fr(0.001, 100.0),
            ),
            "publish_reserve": (
                0.002,
                "wall s of the budget kept for building and sending the trajectory",
                fr(0.0, 0.5),
            ),
            "min_start_lead": (
                0.0005,
                "publish only if the start is still this far (sim s) ahead of the sim, else report 'late'",
                fr(0.0, 0.5),
            ),
            "replan_position_threshold": (
                0.002,
                "while a plan is active, ignore requests whose hit position moved less than this (m) ...",
                fr(0.0, 1.0),
            ),
            "replan_angle_threshold": (0.01, "... and whose hit angle moved less than this (rad) ...", fr(0.0, 3.2)),
            "replan_velocity_threshold": (
                0.02,
                "... and whose hit velocity changed less than this (m/s) ...",
                fr(0.0, 10.0),
            ),
            "replan_angular_velocity_threshold": (
                0.1,
                "... and angular velocity less than this (rad/s) ...",
                fr(0.0, 100.0),
            ),
            "replan_time_threshold": (0.002, "... and whose hit time moved less than this (s)", fr(0.0, 1.0)),
            "initial_error_from_tracking": (
                True,
                "certify each plan from the controller's newest tracking_error "
                "(|e|, |ė| at t_start bounded by the free error dynamics); "
                "false: assume zero error at t_start",
                {},
            ),
            "tracking_error_max_age": (
                0.05,
                "sim s: an older tracking_error is not used (zero error assumed)",
                fr(0.001, 10.0),
            ),
            "controller_answer_timeout": (
                0.1,
                "sim s a request waits for the controller's trajectory_status "
                "answer to the active plan before it is deformed from that "
                "plan anyway; 0: never waits (once the controller answered "
                "any plan)",
                fr(0.0, 5.0),
            ),
            "warn_throttle": (1.0, "wall s between repeated warnings about the same cause", fr(0.0, 60.0)),
            "diagnostics_period": (1.0, "wall s between /diagnostics reports", fr(0.01, 60.0)),
            "cell_file": ("", "cell.yaml; empty: volley_description's default", {}),
            "pucks": (
                ["puck"],
                "the pucks whose hit strategies send requests: the first on hit_request, "
                "each other one on <puck>/hit_request (juggling: [puck, puck2])",
                {},
            ),
            "motion_database": (
                "",
                "motion database: '' the default one volley_planner ships, 'juggle' the "
                "juggling one (motion_database_juggle), or a directory",
                {},
            ),
        }
        return declare_read_only(self, specs)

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
        """Plans the held or queued request once it is due (online_planner.pending_due)."""
        if self.online.pending is not None or self.online.held is not None:
            now_ns = self._latest_sim_ns()
            req = self.online.pending_due(now_ns * 1e-9)
            if req is not None:
                self._plan(req, time.perf_counter(), now_ns)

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

    def _plan(self, req, wall: float, now_ns: int) -> None:
        self._take_waiting_answers()
        d = self.online.decide(
            req,
            now_ns * 1e-9,
            wall,
            sim_clock=lambda: self._latest_sim_ns() * 1e-9,
            tracking_error=self._latest_tracking_error(),
        )
        if d.verdict == QUEUED:
            # held: rare (the answer normally comes 1-2 ms of sim time after the plan)
            (self.get_logger().info if d.kind == HELD else self.get_logger().debug)(
                f"hit request for t={req.t_hit:.3f} s {d.reasons[0]}"
            )
            return
        if d.verdict == IGNORED:
            return
        traj = None
        if d.verdict == EXECUTE:
            traj = trajectory_message(d.trajectory, self.joint_names)
            d = self.online.commit(
                d, self._latest_sim_ns() * 1e-9, controller_listening=self.pub_traj.get_subscription_count() > 0
            )
        if d.verdict == EXECUTE:
            self.pub_traj.publish(traj)
        self.pub_feas.publish(feasibility_message(d, self.robot, self._latest_sim_ns()))
        if d.verdict == EXECUTE:
            self.get_logger().info(
                f"plan {d.plan_id}: {d.message}; {len(traj.points)} points from "
                f"t={d.t_start:.3f} s, hit t={req.t_hit:.3f} s, end t={d.t_final:.3f} s"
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

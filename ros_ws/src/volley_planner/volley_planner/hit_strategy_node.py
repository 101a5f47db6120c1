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
                                 or 'late': strategy.REPLAN_STOP_KINDS) is avoided and another hit chosen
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
``max_velocity_sigma``, each frame's estimate goes through ``strategy.RequestFilter`` (flight
prediction + eq. 40 + hysteresis), which decides whether a request is (re)issued. This node
only translates messages and parameters; the algorithms are the pure modules.
"""

from __future__ import annotations

import math
import time
from collections import Counter, deque

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from rcl_interfaces.msg import IntegerRange
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from trajectory_msgs.msg import MultiDOFJointTrajectory

from volley_description import ROBOTS, load_cell, validate_pucks
from volley_common.node_runtime import (
    ThrottledWarnings,
    declare_read_only,
    float_range,
    quiet_at_shutdown,
    run_node,
    stamp_ns,
)
from volley_perception.puck_estimator import EstimatorError, Outcome, PuckEstimator

from volley_common import feasibility, hit_request
from volley_perception.flight_predictor import FlightPredictor, PuckState
from volley_planner.strategy.strategy import (
    MODES,
    REPLAN_STOP_KINDS,
    FilterConfig,
    HitStrategy,
    PuckTraffic,
    RequestFilter,
    StrategyConfig,
)


def prediction_topic(robot: str, puck: str) -> str:
    """Where /<robot>'s hit_strategy for ``puck`` publishes its prediction: the first puck's
    node runs in the robot's namespace, the others' in /<robot>/<puck> (volley_bringup.cells)."""
    return f"/{robot}/puck_prediction" if puck == "puck" else f"/{robot}/{puck}/puck_prediction"


class HitStrategyNode(Node):
    def __init__(self, **node_options):
        super().__init__("hit_strategy", **node_options)  # node_options: cli_args etc. (container, volley docs)
        p = self._declare_parameters()
        robot = p["robot"] or self.get_namespace().strip("/")
        if robot not in ROBOTS:
            raise ValueError(f"robot: {robot!r} is not one of {ROBOTS} (set the parameter or run in /left or /right)")
        if p["mode"] not in MODES:
            raise ValueError(f"mode: {p['mode']!r} is not one of {MODES}")
        band = [p["apex_min"], p["apex_max"]] if p["apex_max"] > 0.0 else []
        if band and band[0] >= band[1]:
            raise ValueError(f"apex_min/apex_max: need apex_min < apex_max, got {band}")
        for name in ("flight_time", "landing_fraction"):
            v = list(p[name])
            if len(v) != 2 or not v[0] < v[1]:
                raise ValueError(f"{name}: expected [lo, hi] with lo < hi, got {v}")
        validate_pucks([p["puck"]])
        avoid = [a for a in p["avoid_pucks"] if a]
        if avoid:
            validate_pucks(avoid)
        if p["puck"] in avoid:
            raise ValueError(f"avoid_pucks: {avoid} contains this node's own puck {p['puck']!r}")
        self.robot = robot
        self.puck = p["puck"]
        self.pose_topic = f"/mocap/{self.puck}/pose"
        cell = load_cell(p["cell_file"] or None)
        database_hits = None
        if p["use_motion_database"]:
            from volley_planner.database.motion_database import MotionDatabase

            database_hits = [
                (m.spec.hit, m.spec.hit_velocity) for m in MotionDatabase.load(p["motion_database"] or None)
            ]
        scfg = StrategyConfig(
            mode=p["mode"],
            min_lead=p["min_lead"],
            max_lead=p["max_lead"],
            flight_time=tuple(p["flight_time"]),
            landing_fraction=tuple(p["landing_fraction"]),
            apex_band=tuple(band) if band else None,
            net_clearance=p["net_clearance"],
            max_paddle_speed=p["max_paddle_speed"],
            database_weight=p["database_weight"],
            max_database_distance=p["max_database_distance"],
            max_wrist_distance=p["max_wrist_distance"],
            puck_clearance=p["puck_clearance"] if avoid else 0.0,
            hit_spacing=p["hit_spacing"],
            opponent_spacing=p["opponent_spacing"] if avoid else 0.0,
        )
        fcfg = FilterConfig(
            position_tolerance=p["position_tolerance"],
            velocity_tolerance=p["velocity_tolerance"],
            t_window=p["t_window"],
            freeze_lead=p["freeze_lead"],
            min_interval=p["min_interval"],
            evaluate_period=p["evaluate_period"],
        )
        self.predictor = FlightPredictor(cell)
        self.strategy = HitStrategy(cell, robot, scfg, self.predictor, database_hits=database_hits)
        self.filter = RequestFilter(self.strategy, fcfg)
        if avoid:
            self.strategy.traffic = PuckTraffic()
        self.estimator = PuckEstimator.from_cell_params(cell.params)
        self.min_frames = p["min_frames"]
        self.max_velocity_sigma = p["max_velocity_sigma"]
        self.path_dt = p["path_dt"]
        self.warn_period = p["warn_throttle"]
        self.diag_period_ns = int(round(p["diagnostics_period"] * 1e9))
        self.own_dir = -1.0 if robot == "left" else 1.0
        self.pending_t_hit: float | None = None  # t_h of the last committed hit
        self.own_t_hits: deque = deque(maxlen=64)  # t_h of this node's requests (vs other pucks')
        self.after_hit, self.after_hit_since = False, -math.inf

        self.rejected: Counter = Counter()
        self.plan_failures: Counter = Counter()
        self.compute_ms: list[float] = []
        self.frame_lag_ms: list[float] = []  # sim clock when a frame is handled - its capture time
        self.published = 0
        self.frames = 0
        self.last_frame_ns: int | None = None
        self.next_diag_ns = 0
        self._warn = ThrottledWarnings(self.get_logger(), p["warn_throttle"])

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
        for puck in avoid:
            for r in ROBOTS:
                self.create_subscription(
                    Path,
                    prediction_topic(r, puck),
                    lambda m, puck=puck, r=r: self._on_other_prediction(puck, r, m),
                    reliable,
                )
        if p["replan_on_infeasible"]:
            self.create_subscription(
                DiagnosticArray,
                "feasibility",
                self._on_feasibility,
                QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE),
            )
        self.get_logger().info(
            f"hit strategy for {robot} on {self.pose_topic}: mode {scfg.mode}, lead {scfg.min_lead:.2f}-{scfg.max_lead:.2f} s, "
            f"return flight {scfg.flight_time[0]:.2f}-{scfg.flight_time[1]:.2f} s"
            + (f", apex band {band}" if band else "")
            + f", motion database term {'on' if database_hits else 'off'}"
            + (f", returns keep {p['puck_clearance']:.2f} m from {avoid}" if avoid else "")
        )

    def _declare_parameters(self) -> dict:
        def fr(lo, hi):
            return dict(floating_point_range=float_range(lo, hi))

        def ir(lo, hi):
            return dict(integer_range=[IntegerRange(from_value=lo, to_value=hi, step=1)])

        s, f = StrategyConfig(), FilterConfig()
        specs = {
            "robot": ("", "left or right; empty: from the namespace", {}),
            "puck": ("puck", "which puck: follows /mocap/<puck>/pose (one node per robot and puck when juggling)", {}),
            "mode": (s.mode, "eq. 40 weights: cooperative (R, K > 0), competitive (R, K < 0), human (K = 0)", {}),
            "min_lead": (s.min_lead, "a new hit is at least this far ahead, s (swing + compute budget)", fr(0.0, 2.0)),
            "max_lead": (s.max_lead, "hits further ahead than this are not planned, s", fr(0.05, 5.0)),
            "flight_time": (list(s.flight_time), "[lo, hi] s of the return from the hit to the bottom board", {}),
            "landing_fraction": (
                list(s.landing_fraction),
                "[lo, hi] where the return lands in the opponent half, 0 = net, 1 = board",
                {},
            ),
            "apex_min": (0.0, "lowest apex y of the return, m (juggling orbits; used when apex_max > 0)", fr(0.0, 2.0)),
            "apex_max": (
                0.0,
                "highest apex y of the return, m; 0: only the net and the top board limit it",
                fr(0.0, 2.0),
            ),
            "net_clearance": (s.net_clearance, "m between the puck edge and the net top", fr(0.0, 0.5)),
            "max_paddle_speed": (s.max_paddle_speed, "largest paddle speed a hit may need, m/s", fr(0.1, 10.0)),
            "database_weight": (
                s.database_weight,
                "weight of the distance to the stored motions' hit states (eq. 41 metric) in eq. 40",
                fr(0.0, 100.0),
            ),
            "max_database_distance": (
                s.max_database_distance,
                "hit positions at most this far from a stored motion's, m; 0: no limit",
                fr(0.0, 5.0),
            ),
            "max_wrist_distance": (
                s.max_wrist_distance,
                "m: the wrist (joint-3 axis) of a hit at most this far "
                "from the base while some admissible hit keeps it (the "
                "stretched arm certifies worst); 0: off",
                fr(0.0, 2.0),
            ),
            "avoid_pucks": (
                [""],
                "other pucks whose predicted flights (their strategies' puck_prediction, "
                "both robots) a return keeps clear of (juggling); [''] or []: none",
                {},
            ),
            "puck_clearance": (
                0.12,
                "closest approach, m, centre to centre, of a return to another puck's "
                "predicted flight (avoid_pucks); 2 radii = 0.07",
                fr(0.0, 1.0),
            ),
            "hit_spacing": (
                0.0,
                "s: a hit keeps this far in time from the robot's planned hits of other pucks "
                "(its planner's 'execute' verdicts for requests not from this node) while some "
                "admissible hit can, else it is as far from them as can be; 0: off",
                fr(0.0, 3.0),
            ),
            "opponent_spacing": (
                0.0,
                "s: a return's arrival at the partner robot keeps this far in time from "
                "the other pucks' predicted visits to its hitting region (avoid_pucks) "
                "while some admissible return can; 0: off",
                fr(0.0, 3.0),
            ),
            "use_motion_database": (True, "load the motion database for that term", {}),
            "motion_database": (
                "",
                "that database: '' the default one, 'juggle' the juggling one, or a "
                "directory (use the deformation planner's)",
                {},
            ),
            "position_tolerance": (
                f.position_tolerance,
                "re-issue when the hit pose moves more than this, m",
                fr(0.0, 0.1),
            ),
            "velocity_tolerance": (f.velocity_tolerance, "or the hit velocity by more than this, m/s", fr(0.0, 2.0)),
            "t_window": (f.t_window, "an update may move t_h by this much, s", fr(0.0, 0.2)),
            "freeze_lead": (f.freeze_lead, "no updates closer than this to t_h, s", fr(0.0, 1.0)),
            "min_interval": (f.min_interval, "s of sim time between two requests", fr(0.0, 1.0)),
            "evaluate_period": (
                f.evaluate_period,
                "re-plan a committed hit at most this often, s of sim time",
                fr(0.0, 1.0),
            ),
            "replan_on_infeasible": (
                True,
                "a request the planner did not execute (feasibility: stop, "
                "infeasible, compute_budget or late) is avoided and another hit "
                "chosen for the same flight; false: the requests depend on the "
                "frames alone",
                {},
            ),
            "min_frames": (10, "frames the estimate must have fused before it is used", ir(2, 1000)),
            "max_velocity_sigma": (
                0.03,
                "the estimate is used once its velocity sigma is below this, m/s",
                fr(1e-4, 10.0),
            ),
            "path_dt": (0.01, "s between poses of puck_prediction", fr(0.001, 0.5)),
            "warn_throttle": (1.0, "wall seconds between repeated warnings about the same field", fr(0.0, 60.0)),
            "diagnostics_period": (1.0, "sim seconds between /diagnostics reports", fr(0.001, 60.0)),
            "cell_file": ("", "cell.yaml; empty: volley_description's default", {}),
        }
        return declare_read_only(self, specs)

    def _reject(self, field: str, text: str) -> None:
        self.rejected[field] += 1
        self._warn(field, f"rejected {self.pose_topic}: {field}: {text}")

    # --- input ---------------------------------------------------------------------------
    @quiet_at_shutdown
    def _on_other_prediction(self, puck: str, robot: str, msg: Path) -> None:
        topic = prediction_topic(robot, puck)
        if msg.header.frame_id != "table":
            self.rejected[f"{topic}: header.frame_id"] += 1
            self._warn(
                f"{topic}: frame", f"rejected {topic}: header.frame_id {msg.header.frame_id!r}, expected 'table'"
            )
            return
        t = np.array([ps.header.stamp.sec + ps.header.stamp.nanosec * 1e-9 for ps in msg.poses])
        xy = np.array([(ps.pose.position.x, ps.pose.position.y) for ps in msg.poses]).reshape(-1, 2)
        try:
            self.strategy.traffic.update(puck, robot, msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, t, xy)
        except ValueError as err:  # NaN, unordered or too few poses: the older one stays
            self.rejected[f"{topic}: poses"] += 1
            self._warn(f"{topic}: poses", f"rejected {topic}: poses: {err}")

    @quiet_at_shutdown
    def _on_feasibility(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            try:
                rec = feasibility.decode({kv.key: kv.value for kv in st.values})
            except feasibility.FeasibilityError as err:
                self.rejected[f"feasibility: {err.field}"] += 1
                continue
            executed = rec.executed
            if not executed and rec.stop_kind not in REPLAN_STOP_KINDS:
                continue
            t_hit = rec.t_hit
            if not math.isfinite(t_hit):
                self.rejected["feasibility: t_hit"] += 1
                continue
            if executed:
                # the committed hit's plan runs (the filter notes it); else, with hit_spacing, it
                # may be the robot's plan for another puck's hit (ours are in own_t_hits)
                if not self.filter.planner_executed(t_hit) and self.strategy.config.hit_spacing > 0:
                    known = (*self.own_t_hits, *self.strategy.other_hits)
                    if not any(abs(t_hit - o) < 1e-6 for o in known):
                        self.strategy.other_hits.append(t_hit)
                        self.get_logger().info(
                            f"the robot's plan {rec.plan_id} for another puck hits at t={t_hit:.3f} s: new "
                            f"hits keep {self.strategy.config.hit_spacing:.2f} s from it while they can"
                        )
                continue
            if self.filter.planner_stopped(t_hit, rec.stop_kind):
                self.get_logger().info(
                    f"the planner could not certify the hit at t={t_hit:.3f} s (plan "
                    f"{rec.plan_id}, {rec.stop_kind}): choosing another hit for "
                    "this flight"
                )

    @quiet_at_shutdown
    def _on_pose(self, msg: PoseStamped) -> None:
        t0 = time.perf_counter()
        if msg.header.frame_id != "table":
            self._reject("header.frame_id", f"{msg.header.frame_id!r}, expected 'table'")
            return
        o = msg.pose.orientation
        q = (o.x, o.y, o.z, o.w)
        if not all(math.isfinite(v) for v in q) or abs(math.sqrt(sum(v * v for v in q)) - 1.0) > 1e-3:
            self._reject("pose.orientation", f"not a finite unit quaternion: {q}")
            return
        t_ns = stamp_ns(msg.header.stamp)
        yaw = math.atan2(2 * (o.w * o.z + o.x * o.y), 1 - 2 * (o.y * o.y + o.z * o.z))
        try:
            outcome = self.estimator.update(t_ns, msg.pose.position.x, msg.pose.position.y, yaw)
        except EstimatorError as err:  # NaN, time reversal, off the table: state untouched
            self._reject(err.field, str(err).split(": ", 1)[-1])
            return
        self.frames += 1
        self.last_frame_ns = t_ns
        if outcome is Outcome.REJECTED:  # routine (mocap outliers): counted in the summary
            self.get_logger().debug(
                f"gated out a pose that jumps from the track at ({msg.pose.position.x:.3f}, "
                f"{msg.pose.position.y:.3f}) m (outlier; the track goes on)"
            )
        elif outcome is Outcome.REINITIALISED:
            self.filter.reset()  # the puck went elsewhere (hit, throw, reset): plan anew
        self._plan(t_ns)
        self.compute_ms.append((time.perf_counter() - t0) * 1e3)
        self.frame_lag_ms.append((self.get_clock().now().nanoseconds - t_ns) * 1e-6)
        if len(self.compute_ms) > 5000:
            del self.compute_ms[:2500]
            del self.frame_lag_ms[:2500]
        if t_ns >= self.next_diag_ns:
            self.pub_diag.publish(self.diagnostics())
            self.next_diag_ns = t_ns + self.diag_period_ns

    def _plan(self, t_ns: int) -> None:
        est = self.estimator.state
        if est is None or est.frames < self.min_frames:
            return
        if math.sqrt(max(est.covariance[3, 3], est.covariance[4, 4])) > self.max_velocity_sigma:
            return
        now = t_ns * 1e-9
        c = self.filter.committed
        if c is not None:
            self.pending_t_hit = c.t_hit
        if self.pending_t_hit is not None and now >= self.pending_t_hit + 0.01:
            # The hit is over (made or missed): no second hit on the same pass -- plan again only
            # once the puck comes back towards this robot or reaches the other half.
            self.after_hit, self.after_hit_since = True, self.pending_t_hit
            self.pending_t_hit = None
            self.filter.reset()
        towards_us = est.vx * self.own_dir > 0
        in_own_half = est.x * self.own_dir > 0
        if self.after_hit:
            # (judged only once the contact is over and the track has re-converged)
            if now > self.after_hit_since + 0.1 and (towards_us or not in_own_half):
                self.after_hit = False
            else:
                return
        # Moving away in the opponent's half: nothing to plan (saves the prediction).
        if self.filter.committed is None and not in_own_half and not towards_us:
            return
        if self.strategy.traffic is not None:
            self.strategy.traffic.forget_before(now)
        if self.strategy.other_hits:
            spacing = self.strategy.config.hit_spacing
            self.strategy.other_hits = [t for t in self.strategy.other_hits if t > now - spacing][-32:]
        decision = self.filter.step(now, PuckState(est.x, est.y, est.vx, est.vy, est.omega))
        if not decision.publish:
            if decision.plan is None and self.filter.last_reason:
                self.plan_failures[self.filter.last_reason.split(" (")[0]] += 1
            return
        plan = decision.plan
        stamp = self.get_clock().now().nanoseconds * 1e-9
        stamp = max(stamp, now)
        if plan.request_t_hit <= stamp:
            self.plan_failures["hit time passed while planning"] += 1
            return
        req = hit_request.HitRequest(self.robot, stamp, plan.request_t_hit, plan.request_x, plan.xd_base)
        self.pub_request.publish(hit_request.to_msg(req))
        self.own_t_hits.append(plan.request_t_hit)
        self.pub_path.publish(self._path(now, plan))
        self.published += 1
        self.get_logger().info(
            f"{decision.why}: hit at t={plan.t_hit:.3f} s ({plan.t_hit - now:.3f} s ahead), paddle "
            f"({plan.x_base[0]:.3f}, {plan.x_base[1]:.3f}, {plan.x_base[2]:.3f}) moving "
            f"({plan.xd_base[0]:.2f}, {plan.xd_base[1]:.2f}) m/s; return to x={plan.landing[0]:.2f} m in "
            f"{plan.flight_time:.2f} s, apex {plan.apex:.2f} m"
            + (
                f", {self.strategy.last_clearance:.2f} m from the other pucks"
                if self.strategy.traffic is not None and math.isfinite(self.strategy.last_clearance or math.inf)
                else ""
            )
        )

    def _path(self, now: float, plan) -> Path:
        path = Path()
        path.header.frame_id = "table"
        path.header.stamp.sec, path.header.stamp.nanosec = divmod(int(round(now * 1e9)), 1_000_000_000)
        pred = self.filter.prediction
        t_in = np.arange(now, plan.t_hit, self.path_dt)
        t_in = t_in[t_in < plan.t_hit - 1e-6]  # (arange may end a rounding error before t_h)
        xs = [pred.states_at(t_in)[:, :2]] if t_in.size else []
        ret = self.predictor.predict(plan.return_state(), plan.flight_time, plan.t_hit)
        t_out = np.arange(plan.t_hit, plan.t_hit + plan.flight_time + 1e-9, self.path_dt)
        xs.append(ret.states_at(t_out)[:, :2])
        ts = np.concatenate([t_in, t_out])
        for t, (x, y) in zip(ts, np.concatenate(xs)):
            ps = PoseStamped()
            ps.header.frame_id = "table"
            ps.header.stamp.sec, ps.header.stamp.nanosec = divmod(int(round(t * 1e9)), 1_000_000_000)
            ps.pose.position.x, ps.pose.position.y = float(x), float(y)
            ps.pose.orientation.w = 1.0
            path.poses.append(ps)
        return path

    # --- reporting -----------------------------------------------------------------------
    def counter_values(self) -> dict:
        v = {"frames": self.frames, "requests_published": self.published}
        v.update({f"estimator/{k}": n for k, n in sorted(self.estimator.counters.items())})
        v.update({f"filter/{k}": n for k, n in self.filter.counters.items()})
        v.update({f"rejected/{k}": n for k, n in sorted(self.rejected.items())})
        v.update({f"no_plan/{k}": n for k, n in sorted(self.plan_failures.items())})
        if self.compute_ms:
            a = np.array(self.compute_ms)
            v["compute_ms_median"] = round(float(np.median(a)), 3)
            v["compute_ms_p99"] = round(float(np.percentile(a, 99)), 3)
            lag = np.array(self.frame_lag_ms)
            v["frame_lag_ms_median"] = round(float(np.median(lag)), 1)
            v["frame_lag_ms_p99"] = round(float(np.percentile(lag, 99)), 1)
        return v

    def diagnostics(self) -> DiagnosticArray:
        v = self.counter_values()
        st = DiagnosticStatus(
            level=DiagnosticStatus.WARN if self.rejected else DiagnosticStatus.OK,
            name=f"{self.robot}/hit_strategy",
            hardware_id=self.robot,
            message="counters since start" + (" (rejected input present)" if self.rejected else ""),
            values=[KeyValue(key=k, value=str(n)) for k, n in v.items()],
        )
        arr = DiagnosticArray(status=[st])
        if self.last_frame_ns is not None:
            arr.header.stamp.sec, arr.header.stamp.nanosec = divmod(self.last_frame_ns, 1_000_000_000)
        return arr

    def final_diagnostics(self) -> None:
        self.pub_diag.publish(self.diagnostics())

    def summary(self) -> str:
        v = self.counter_values()
        return (
            f"summary: {v['frames']} frames ({self.estimator.counters[Outcome.REJECTED.value]} gated out as "
            f"outliers), {v['requests_published']} hit requests "
            f"(filter {self.filter.counters}), rejected={dict(self.rejected) or 0}, "
            f"frames without a plan by reason {dict(self.plan_failures.most_common(3)) or 0}, "
            f"compute median {v.get('compute_ms_median', 0)} ms p99 {v.get('compute_ms_p99', 0)} ms, "
            f"frame lag (sim clock - capture) median {v.get('frame_lag_ms_median', 0)} ms "
            f"p99 {v.get('frame_lag_ms_p99', 0)} ms"
        )


def main(args=None) -> int:
    return run_node(HitStrategyNode, "hit_strategy", args)


if __name__ == "__main__":
    raise SystemExit(main())

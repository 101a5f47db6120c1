"""referee: watches the cell and keeps the score (issue #6). The rules, the hit detection and
the torque audit are volley_referee.referee (pure Python, documented there); this node only
turns messages into Referee calls and its results into messages, log lines and a file.

  in   /sim/<puck>/ground_truth   nav_msgs/Odometry               1 kHz, frame 'table', twist in 'table',
                                                                  child_frame_id '<puck>' (or empty)
  in   /<robot>/joint_states      sensor_msgs/JointState          paddle poses (forward kinematics)
  in   /sim/<puck>/set_state      nav_msgs/Odometry               throws (start a rally) / placements
  in   /<robot>/hit_request       trajectory_msgs/MultiDOFJointTrajectory  requested paddle hit state
       /<robot>/<puck>/hit_request                                     (every puck after the first)
  in   /<robot>/effort_command    sensor_msgs/JointState          commanded torques (stamp = joint state's)
  in   /<robot>/feasibility       diagnostic_msgs/DiagnosticArray "<robot>/deformation_planner" records
  in   /<robot>/trajectory_status diagnostic_msgs/DiagnosticArray the controller's answers: a refused
                                                                  plan is dropped from the torque check
  out  /referee/score             diagnostic_msgs/DiagnosticArray every ``score_period`` of sim time and
                                                                  on every event
  out  ``summary_file``           JSON summary, written once at the end of the run (also on
                                  SIGINT/SIGTERM: node_runtime calls summary() on every exit path)

``<puck>`` runs over the read-only parameter ``pucks`` (default ``[puck]``; ``[puck, puck2]``
for juggling): one game per puck (throws, rallies, faults, hits, hit reports), one torque
check over all robots whose contact windows come from the hits of every puck, and the
juggling count ``hits_in_a_row`` (robot hits of any puck in play since the last fault of
any puck; volley_referee.rules, "Several pucks"). /referee/score carries the first puck's
keys exactly as with one puck, each other puck's keys prefixed ``<puck>/``
(``puck2/throws``, ``puck2/hits/left``, ...), and ``juggle/hits_in_a_row``,
``juggle/max_hits_in_a_row``, ``juggle/hits``; the summary file keeps its top-level fields
for the first puck and adds ``pucks`` ({name: per-puck summary}) and ``juggle`` ({hits,
max_hits_in_a_row, faults, ...}).

Time is the ground truth's stamps (the score's stamp: the first puck's newest). Malformed
input is rejected with a throttled warning naming the field and counted
(``rejected/<topic>: <field>`` on the score topic).
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import time
from collections import Counter

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory

from volley_description import joint_names, load_cell
from volley_common.stamps import FutureStamps
from volley_common.node_runtime import ThrottledWarnings, quiet_at_shutdown, run_node, stamp_ns
from volley_common.trajectory_status import TrajectoryStatusError, parse_status, status_qos
from volley_common.hit_request import HitRequestError, from_msg

from .referee import REFEREE_PARAMETERS, Referee, RefereeInputError, parse_feasibility, referee_setup


def _set_stamp(stamp, ns: int) -> None:
    stamp.sec, stamp.nanosec = divmod(int(ns), 1_000_000_000)


def _jsonable(v):
    """Plain JSON (no NaN/inf: they become null; numpy scalars become Python numbers)."""
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if hasattr(v, "tolist"):
        return _jsonable(v.tolist())
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


class RefereeNode(Node):
    def __init__(self, **node_options):
        super().__init__("referee", **node_options)  # node_options: cli_args etc. (container, volley docs)
        p = self.p = REFEREE_PARAMETERS.declare(self)
        cfg, robots, pucks = referee_setup(p)
        self.cell = load_cell(p["cell_file"] or None)
        self.ref = Referee(self.cell, cfg, robots, pucks)
        self.robots = robots
        self.pucks = pucks
        self.joints = {r: joint_names(r) for r in robots}
        self.score_period_ns = int(round(p["score_period"] * 1e9))
        self.next_score_ns = 0
        self.last_gt: dict[str, int | None] = {n: None for n in pucks}  # newest stamp per puck (ns)
        self.reversals = {n: 0 for n in pucks}
        self.rejected: Counter = Counter()
        self.accepted: Counter = Counter()
        self._warn = ThrottledWarnings(self.get_logger(), p["warn_throttle"])
        self.future = FutureStamps(self, p["max_future"])
        self._summary = None
        self.summary_path = None
        self.wall_start = time.monotonic()
        self.last_event = ""
        self.pub_score = self.create_publisher(
            DiagnosticArray, "/referee/score", QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        )
        self._subscribe(p["check_torques"])
        self._score_msg = DiagnosticArray()
        self.get_logger().info(
            f"referee for {robots}, pucks {pucks}: score every {p['score_period']:.3f} s sim time on /referee/score, "
            f"torque check {'on' if p['check_torques'] else 'off'}, summary -> {p['summary_file'] or '(none)'}"
        )

    def _subscribe(self, check_torques: bool) -> None:
        """The inputs of the module docstring: every puck's ground truth and set_state, every
        robot's joint states and hit requests, and (``check_torques``) its efforts, plans and
        the controller's answers."""
        deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        for n in self.pucks:
            self.create_subscription(
                Odometry, f"/sim/{n}/ground_truth", lambda m, n=n: self._on_ground_truth(n, m), deep
            )
            self.create_subscription(Odometry, f"/sim/{n}/set_state", lambda m, n=n: self._on_set_state(n, m), reliable)
        for r in self.robots:
            self.create_subscription(JointState, f"/{r}/joint_states", lambda m, r=r: self._on_joint_state(r, m), deep)
            for i, n in enumerate(self.pucks):  # /<robot>/hit_request, /<robot>/<puck>/hit_request
                topic = f"/{r}/hit_request" if i == 0 else f"/{r}/{n}/hit_request"
                self.create_subscription(
                    MultiDOFJointTrajectory,
                    topic,
                    lambda m, r=r, topic=topic: self._on_hit_request(r, m, topic),
                    reliable,
                )
            if not check_torques:
                continue
            self.create_subscription(JointState, f"/{r}/effort_command", lambda m, r=r: self._on_effort(r, m), deep)
            self.create_subscription(
                DiagnosticArray, f"/{r}/feasibility", lambda m, r=r: self._on_feasibility(r, m), reliable
            )
            self.create_subscription(
                DiagnosticArray,
                f"/{r}/trajectory_status",
                lambda m, r=r: self._on_trajectory_status(r, m),
                status_qos(),
            )

    # --- warnings ----------------------------------------------------------------------------
    def _reject(self, topic: str, err) -> None:
        field = getattr(err, "field", "message")
        self.rejected[f"{topic}: {field}"] += 1
        self._warn(f"{topic}:{field}", f"rejected {topic}: {err}")

    # --- inputs ------------------------------------------------------------------------------
    def _stamp(self, stamp) -> int:
        """``stamp`` in ns; RefereeInputError when it is more than max_future ahead of the
        referee's clock (volley_common.stamps: it must not become the latest time)."""
        t = stamp_ns(stamp)
        if (why := self.future.check(t)) is not None:
            raise RefereeInputError("header.stamp", why)
        return t

    @property
    def last_gt_ns(self) -> int | None:
        """The stamp of the newest ground truth of the first puck (of any puck before the first
        puck's is heard): the score's stamp."""
        first = self.last_gt[self.pucks[0]]
        if first is not None:
            return first
        return max((t for t in self.last_gt.values() if t is not None), default=None)

    @quiet_at_shutdown
    def _on_ground_truth(self, puck: str, msg: Odometry) -> None:
        topic = f"/sim/{puck}/ground_truth"
        try:
            if msg.header.frame_id != "table":
                raise RefereeInputError("header.frame_id", f"{msg.header.frame_id!r}, expected 'table'")
            if msg.child_frame_id not in ("", puck):
                raise RefereeInputError("child_frame_id", f"{msg.child_frame_id!r}, expected {puck!r}")
            p, v = msg.pose.pose.position, msg.twist.twist.linear
            if not all(math.isfinite(a) for a in (p.x, p.y)):
                raise RefereeInputError("pose.pose.position", "contains NaN or inf")
            if not all(math.isfinite(a) for a in (v.x, v.y)):
                raise RefereeInputError("twist.twist.linear", "contains NaN or inf")
            t = self._stamp(msg.header.stamp)
            last = self.last_gt[puck]
            if last is not None and t <= last:
                self.reversals[puck] += 1
                if self.reversals[puck] < self.p["time_reversal_resync"]:
                    raise RefereeInputError("header.stamp", f"time reversal: {t / 1e9:.3f} s after {last / 1e9:.3f} s")
                self.get_logger().warning(
                    f"{self.reversals[puck]} time-reversed ground-truth messages on {topic}: "
                    f"the sim restarted? following the new time line from {t / 1e9:.3f} s"
                )
                self.ref.restart_time()  # every puck's game and the torque check
                self.next_score_ns = 0
                for n in self.pucks:
                    self.last_gt[n] = None
                    self.reversals[n] = 0
            self.reversals[puck] = 0
            self.ref.add_puck(t * 1e-9, p.x, p.y, v.x, v.y, puck=puck)
        except RefereeInputError as err:
            self._reject(topic, err)
            return
        self.last_gt[puck] = t
        self._after_input(t)

    @quiet_at_shutdown
    def _on_joint_state(self, robot: str, msg: JointState) -> None:
        topic = f"/{robot}/joint_states"
        try:
            names, want = list(msg.name), self.joints[robot]
            if sorted(names) != sorted(want):
                raise RefereeInputError("name", f"expected {want}, got {names}")
            if len(msg.position) != len(names):
                raise RefereeInputError("position", f"{len(msg.position)} values for {len(names)} names")
            if len(msg.velocity) != len(names):
                raise RefereeInputError("velocity", f"{len(msg.velocity)} values for {len(names)} names")
            order = [names.index(n) for n in want]
            q = [msg.position[i] for i in order]
            qd = [msg.velocity[i] for i in order]
            if not all(math.isfinite(a) for a in q):
                raise RefereeInputError("position", "contains NaN or inf")
            if not all(math.isfinite(a) for a in qd):
                raise RefereeInputError("velocity", "contains NaN or inf")
            t = self._stamp(msg.header.stamp) * 1e-9
        except RefereeInputError as err:
            self._reject(topic, err)
            return
        self.ref.add_paddle(robot, t, q, qd)
        # the torque the sim applied over the step before (optional: effort may be empty)
        if len(msg.effort):
            tau = [msg.effort[i] for i in order] if len(msg.effort) == len(names) else None
            if tau is None or not all(math.isfinite(a) for a in tau):
                self._reject(
                    topic,
                    RefereeInputError(
                        "effort",
                        f"{len(msg.effort)} values for {len(names)} names, or NaN/inf: not used "
                        "for the held-step check (the positions are)",
                    ),
                )
                return
            self.ref.add_applied(robot, t, tau)

    @quiet_at_shutdown
    def _on_set_state(self, puck: str, msg: Odometry) -> None:
        topic = f"/sim/{puck}/set_state"
        try:
            if msg.header.frame_id not in ("", "table"):
                raise RefereeInputError("header.frame_id", f"{msg.header.frame_id!r}, expected 'table'")
            if msg.child_frame_id not in ("", puck):
                raise RefereeInputError("child_frame_id", f"{msg.child_frame_id!r}, expected {puck!r}")
            p, v, w = msg.pose.pose.position, msg.twist.twist.linear, msg.twist.twist.angular
            if not all(math.isfinite(a) for a in (p.x, p.y)):
                raise RefereeInputError("pose.pose.position", "contains NaN or inf")
            if not all(math.isfinite(a) for a in (v.x, v.y, w.z)):
                raise RefereeInputError("twist.twist", "contains NaN or inf")
            t = self._stamp(msg.header.stamp)
        except RefereeInputError as err:
            self._reject(topic, err)
            return
        self.ref.add_set_state(t * 1e-9 if t else math.nan, p.x, p.y, v.x, v.y, w.z, puck=puck)
        self.accepted["set_state"] += 1

    @quiet_at_shutdown
    def _on_hit_request(self, robot: str, msg: MultiDOFJointTrajectory, topic: str) -> None:
        try:
            req = from_msg(msg, robot)
            self._stamp(msg.header.stamp)
        except (HitRequestError, RefereeInputError) as err:
            self._reject(topic, err)
            return
        self.ref.add_hit_request(req)
        self.accepted["hit_request"] += 1

    @quiet_at_shutdown
    def _on_effort(self, robot: str, msg: JointState) -> None:
        topic = f"/{robot}/effort_command"
        try:
            names, want = list(msg.name), self.joints[robot]
            if sorted(names) != sorted(want):
                raise RefereeInputError("name", f"expected {want}, got {names}")
            if len(msg.effort) != len(names):
                raise RefereeInputError("effort", f"{len(msg.effort)} values for {len(names)} names")
            tau = [msg.effort[names.index(n)] for n in want]
            if not all(math.isfinite(a) for a in tau):
                raise RefereeInputError("effort", "contains NaN or inf")
            self.ref.add_effort(robot, self._stamp(msg.header.stamp) * 1e-9, tau)
        except RefereeInputError as err:
            self._reject(topic, err)
            return
        self._drain()

    @quiet_at_shutdown
    def _on_feasibility(self, robot: str, msg: DiagnosticArray) -> None:
        topic = f"/{robot}/feasibility"
        name = f"{robot}/deformation_planner"
        statuses = [s for s in msg.status if s.name == name]
        if not statuses:
            self._reject(
                topic,
                RefereeInputError("status.name", f"no status named {name!r} (got {[s.name for s in msg.status]})"),
            )
            return
        for st in statuses:
            values = {}
            for kv in st.values:
                values[kv.key] = kv.value
            try:
                rec = parse_feasibility(robot, values)
                self.ref.add_feasibility(rec)
            except RefereeInputError as err:
                self._reject(topic, RefereeInputError(f"values[{err.field}]", err.problem))
                continue
            self.accepted["feasibility"] += 1

    @quiet_at_shutdown
    def _on_trajectory_status(self, robot: str, msg: DiagnosticArray) -> None:
        topic = f"/{robot}/trajectory_status"
        for st in msg.status:
            try:
                a = parse_status({kv.key: kv.value for kv in st.values})
                received = None if a.received_at_ns is None else a.received_at_ns * 1e-9
                self.ref.add_trajectory_status(robot, a.start_ns * 1e-9, a.accepted, received, a.synchronised)
            except TrajectoryStatusError as err:
                self._reject(topic, RefereeInputError(f"values[{err.field}]", err.problem))
                continue
            except RefereeInputError as err:
                self._reject(topic, err)
                continue
            self.accepted["trajectory_status"] += 1

    # --- outputs -----------------------------------------------------------------------------
    def _after_input(self, t_ns: int) -> None:
        published = self._drain()
        if not published and t_ns >= self.next_score_ns:
            self.publish_score()
        if t_ns >= self.next_score_ns:
            self.next_score_ns = t_ns + self.score_period_ns

    def _drain(self) -> bool:
        events = self.ref.poll_events()
        for ev in events:
            self._log_event(ev)
        if events:
            self.publish_score()
        return bool(events)

    def _log_event(self, ev) -> None:
        log = self.get_logger()
        self.last_event = f"{ev.kind} {ev.robot or ''} t={ev.t:.3f}".replace("  ", " ")
        if ev.kind == "hit_report":
            if not self.p["log_hits"]:
                return
            d = ev.data
            text = (
                f"hit_report {ev.robot} t={ev.t:.3f} s: contact {1e3 * d['contact_duration']:.0f} ms, "
                f"puck {math.hypot(*d['v_before']):.2f} -> {d['speed_out']:.2f} m/s"
            )
            if d.get("request") is None:
                text += ", no matching hit request"
            else:
                text += f", request t_hit={d['request']['t_hit']:.3f} s"
                if "at_closest" in d:
                    c = d["at_closest"]
                    text += (
                        f", closest approach {c['position_error_mm']:.1f} mm at t-t_hit="
                        f"{d['timing_error_ms']:+.1f} ms (phi {c['orientation_error']:+.3f} rad, "
                        f"v {c['velocity_error']:.3f} m/s)"
                    )
                if "at_contact" in d:
                    text += f", at contact {d['at_contact']['position_error_mm']:.1f} mm"
            log.info(text)
        elif ev.kind == "torque_violation":
            d = ev.data
            log.error(
                f"torque outside its certified bound: {ev.robot} joint {d['joint']} t={ev.t:.3f} s "
                f"tau={d['tau']:.4f} Nm not in [{d['lo']:.4f}, {d['hi']:.4f}] (plan {d['plan_id']}, "
                f"interval {d['interval']}); further violations of this plan are counted only"
            )
        else:
            log.info(str(ev))

    def score_array(self) -> DiagnosticArray:
        s = self.ref.score()
        violations = sum(s[f"torque_violations/{r}"] for r in self.robots)
        level = (
            DiagnosticStatus.ERROR if violations else (DiagnosticStatus.WARN if self.rejected else DiagnosticStatus.OK)
        )
        msg = (
            f"throws {s['throws']}, rallies {s['rallies_ended']}, "
            f"rally length {s['rally_length'] if s['rally_active'] else s['last_rally_length']}"
            f" (max {s['max_rally_length']})"
            + (
                f", juggle {s['juggle/hits_in_a_row']} hits in a row (max {s['juggle/max_hits_in_a_row']})"
                if len(self.pucks) > 1
                else ""
            )
            + (f", {violations} torque violations" if violations else "")
            + (" (rejected input present)" if self.rejected else "")
        )
        values = [
            KeyValue(
                key=k, value=(f"{v:.6g}" if isinstance(v, float) else str(v).lower() if isinstance(v, bool) else str(v))
            )
            for k, v in s.items()
        ]
        values.append(KeyValue(key="last_event", value=self.last_event))
        values += [KeyValue(key=f"rejected/{k}", value=str(n)) for k, n in sorted(self.rejected.items())]
        arr = DiagnosticArray(
            status=[
                DiagnosticStatus(level=level, name="referee", hardware_id="volley_cell", message=msg, values=values)
            ]
        )
        if self.last_gt_ns is not None:
            _set_stamp(arr.header.stamp, self.last_gt_ns)
        return arr

    def publish_score(self) -> None:
        self.pub_score.publish(self.score_array())

    def final_diagnostics(self) -> None:
        self.publish_score()

    def write_summary(self) -> dict:
        """Finish the referee and write the JSON file: once (later calls return the same
        summary), atomically (a temporary file in the same directory renamed over the target,
        so a reader never sees half a file)."""
        if self._summary is not None:
            return self._summary
        summ = self.ref.finish()
        for ev in self.ref.poll_events():  # what finishing settled (last hits, torque samples)
            try:
                self._log_event(ev)
            except Exception:  # noqa: BLE001 - logging after the context went down
                pass
        summ = dict(
            summ,
            node={
                "rejected": dict(self.rejected),
                "accepted": dict(self.accepted),
                "wall_time": time.monotonic() - self.wall_start,
                "parameters": {k: v for k, v in self.p.items()},
            },
        )
        self._summary = summ
        path = self.p["summary_file"]
        if path:
            path = os.path.abspath(os.path.expanduser(path))
            os.makedirs(os.path.dirname(path), exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=".referee-", suffix=".json", dir=os.path.dirname(path))
            try:
                with os.fdopen(fd, "w", encoding="utf-8") as f:
                    json.dump(_jsonable(summ), f, indent=1, allow_nan=False)
                    f.write("\n")
                    f.flush()
                    os.fsync(f.fileno())
                mask = os.umask(0)
                os.umask(mask)
                os.chmod(tmp, 0o666 & ~mask)  # mkstemp makes it 0600; a summary is for everybody
                os.replace(tmp, path)
            except BaseException:
                if os.path.exists(tmp):
                    os.unlink(tmp)
                raise
            self.summary_path = path
        return summ

    def summary(self) -> str:
        try:
            summ = self.write_summary()
            where = f", written to {self.summary_path}" if self.summary_path else ""
        except OSError as err:
            summ = self._summary or self.ref.finish()
            where = f", summary file NOT written: {err}"
        s = summ["score"]
        per = ", ".join(
            f"{r}: {s[f'hits/{r}']} hits {s[f'returns/{r}']} returns {s[f'net_faults/{r}']} net faults "
            f"{s[f'outs/{r}']} outs, torque {s[f'torque_violations/{r}']}/{s[f'torque_checked/{r}']} "
            f"outside bounds"
            for r in self.robots
        )
        juggle = ""
        if len(self.pucks) > 1:
            j = summ["juggle"]
            others = "; ".join(
                f"{n}: {s[f'{n}/throws']} throws, {s[f'{n}/rallies_ended']} rallies (max length "
                f"{s[f'{n}/max_rally_length']}), hits " + ", ".join(f"{r} {s[f'{n}/hits/{r}']}" for r in self.robots)
                for n in self.pucks[1:]
            )
            juggle = (
                f"; juggle ({len(self.pucks)} pucks): {j['hits']} hits, max {j['max_hits_in_a_row']} in a row "
                f"(now {j['hits_in_a_row']}), {len(j['faults'])} faults; {others}"
            )
        holds = sum(p["counts"]["set_state_holds"] for p in summ["pucks"].values())
        late = sum(p["counts"]["late_set_states"] for p in summ["pucks"].values())
        held = f"; {holds} teleports held for a late set_state, {late} of them explained by one" if holds else ""
        waits = "; ".join(
            f"{r} waited for ground truth {t['waited_ground_truth_max']:.3f} s, joint states "
            f"{t['waited_joint_states_max']:.3f} s, {t['checked_before_heard']} checked before they came, "
            f"{t['plans_heard_after_check']} plans heard after the check"
            for r, t in summ["torque"].items()
            if t["waited_ground_truth_max"] > 0.05
            or t["waited_joint_states_max"] > 0.05
            or t["checked_before_heard"]
            or t["plans_heard_after_check"]
        )
        waits = f"; torque check: {waits}" if waits else ""
        return (
            f"summary: {s['throws']} throws, {s['rallies_ended']} rallies (max length {s['max_rally_length']}) "
            f"up to t={summ['t_end']:.3f} s sim time; {per}{juggle}{held}{waits}; "
            f"rejected={dict(self.rejected) or 0}{where}"
        )


def main(args=None) -> int:
    return run_node(RefereeNode, "referee", args)


if __name__ == "__main__":
    raise SystemExit(main())

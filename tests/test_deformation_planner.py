"""deformation_planner in the cell (issue #6): real processes in lockstep — the MuJoCo sim,
the CT+PD controllers and the planner of the left arm; the probe plays the hit strategy.

The paper's example hit (Sec. V-D) is requested 0.5 s ahead: a trajectory is published, the
feasibility verdict says execute with margins and certified torque bounds, the paddle (forward
kinematics of the measured joint states) is at the hit pose at t_h, and the commanded efforts
stay inside the published bounds. A request updated mid-motion re-deforms the running plan
(a second trajectory the controller accepts); an infeasible request stops with reasons and no
trajectory; a malformed one is rejected with a warning naming the field and counted.
"""

from __future__ import annotations

import json
import math
import threading
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from volley_bringup import cells
from volley_description import joint_names, load_cell
from volley_common.hit_request import HitRequest, to_msg
from volley_planner.algorithm1.certify import HOLD_EDGES
from volley_planner.database.optimal_motion import PAPER_HIT, PAPER_HIT_VELOCITY

pytestmark = pytest.mark.timeout(120)

RELIABLE = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
ROBOT = "left"
CELL = load_cell()
LEAD = 0.9


def ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class Probe:
    """Joint states and effort commands of the arm by stamp, the planner's outputs."""

    def __init__(self, node):
        self.lock = threading.Lock()
        self.q, self.effort, self.error = {}, {}, {}
        self.latest = 0
        self.trajectories, self.feasibility, self.diagnostics = [], [], {}
        self.planner_sim_time = 0
        node.create_subscription(JointState, f"/{ROBOT}/joint_states", self._on_state, RELIABLE)
        node.create_subscription(JointState, f"/{ROBOT}/effort_command", self._on_effort, RELIABLE)
        node.create_subscription(JointState, f"/{ROBOT}/tracking_error", self._on_error, RELIABLE)
        node.create_subscription(
            JointTrajectory, f"/{ROBOT}/joint_trajectory", lambda m: self._append(self.trajectories, m), RELIABLE
        )
        node.create_subscription(
            DiagnosticArray, f"/{ROBOT}/feasibility", lambda m: self._append(self.feasibility, m), RELIABLE
        )
        node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, RELIABLE)
        self.pub = node.create_publisher(MultiDOFJointTrajectory, f"/{ROBOT}/hit_request", RELIABLE)
        self.node = node

    def _append(self, lst, m):
        with self.lock:
            lst.append(m)

    def _on_state(self, m):
        with self.lock:
            t = ns(m.header.stamp)
            self.q[t] = np.array(m.position)
            self.latest = max(self.latest, t)

    def _on_effort(self, m):
        with self.lock:
            self.effort[ns(m.header.stamp)] = np.array(m.effort)

    def _on_error(self, m):
        with self.lock:
            self.error[ns(m.header.stamp)] = (np.array(m.position), np.array(m.velocity))

    def _on_diag(self, m):
        for st in m.status:
            with self.lock:
                self.diagnostics[st.name] = {kv.key: kv.value for kv in st.values}
                if st.name == f"{ROBOT}/deformation_planner":
                    self.planner_sim_time = ns(m.header.stamp)

    def wait(self, what, timeout=30.0, why=""):
        deadline = time.monotonic() + timeout
        while not what():
            assert time.monotonic() < deadline, f"timed out waiting for {why} (sim at {self.latest / 1e9:.3f} s)"
            time.sleep(0.01)

    def wait_sim(self, t_ns, timeout=30.0):
        self.wait(lambda: self.latest >= t_ns, timeout, f"sim time {t_ns / 1e9:.3f} s")

    def request(self, t_request_ns, t_hit_ns, hit=PAPER_HIT, velocity=PAPER_HIT_VELOCITY):
        req = HitRequest(
            ROBOT, t_request_ns * 1e-9, t_hit_ns * 1e-9, np.asarray(hit, float), np.asarray(velocity, float)
        )
        msg = to_msg(req)
        self.pub.publish(msg)
        return msg

    def verdict(self, i):
        st = self.feasibility[i].status[0]
        return st, {kv.key: kv.value for kv in st.values}


def start(ros_graph, both_controllers=True):
    sim = cells.sim_node()
    sim.parameters.update({"max_sim_time": 12.0, "lockstep_timeout": 1.0})
    if not both_controllers:
        sim.parameters["robots"] = [ROBOT]
    # Two shared cores run the sim, the controllers and the planner here: a budget well above
    # Algorithm 1's ~5 ms on an idle core, so that the test checks the behaviour, not the load.
    planner = cells.cell_node(
        "volley_planner",
        "deformation_planner",
        "deformation_planner",
        ROBOT,
        "deformation_planner.yaml",
        parameters={"compute_budget": 0.25},
    )
    probe = Probe(ros_graph.node)
    ros_graph.start([sim, *cells.controller_nodes(cells.ROBOTS if both_controllers else [ROBOT]), planner])
    ros_graph.wait_for_topics(
        [f"/{ROBOT}/joint_states", f"/{ROBOT}/feasibility", f"/{ROBOT}/joint_trajectory"], timeout=60
    )
    probe.wait(lambda: ros_graph.node.count_subscribers(f"/{ROBOT}/hit_request") > 0, 30, "the planner")
    probe.wait(lambda: probe.latest > 0, 30, "joint states")
    # the planner reports its counters every second, stamped with its sim time: it has /clock
    probe.wait(lambda: probe.planner_sim_time > 0, 30, "the planner's sim time")
    # Both ends of planner -> controller matched (DDS matches writer and reader separately):
    # in two loaded CI runs plan 1, published 1.3 and 2.3 s after the planner started, never
    # reached the controller, while the probe heard it.
    probe.wait(
        lambda: _diag_int(probe, f"{ROBOT}/ct_pd_controller", "trajectory_publishers") >= 1,
        30,
        "the controller's joint_trajectory reader to match the planner",
    )
    probe.wait(
        lambda: _diag_int(probe, f"{ROBOT}/deformation_planner", "trajectory_subscribers") >= 2,
        30,
        "the planner's joint_trajectory writer to match the controller and the probe",
    )
    time.sleep(0.3)  # the planner's other publishers matched the probe's subscriptions
    return probe


def _diag_int(probe, name: str, key: str) -> int:
    with probe.lock:
        return int(probe.diagnostics.get(name, {}).get(key, 0))


def check_efforts_inside_bounds(probe, plans):
    """Every effort command stamped in a plan's [t_start, t_final) is inside that plan's
    certified interval of the commanded torque; ``plans``: (start_ns, end_ns, bounds dict)."""
    worst = -math.inf
    n = 0
    with probe.lock:
        efforts = dict(sorted(probe.effort.items()))
        errors = dict(probe.error)
    outside = []
    for i, (start_ns, end_ns, b) in enumerate(plans):
        t_edges = np.array(b["t"])
        lo, hi = np.array(b["lo"]), np.array(b["hi"])
        for t, tau in efforts.items():
            if not start_ns <= t < end_ns:
                continue
            # A stamp on an edge belongs to the interval that starts there, as in the referee
            # (TIME_EPS): the 1 ms sample there is the next piece's. That matters at t_hit, where
            # the motion's acceleration jumps when its two phases were re-timed apart (the
            # torque stepped from (1.45, 2.14, -0.19) to (-6.85, -1.64, -0.75) Nm). The edge, a
            # JSON float, lies up to an ulp either side of the integer-ns stamp: without the
            # 1 ns, a clean-clone run compared the sample at t_hit with the interval before.
            k = min(max(int(np.searchsorted(t_edges, t * 1e-9 + 1e-9, side="right")) - 1, 0), len(lo) - 1)
            excess = np.maximum(lo[k] - tau, tau - hi[k]).max()
            worst = max(worst, excess)
            if excess > 0:
                outside.append((excess, t, i, k, tau, lo[k], hi[k]))
            n += 1
    if outside:
        # the whole story of a miss, for a run that cannot be repeated: every sample outside,
        # and around the worst one the efforts, the bounds and the controller's tracking error
        ex, t_w, i_w, k_w, *_ = max(outside, key=lambda o: o[0])
        lines = [
            f"{len(outside)} of {n} effort samples outside their plan's certified bounds, worst "
            f"{ex:.3f} Nm at t={t_w / 1e9:.4f} s (plan {i_w + 1}, interval {k_w}); plans (start, end) "
            f"{[(s_ / 1e9, e_ / 1e9) for s_, e_, _ in plans]}; interval edges near it "
            f"{np.array(plans[i_w][2]['t'])[max(k_w - 2, 0) : k_w + 3]}"
        ]
        lines += [
            f"  t={t / 1e9:.4f} plan {i + 1} interval {k} effort {np.round(tau, 3)} bounds "
            f"[{np.round(lo, 3)}, {np.round(hi, 3)}] excess {e:.3f}"
            for e, t, i, k, tau, lo, hi in outside[:40]
        ]
        for t in sorted(efforts):
            if abs(t - t_w) <= 5_000_000:
                e = errors.get(t)
                lines.append(
                    f"  t={t / 1e9:.4f} effort {np.round(efforts[t], 3)} tracking error "
                    + (f"e {np.round(e[0] * 1e3, 3)} mrad, ed {np.round(e[1] * 1e3, 2)} mrad/s" if e else "-")
                )
        raise AssertionError("\n".join(lines))
    return n, worst


def test_hit_request_executes_hits_the_pose_and_redeforms_mid_motion(ros_graph):
    probe = start(ros_graph)
    t_req = probe.latest
    t_hit = t_req + int(LEAD * 1e9)
    probe.request(t_req, t_hit)
    probe.wait(lambda: len(probe.feasibility) >= 1, 10, "a feasibility verdict")
    st, v = probe.verdict(0)
    assert v["verdict"] == "execute", st.message
    assert st.level == DiagnosticStatus.OK and st.name == f"{ROBOT}/deformation_planner" and st.hardware_id == ROBOT
    assert v["motion_id"] == "paper_example" and v["bound_method"] == "analytic" and v["plan_id"] == "1"
    assert all(m > 0 for m in json.loads(v["min_margin"])) and json.loads(v["reasons"]) == []
    assert float(v["t_hit"]) == pytest.approx(t_hit * 1e-9, abs=1e-9)
    probe.wait(lambda: len(probe.trajectories) >= 1, 5, "the trajectory")
    first = probe.trajectories[0]
    start1 = ns(first.header.stamp)
    assert start1 == pytest.approx(float(v["t_start"]) * 1e9, abs=2)
    assert start1 > t_req and t_hit - start1 in [ns(p.time_from_start) for p in first.points]
    bounds1 = json.loads(v["bounds"])

    # mid-motion: the hit moves 1.4 cm (the strategy's prediction improved). 50 ms into the
    # 450 ms swing: with the 250 ms budget the new plan starts ~150 ms before the hit, room for
    # the sim to run on while the request travels. At 100 ms in it started 87-100 ms before the
    # hit, and in one clean-clone run the planner heard the update 67 ms of sim time late: it
    # would have started 33 ms before the hit, needing 76 Nm on joint 1 (infeasible).
    t_upd = start1 + 50_000_000
    probe.wait_sim(t_upd)
    moved = np.add(PAPER_HIT, (0.01, -0.01, 0.0))
    probe.request(probe.latest, t_hit, hit=moved)
    probe.wait(lambda: len(probe.feasibility) >= 2 and len(probe.trajectories) >= 2, 10, "the re-deformed plan")
    st2, v2 = probe.verdict(1)
    assert v2["verdict"] == "execute", st2.message
    second = probe.trajectories[1]
    start2, t_final2 = ns(second.header.stamp), int(round(float(v2["t_final"]) * 1e9))
    assert t_upd < start2 < t_hit
    bounds2 = json.loads(v2["bounds"])
    # at rest the arm was (nearly) on its reference; 50 ms into the swing it is off by the 1 kHz
    # loop's own error, which the running plan predicts (sampled_loop_error, the default): the
    # re-deformation is certified from that prediction -- its published e, ė bounds are not zero
    # from its first interval on -- and inherits only what the prediction leaves unexplained
    at_rest = json.loads(v["initial_error"])
    assert at_rest is None or max(at_rest["e"] + at_rest["ed"]) < 1e-3, v["initial_error"]
    inherited = json.loads(v2["initial_error"])
    assert inherited is None or (
        len(inherited["e"]) == len(inherited["ed"]) == 3
        and all(math.isfinite(x) and x >= 0 for x in inherited["e"] + inherited["ed"])
    ), v2["initial_error"]
    assert max(bounds2["e"][0]) > 1e-5 and max(bounds2["ed"][0]) > 1e-4, (bounds2["e"][0], bounds2["ed"][0])

    probe.wait_sim(t_final2 + 50_000_000)
    with probe.lock:
        q_hit = probe.q[t_hit]
    x = CELL.kinematics().forward(q_hit)
    err_mm = 1e3 * np.linalg.norm(x[:2] - moved[:2])
    print(f"\npaddle at t_h: {err_mm:.3f} mm from the re-planned hit point, angle error {x[2] - moved[2]:.2e} rad")
    assert err_mm < 3.0 and abs(x[2] - moved[2]) < 0.01
    n, worst = check_efforts_inside_bounds(probe, [(start1, start2, bounds1), (start2, t_final2, bounds2)])
    print(f"{n} effort commands inside the published bounds (closest {-worst:.3f} Nm from a bound)")
    # The probe's 1 kHz subscription loses samples when it is starved (the controller's
    # reliable writer keeps 10): 675 of 973 were heard in one loaded CI run. Every command it
    # heard is checked above; it must have heard most of the motion.
    expected = (t_final2 - start1) // 1_000_000 - 2
    assert n >= expected // 2, f"only {n} of {expected} effort commands of the motion heard"
    out = "\n".join(ros_graph.group.output(f"{ROBOT}/ct_pd_controller"))
    assert out.count("accepted trajectory") == 2 and "rejected joint_trajectory" not in out, out
    with probe.lock:
        q_end = probe.q[probe.latest]
    np.testing.assert_allclose(q_end, CELL.rest_q(ROBOT), atol=2e-3)  # back at rest


def test_infeasible_request_stops_and_malformed_one_is_rejected(ros_graph):
    probe = start(ros_graph, both_controllers=False)
    t_req = probe.latest
    probe.request(t_req, t_req + int(LEAD * 1e9), velocity=(-8.0, 0.0, 0.0))  # far too fast
    probe.wait(lambda: len(probe.feasibility) >= 1, 10, "a feasibility verdict")
    st, v = probe.verdict(0)
    assert v["verdict"] == "stop" and st.level == DiagnosticStatus.WARN and "bounds" not in v
    reasons = json.loads(v["reasons"])
    assert reasons and all(isinstance(r, str) and r for r in reasons) and st.message.startswith("stop")

    t = probe.latest * 1e-9
    bad = to_msg(HitRequest(ROBOT, t, t + LEAD, np.asarray(PAPER_HIT), np.asarray(PAPER_HIT_VELOCITY)))
    bad.joint_names = ["wrist"]
    probe.pub.publish(bad)
    stale = to_msg(HitRequest(ROBOT, t - 1.0, t - 0.5, np.asarray(PAPER_HIT), np.asarray(PAPER_HIT_VELOCITY)))
    probe.pub.publish(stale)
    name = f"{ROBOT}/deformation_planner"
    probe.wait(
        lambda: probe.diagnostics.get(name, {}).get("rejected/joint_names") == "1" and len(probe.feasibility) >= 2,
        10,
        "the rejection counted on /diagnostics",
    )
    st2, v2 = probe.verdict(1)
    assert v2["verdict"] == "stop" and "stale" in json.loads(v2["reasons"])[0]
    time.sleep(0.5)
    assert len(probe.trajectories) == 0, "an infeasible or stale request published a trajectory"
    # the log reaches us through the process's pipe: on a loaded machine a line can lag
    for text in ("rejected hit_request: joint_names", "stopped (infeasible)", "stopped (stale)"):
        assert ros_graph.group.wait_for_output(f"{ROBOT}/deformation_planner", text, 10), text
    reports = ros_graph.group.stop()
    assert all(r.clean and r.returncode == 0 for r in reports), reports
    text = "\n".join(ros_graph.group.output(f"{ROBOT}/deformation_planner"))
    assert "Traceback" not in text and "summary: 2 requests" in text


def test_a_malformed_tracking_error_is_rejected_with_the_field_named():
    """What the node does with each tracking_error it reads for a plan (no processes): a bad one
    is rejected naming the field (the node counts and warns, and keeps the last good one)."""
    from sensor_msgs.msg import JointState
    from volley_planner.deformation_planner_node import tracking_error_from_msg

    joints = [f"{ROBOT}_joint_{i}" for i in (1, 2, 3)]

    def msg(names=joints, e=(1e-3, 2e-3, 3e-3), ed=(0.01, 0.02, 0.03)):
        m = JointState(name=list(names), position=list(e), velocity=list(ed))
        m.header.stamp.sec, m.header.stamp.nanosec = 12, 500_000_000
        return m

    ok = tracking_error_from_msg(msg(names=joints[::-1], e=(3e-3, 2e-3, 1e-3), ed=(0.03, 0.02, 0.01)), joints)
    assert ok.t == 12.5 and ok.e == [1e-3, 2e-3, 3e-3] and ok.ed == [0.01, 0.02, 0.03]  # by name
    with pytest.raises(ValueError, match=r"name: \['left_joint_3'\] missing"):
        tracking_error_from_msg(msg(names=joints[:2] + ["wrist"]), joints)
    with pytest.raises(ValueError, match="position/velocity: 2/3 values for 3 names"):
        tracking_error_from_msg(msg(e=(0.0, 0.0)), joints)
    with pytest.raises(ValueError, match="NaN or inf"):
        tracking_error_from_msg(msg(ed=(0.0, float("nan"), 0.0)), joints)


@pytest.mark.parametrize(
    "params, expect",
    [
        ({"disturbance_torque": [0.01], "bound_method": "mixed"}, "warning"),
        ({"disturbance_torque": [0.01], "bound_method": "analytic"}, "quiet"),
        ({"bound_method": "fast"}, "fatal"),
        ({"return_duration_scales": [1.0, 3.0]}, "fatal"),
    ],
)
def test_bound_method_and_disturbance_parameters(ros_graph, params, expect):
    """A bound method that does not exist, or a return scale outside [0.5, 2]: FATAL naming the
    parameter, exit code 2. An assumed disturbance with mixed bounds starts but warns that they
    certify no plan there (bench/disturbance_methods.py); with analytic bounds it does not warn."""
    node = cells.cell_node(
        "volley_planner",
        "deformation_planner",
        "deformation_planner",
        ROBOT,
        "deformation_planner.yaml",
        parameters=params,
    )
    ros_graph.start([node])
    label = node.label
    deadline = time.monotonic() + 60
    while True:
        out = "\n".join(ros_graph.group.output(label))
        if ros_graph.group.poll()[label] is not None or "waiting for" in out:
            break
        assert time.monotonic() < deadline, f"the planner neither started nor exited with {params}:\n{out}"
        time.sleep(0.1)
    assert "Traceback" not in out
    if expect == "fatal":
        deadline = time.monotonic() + 10
        while ros_graph.group.poll()[label] is None:
            assert time.monotonic() < deadline, f"the planner kept running with {params}"
            time.sleep(0.05)
        out = "\n".join(ros_graph.group.output(label))
        assert ros_graph.group.poll()[label] == 2 and "FATAL" in out and next(iter(params)) in out, out
        return
    warned = "with mixed bounds" in out and "bound_method:=analytic" in out
    assert warned == (expect == "warning"), out
    reports = ros_graph.group.stop()
    assert all(r.clean and r.returncode == 0 for r in reports), reports


def test_a_request_waits_for_the_answer_to_the_active_plan_and_a_refusal_redeforms_from_the_plan_before(ros_graph):
    """The planner's side of /<robot>/trajectory_status, across processes, with the probe as
    the controller (it publishes /clock, so sim time stands still while the planner works):
    plan 1 is accepted; plan 2, a re-deformation mid-swing, gets no answer yet; the request
    that comes meanwhile waits for it (no trajectory, a log line, plans/held on
    /diagnostics); when plan 2 is refused, the waiting request is planned from plan 1, and
    the controller's own splice check (volley_control.reference) takes it."""
    from rosgraph_msgs.msg import Clock

    from volley_control.reference import Reference, build_trajectory, hold
    from volley_common.trajectory_status import status_qos, status_values

    planner = cells.cell_node(
        "volley_planner",
        "deformation_planner",
        "deformation_planner",
        ROBOT,
        "deformation_planner.yaml",
        parameters={"compute_budget": 0.1},
    )
    probe = Probe(ros_graph.node)
    pub_clock = ros_graph.node.create_publisher(Clock, "/clock", RELIABLE)
    pub_status = ros_graph.node.create_publisher(DiagnosticArray, f"/{ROBOT}/trajectory_status", status_qos())
    ros_graph.start([planner])

    def clock(t_ns):
        c = Clock()
        c.clock.sec, c.clock.nanosec = divmod(int(t_ns), 1_000_000_000)
        pub_clock.publish(c)

    def answer(traj, accepted):
        st = DiagnosticStatus(
            name=f"{ROBOT}/ct_pd_controller",
            values=[
                KeyValue(key=k, value=v)
                for k, v in status_values(
                    ns(traj.header.stamp),
                    len(traj.points),
                    None,
                    "" if accepted else "header.stamp",
                    "" if accepted else "starts 46.4 ms in the past",
                )
            ],
        )
        pub_status.publish(DiagnosticArray(status=[st]))

    def as_reference(traj):  # the controller's own reading of the message
        return build_trajectory(
            joint_names(ROBOT),
            traj.joint_names,
            ns(traj.header.stamp),
            [ns(p.time_from_start) for p in traj.points],
            *([getattr(p, f) for p in traj.points] for f in ("positions", "velocities", "accelerations")),
        )

    t0 = 10_000_000_000
    probe.wait(
        lambda: (
            clock(t0),
            pub_clock.get_subscription_count() > 0
            and probe.pub.get_subscription_count() > 0
            and ros_graph.node.count_subscribers(f"/{ROBOT}/trajectory_status") > 0,
        )[1],
        60,
        "the planner's subscriptions",
    )
    probe.wait(lambda: (clock(t0), probe.planner_sim_time >= t0)[1], 30, "the planner's sim time")
    time.sleep(0.3)
    lead = int(LEAD * 1e9)
    probe.request(t0, t0 + lead)  # plan 1: from rest, swing at t_h - 0.45 s
    probe.wait(lambda: len(probe.trajectories) == 1, 30, "plan 1")
    plan1 = probe.trajectories[0]
    answer(plan1, True)
    ref = Reference(hold(CELL.rest_q(ROBOT)))
    ref.splice(as_reference(plan1), t0, 0.01, 0.1, 5_000_000)
    t1 = t0 + lead - 300_000_000  # mid-swing
    clock(t1)
    probe.wait(lambda: probe.planner_sim_time >= t1 or time.sleep(0.05), 10, "the planner at t1")
    probe.request(t1, t0 + lead, hit=np.add(PAPER_HIT, [0.03, 0.0, 0.0]))  # plan 2: re-deformed
    probe.wait(lambda: len(probe.trajectories) == 2, 30, "plan 2")
    plan2 = probe.trajectories[1]
    assert ns(plan2.header.stamp) > t1
    t2 = t1 + 10_000_000
    clock(t2)
    time.sleep(0.2)
    probe.request(t2, t0 + lead, hit=np.add(PAPER_HIT, [0.0, 0.03, 0.0]))  # waits for plan 2's answer
    name = f"{ROBOT}/deformation_planner"
    probe.wait(lambda: probe.diagnostics.get(name, {}).get("plans/held") == "1", 10, "plans/held = 1")
    time.sleep(0.5)
    assert len(probe.trajectories) == 2, "a request was deformed from a plan the controller had not answered"
    assert "waits for the controller's answer to plan 2" in "\n".join(ros_graph.group.output(name))
    answer(plan2, False)  # refused: the arm stays on plan 1
    probe.wait(lambda: len(probe.trajectories) == 3, 30, "plan 3 after the refusal")
    plan3 = probe.trajectories[2]
    ref.splice(as_reference(plan3), t2, 0.01, 0.1, 5_000_000)  # continues plan 1: no jump
    # deformed from plan 2 instead, it would jump (the unit test in test_online_planner shows it)
    out = "\n".join(ros_graph.group.output(name))
    assert "the controller refused plan 2" in out and "goes on with plan 1" in out
    reports = ros_graph.group.stop()
    assert all(r.clean and r.returncode == 0 for r in reports), reports
    text = "\n".join(ros_graph.group.output(name))
    assert "1 held for the controller's answer" in text and "1 refused by the controller" in text


def test_return_duration_scales_reach_algorithm1_and_a_slower_return_is_published(ros_graph):
    """``return_duration_scales`` across processes, with the probe as /clock: the juggling
    request of test_algorithm1's slower-return test (left robot, juggle database, from rest)
    fails with every stored return; with [1.0, 1.25] the node publishes juggle_high_8 returning
    1.25 x as long, says so on /feasibility (return_scale, t_final, the summary) and in its log."""
    from rosgraph_msgs.msg import Clock

    from volley_planner.database.motion_database import MotionDatabase

    planner = cells.cell_node(
        "volley_planner",
        "deformation_planner",
        "deformation_planner",
        ROBOT,
        "deformation_planner.yaml",
        parameters={"motion_database": "juggle", "return_duration_scales": [1.0, 1.25], "max_real_time_factor": 0.25},
    )
    probe = Probe(ros_graph.node)
    pub_clock = ros_graph.node.create_publisher(Clock, "/clock", RELIABLE)
    ros_graph.start([planner])

    def clock(t_ns):
        c = Clock()
        c.clock.sec, c.clock.nanosec = divmod(int(t_ns), 1_000_000_000)
        pub_clock.publish(c)

    t0 = 10_000_000_000
    probe.wait(
        lambda: (clock(t0), pub_clock.get_subscription_count() > 0 and probe.pub.get_subscription_count() > 0)[1],
        60,
        "the planner's subscriptions",
    )
    probe.wait(lambda: (clock(t0), probe.planner_sim_time >= t0)[1], 30, "the planner's sim time")
    t_hit = t0 + int(LEAD * 1e9)
    probe.request(t0, t_hit, hit=(1.086, 0.6685, 1.1348), velocity=(0.0365, 0.3681, 0.0))
    probe.wait(lambda: len(probe.feasibility) >= 1, 30, "the verdict")
    st, v = probe.verdict(0)
    assert v["verdict"] == "execute" and v["motion_id"] == "juggle_high_8" and v["return_scale"] == "1.25", st.message
    stored = next(m for m in MotionDatabase.load("juggle") if m.name == "juggle_high_8")
    assert float(v["t_final"]) - float(v["t_hit"]) == pytest.approx(1.25 * (stored.t_final - stored.t_hit), abs=1e-6)
    assert "juggle_high_8 (return x1.25)" in st.message
    probe.wait(lambda: len(probe.trajectories) >= 1, 10, "the trajectory")
    traj = probe.trajectories[0]
    assert ns(traj.header.stamp) + ns(traj.points[-1].time_from_start) == pytest.approx(
        float(v["t_final"]) * 1e9, abs=2
    )
    edges = json.loads(v["bounds"])["t"]  # the plan's intervals to t_final, then the hold's
    tf = float(v["t_final"])
    assert min(abs(e - tf) for e in edges) < 1e-9 and edges[-1] == pytest.approx(tf + HOLD_EDGES[-1], abs=1e-9)
    reports = ros_graph.group.stop()
    assert all(r.clean and r.returncode == 0 for r in reports), reports
    assert "execute juggle_high_8 (return x1.25)" in "\n".join(ros_graph.group.output(f"{ROBOT}/deformation_planner"))

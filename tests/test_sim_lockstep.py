"""air_table_sim in lockstep, driven by the test's probe node acting as both controllers
(issue #2, part 6). Real processes, real DDS on loopback, a domain per test."""

from __future__ import annotations

import math
import signal
import threading
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from volley_bringup import cells
from volley_description import joint_names, load_cell
from volley_common.node_runtime import command_qos

pytestmark = pytest.mark.timeout(120)

RELIABLE = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
ROBOTS = ("left", "right")


def ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class TwoControllers:
    """Answers every /<robot>/joint_states with a command carrying the state's stamp, as a
    lockstep controller must; ``torque[robot]`` sets what it sends, ``muted`` holds one robot's
    answer back while its publisher stays in the graph (a slow controller: ``unmute`` sends the
    answer to the state it holds), ``leave`` takes its
    publisher off the graph (a controller gone) and ``rejoin`` brings it back. The commands go
    out with the effort topic's QoS (command_qos: a liveliness lease the sim watches)."""

    def __init__(self, node):
        self.node = node
        self.torque = {r: [0.0, 0.0, 0.0] for r in ROBOTS}
        self.muted: set[str] = set()
        self.held: dict = {}
        self.stamps = {r: [] for r in ROBOTS}
        self.last_state = {r: None for r in ROBOTS}
        self.positions = {r: {} for r in ROBOTS}  # stamp (ns) -> joint positions
        self.states = {r: {} for r in ROBOTS}  # stamp (ns) -> (position, velocity, effort)
        self.answered = {r: -1 for r in ROBOTS}  # stamp of the last state answered
        self.lock = threading.Lock()
        self.pub = {r: node.create_publisher(JointState, f"/{r}/effort_command", command_qos()) for r in ROBOTS}
        for r in ROBOTS:
            node.create_subscription(JointState, f"/{r}/joint_states", lambda m, r=r: self._on_state(r, m), RELIABLE)

    def _on_state(self, robot: str, state: JointState) -> None:
        with self.lock:
            self.stamps[robot].append(ns(state.header.stamp))
            self.last_state[robot] = state
            self.positions[robot][ns(state.header.stamp)] = list(state.position)
            self.states[robot][ns(state.header.stamp)] = (state.position, state.velocity, state.effort)
            pub = self.pub[robot]
            if robot in self.muted:
                self.held[robot] = state
                return
        if pub is not None:
            self._answer(robot, state, pub)

    def _answer(self, robot: str, state: JointState, pub) -> None:
        cmd = JointState(name=joint_names(robot), effort=list(self.torque[robot]))
        cmd.header.stamp = state.header.stamp
        pub.publish(cmd)
        self.answered[robot] = max(self.answered[robot], ns(state.header.stamp))

    def unmute(self, robot: str) -> None:
        with self.lock:
            self.muted.discard(robot)
            state = self.held.pop(robot, None)
        if state is not None:
            self._answer(robot, state, self.pub[robot])

    def leave(self, robot: str) -> None:
        with self.lock:
            pub, self.pub[robot] = self.pub[robot], None
        self.node.destroy_publisher(pub)

    def rejoin(self, robot: str) -> None:
        with self.lock:
            self.pub[robot] = self.node.create_publisher(JointState, f"/{robot}/effort_command", command_qos())

    def count(self, robot: str) -> int:
        with self.lock:
            return len(self.stamps[robot])

    def wait_steps(self, n: int, robot: str = "left", timeout: float = 60.0) -> None:
        target = self.count(robot) + n
        deadline = time.monotonic() + timeout
        while self.count(robot) < target:
            assert time.monotonic() < deadline, f"only {self.count(robot)} of {target} joint states in {timeout} s"
            time.sleep(0.01)


class SimDiagnostics:
    """The latest air_table_sim counters from /diagnostics, as a dict."""

    def __init__(self, node):
        self.values: dict[str, str] = {}
        node.create_subscription(DiagnosticArray, "/diagnostics", self._on, RELIABLE)

    def _on(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name == "air_table_sim":
                self.values = {kv.key: kv.value for kv in st.values}

    def wait_for(self, predicate, timeout: float = 20.0) -> dict:
        deadline = time.monotonic() + timeout
        while not (self.values and predicate(self.values)):
            assert time.monotonic() < deadline, f"diagnostics never satisfied the condition: {self.values}"
            time.sleep(0.02)
        return dict(self.values)


def start_sim(ros_graph, **params):
    base = {"wait_for_controllers": 30.0, "lockstep_timeout": 2.0}
    base.update(params)
    sim = cells.sim_node()  # the sim alone: the probe node plays both controllers
    sim.parameters.update(base)
    ros_graph.start([sim])
    states = [f"/{r}/joint_states" for r in base.get("robots", ROBOTS)]
    ros_graph.wait_for_topics(["/clock", *states, "/sim/puck/ground_truth"])


@pytest.fixture
def cell(ros_graph):
    ctl = TwoControllers(ros_graph.node)
    diag = SimDiagnostics(ros_graph.node)
    clock: list[int] = []
    ros_graph.node.create_subscription(Clock, "/clock", lambda m: clock.append(ns(m.clock)), RELIABLE)
    return ctl, diag, clock


def test_time_advances_exactly_one_ms_per_answered_step(ros_graph, cell):
    ctl, diag, clock = cell
    start_sim(ros_graph, clock_period=0.001)
    ctl.wait_steps(800)
    for r in ROBOTS:
        s = np.array(ctl.stamps[r][:800])
        assert s[0] == 0, "the first state is the one at t = 0"
        assert np.all(np.diff(s) == 1_000_000), f"{r}: joint_states skipped or repeated a step"
    c = np.array(clock[:800])
    assert np.all(np.diff(c) > 0), "/clock went backwards or repeated"
    assert np.all(np.diff(c) == 1_000_000)
    v = diag.wait_for(lambda d: int(d["steps"]) >= 700)
    assert v["missed/left"] == "0" and v["missed/right"] == "0"
    assert set(v["active_controllers"].split(",")) == {"left", "right"}


def test_clock_period_publishes_clock_every_nth_step_and_the_state_every_step(ros_graph, cell):
    """clock_period 10 ms (the default): /clock on the steps at multiples of 10 ms (from t = 0),
    joint states still every 1 ms step."""
    ctl, _, clock = cell
    start_sim(ros_graph)
    ctl.wait_steps(500)
    s = np.array(ctl.stamps["left"][:500])
    assert s[0] == 0 and np.all(np.diff(s) == 1_000_000)
    deadline = time.monotonic() + 10
    while (not clock or clock[-1] < s[-1] - 20_000_000) and time.monotonic() < deadline:
        time.sleep(0.01)
    c = np.array([t for t in clock if t <= s[-1]])
    assert c[0] == 0 and np.all(np.diff(c) == 10_000_000), c[:10]
    assert len(c) == s[-1] // 10_000_000 + 1


def test_a_slow_controller_is_waited_for_without_a_miss(ros_graph, cell):
    """A controller that is there but slow to answer (muted: its writer stays on the graph,
    alive, and its answer is held back) holds the sim at its step for as long as it takes: no
    step, no miss. Once it answers, the run goes on from that very step."""
    ctl, diag, _ = cell
    start_sim(ros_graph, lockstep_timeout=0.1)
    ctl.wait_steps(100)
    ctl.muted.add("right")
    time.sleep(0.3)  # the steps already under way finish
    n0 = ctl.count("left")
    time.sleep(1.5)
    assert ctl.count("left") == n0, "the sim stepped past a live controller that had not answered"
    v = diag.wait_for(lambda d: int(d["slow_waits/right"]) >= 5)
    assert v["missed/right"] == "0" and v["missed/left"] == "0", v
    ctl.unmute("right")
    ctl.wait_steps(300)
    s = np.array(ctl.stamps["left"])
    assert np.all(np.diff(s) == 1_000_000), "a step was skipped or repeated while the sim waited"
    v = diag.wait_for(lambda d: int(d["steps"]) > n0 + 200)
    assert v["missed/right"] == "0" and v["missed/left"] == "0", v


def test_a_controller_that_leaves_is_dropped_and_waited_for_again_once_back(ros_graph, cell):
    """Its writer off the graph: dropped within lockstep_timeout (one miss: the step it was
    due), the sim runs on without it; back on the graph, the sim waits for it again."""
    ctl, diag, _ = cell
    start_sim(ros_graph, lockstep_timeout=0.1)
    ctl.wait_steps(100)
    ctl.leave("right")
    v = diag.wait_for(lambda d: d["active_controllers"] == "left", timeout=10)
    n0 = ctl.count("left")
    ctl.wait_steps(500)  # runs on without the right arm's answers
    v = diag.wait_for(lambda d: int(d["steps"]) > n0 + 300)
    assert int(v["missed/right"]) <= 1 and v["missed/left"] == "0", v
    ctl.rejoin("right")
    v = diag.wait_for(lambda d: set(d["active_controllers"].split(",")) == {"left", "right"}, timeout=20)
    misses = int(v["missed/right"])
    ctl.wait_steps(300)
    v = diag.wait_for(lambda d: int(d["steps"]) > int(v["steps"]) + 200)
    assert int(v["missed/right"]) == misses, f"a live, answering controller missed steps: {v}"
    s = np.array(ctl.stamps["left"])
    assert np.all(np.diff(s) == 1_000_000)


def test_a_silent_controller_in_realtime_gets_the_brake_within_command_timeout(ros_graph, cell):
    """A controller whose writer stays on the graph, alive, but sends nothing (DESIGN.md §7):
    its last torque -- here one that would drive the arm into its joint limits within a
    second -- is held for at most command_timeout of sim time, then the brake takes the arm to
    rest, once, counted; a fresh command releases it."""
    ctl, diag, _ = cell
    timeout = 0.02
    # one arm at half the wall clock: the probe, one Python process, answers in time
    start_sim(ros_graph, sync_mode="realtime", command_timeout=timeout, robots=["left"], real_time_factor=0.5)
    ctl.torque["left"] = [2.0, 1.5, 0.3]
    ctl.wait_steps(300)
    with ctl.lock:
        ctl.muted.add("left")
    ctl.wait_steps(1500)
    with ctl.lock:
        last, states = ctl.answered["left"], dict(ctl.states["left"])
    after = sorted(t for t in states if t > last)
    stale = [t for t in after if np.allclose(states[t][2], ctl.torque["left"])]
    assert stale and stale[-1] - last <= (timeout + 0.003) * 1e9, (len(stale), (stale[-1] - last) / 1e6)
    limits = np.array(load_cell().params["arm"]["joint_range"])[:, 1]
    q = np.array([states[t][0] for t in after])
    assert np.all(np.abs(q) < limits - 0.1), np.abs(q).max(axis=0)
    assert np.all(np.abs(states[after[-1]][1]) < 0.05), states[after[-1]][1]  # braked to rest
    assert diag.wait_for(lambda d: "command_timeouts/left" in d)["command_timeouts/left"] == "1"
    ctl.unmute("left")
    ctl.wait_steps(200)
    with ctl.lock:
        newest = max(ctl.states["left"])
        eff = ctl.states["left"][newest][2]
    assert np.allclose(eff, ctl.torque["left"]), eff  # the brake let go at the fresh command


def test_reset_restores_the_initial_state_and_time_goes_on(ros_graph, cell):
    ctl, _, clock = cell
    params = load_cell().params
    rest = {r: load_cell().rest_q(r) for r in ROBOTS}
    gt: list[Odometry] = []
    ros_graph.node.create_subscription(Odometry, "/sim/puck/ground_truth", gt.append, RELIABLE)
    set_state = ros_graph.node.create_publisher(Odometry, "/sim/puck/set_state", RELIABLE)
    start_sim(ros_graph)
    ctl.torque["left"] = [6.0, -2.0, 1.0]
    ctl.wait_steps(300)
    throw = Odometry()
    throw.header.frame_id = "table"
    throw.pose.pose.position.x, throw.pose.pose.position.y = 0.5, 1.2
    throw.pose.pose.orientation.w = 1.0
    throw.twist.twist.linear.x = -1.0
    set_state.publish(throw)
    ctl.wait_steps(100)
    moved = np.array(ctl.last_state["left"].position)
    assert np.abs(moved - rest["left"]).max() > 0.05, "the test torque should have moved the arm"
    assert abs(gt[-1].pose.pose.position.x - params["puck"]["initial_position"][0]) > 0.1

    ctl.torque["left"] = [0.0, 0.0, 0.0]
    client = ros_graph.wait_for_service(Trigger, "/sim/reset")
    t_before = clock[-1]
    answer = ros_graph.call(client, Trigger.Request())
    assert answer.success, answer.message
    # "cell reset at t=X s": the state stamped X was published before the reset, the one
    # stamped X + 1 ms is the first after it (one 1 ms step from the initial state).
    t_reset = round(float(answer.message.split("t=")[1].split(" s")[0]) * 1e9)
    ctl.wait_steps(5)
    first_after = t_reset + 1_000_000
    for r in ROBOTS:
        np.testing.assert_allclose(ctl.positions[r][first_after], rest[r], atol=1e-4)
    puck = next(m for m in gt if ns(m.header.stamp) == first_after).pose.pose.position
    assert (puck.x, puck.y) == pytest.approx(tuple(params["puck"]["initial_position"]), abs=1e-4)
    # /clock comes every clock_period (10 ms): wait for one after the reset, then none went back
    ros_graph.wait_until(lambda: clock[-1] > t_before, timeout=30, what="a /clock after the reset")
    assert np.all(np.diff(np.array(clock)) > 0), "reset moved /clock backwards"


def test_malformed_input_is_rejected_naming_the_field_and_the_sim_keeps_stepping(ros_graph, cell):
    ctl, diag, _ = cell
    start_sim(ros_graph, warn_throttle=0.0)
    ctl.wait_steps(50)
    bad = ros_graph.node.create_publisher(JointState, "/left/effort_command", command_qos())
    set_state = ros_graph.node.create_publisher(Odometry, "/sim/puck/set_state", RELIABLE)
    stamp = ctl.last_state["left"].header.stamp
    for names, effort in [
        (["left_joint_1", "left_joint_2", "elbow"], [0.0, 0.0, 0.0]),  # unknown joint
        (["left_joint_1", "left_joint_2", "left_joint_3"], [0.0, math.nan, 0.0]),
        (["left_joint_1", "left_joint_2", "left_joint_3"], [0.0, 0.0]),
    ]:  # wrong length
        msg = JointState(name=names, effort=effort)
        msg.header.stamp = stamp
        bad.publish(msg)
    stale = JointState(name=joint_names("left"), effort=[0.0, 0.0, 0.0])  # stamp 0: long past
    bad.publish(stale)
    off_table = Odometry()
    off_table.pose.pose.position.x, off_table.pose.pose.orientation.w = 7.0, 1.0
    set_state.publish(off_table)
    nan_pose = Odometry()
    nan_pose.pose.pose.position.y, nan_pose.pose.pose.orientation.w = math.nan, 1.0
    set_state.publish(nan_pose)

    v = diag.wait_for(lambda d: sum(int(val) for k, val in d.items() if k.startswith("rejected/")) >= 6)
    assert int(v["rejected//left/effort_command: name"]) >= 1
    assert int(v["rejected//left/effort_command: effort"]) >= 2
    assert int(v["rejected//left/effort_command: header.stamp"]) >= 1
    assert int(v["rejected//sim/puck/set_state: pose.position"]) >= 1
    assert int(v["rejected//sim/puck/set_state: pose/twist"]) >= 1
    n = ctl.count("left")
    ctl.wait_steps(200)
    assert ctl.count("left") >= n + 200
    assert ros_graph.group.poll()["air_table_sim"] is None, "the sim died on bad input"
    out = "\n".join(ros_graph.group.output("air_table_sim"))
    assert "rejected /left/effort_command: name:" in out and "elbow" in out
    assert "rejected /sim/puck/set_state: pose.position" in out


def test_torques_beyond_tau_nom_are_clipped_counted_and_reported(ros_graph, cell):
    ctl, diag, _ = cell
    start_sim(ros_graph)
    ctl.torque["right"] = [0.0, -30.0, 0.0]
    ctl.wait_steps(100, robot="right")
    v = diag.wait_for(lambda d: int(d["clips/right_joint_2"]) >= 50)
    assert v["clips/right_joint_1"] == "0" and v["clips/left_joint_2"] == "0"
    assert ctl.last_state["right"].effort[1] == pytest.approx(-18.4)
    assert "clipped to +/-18.4 Nm: right_joint_2 -30.00" in "\n".join(ros_graph.group.output("air_table_sim"))


def test_sigint_stops_the_sim_cleanly_with_a_summary(ros_graph, cell):
    ctl, _, _ = cell
    start_sim(ros_graph)
    ctl.wait_steps(100)
    reports = {r.name: r for r in ros_graph.group.stop()}
    sim = reports["air_table_sim"]
    assert sim.returncode == 0 and sim.clean, sim
    out = "\n".join(ros_graph.group.output("air_table_sim"))
    assert "Traceback" not in out
    assert "summary:" in out and "missed commands=" in out


def test_a_parameter_of_the_wrong_type_is_a_clear_error_not_a_traceback(ros_graph):
    sim = cells.sim_node()
    sim.parameters.update({"max_sim_time": 3})  # an integer where a double is declared
    ros_graph.start([sim])
    deadline = time.monotonic() + 30
    while ros_graph.group.poll()["air_table_sim"] is None:
        assert time.monotonic() < deadline, "the sim kept running with a mistyped parameter"
        time.sleep(0.05)
    out = "\n".join(ros_graph.group.output("air_table_sim"))
    assert ros_graph.group.poll()["air_table_sim"] == 2
    assert "FATAL" in out and "max_sim_time" in out and "Traceback" not in out


def _seeded_cell_run(ros_graph, tag: str, states: dict, subs, sim_time: float = 1.0) -> str:
    """The sim and both CT+PD controllers (a seeded random torque disturbance on each, so the
    arms move) for ``sim_time`` s in lockstep with the default lockstep_timeout; the probe's
    ``subs`` keep every joint state of the run in ``states`` (the controllers start once they
    have matched the sim: it holds until then); returns the sim's summary line."""
    from volley_bringup.orchestration import node_command

    states.clear()
    sim, *controllers = cells.cell_nodes(
        overrides={
            "air_table_sim": {"max_sim_time": sim_time},
            **{f"{r}/ct_pd_controller": {"disturbance_bound": 3.0, "disturbance_seed": 7} for r in ROBOTS},
        }
    )
    ros_graph.group.start_process(f"{tag}/{sim.label}", node_command(sim))
    deadline = time.monotonic() + 60
    while not all(sub.get_publisher_count() for sub in subs):
        assert time.monotonic() < deadline, "the probe never matched the sim's joint states"
        time.sleep(0.05)
    for spec in controllers:
        ros_graph.group.start_process(f"{tag}/{spec.label}", node_command(spec))
    assert ros_graph.group.wait_for_output(f"{tag}/air_table_sim", "summary:", timeout=120)
    for spec in controllers:
        ros_graph.stop_node(f"{tag}/{spec.label}", signal.SIGINT)
    return next(x for x in ros_graph.group.output(f"{tag}/air_table_sim") if "summary:" in x)


@pytest.mark.slow
def test_lockstep_under_a_cpu_hog_misses_nothing_and_gives_the_same_run(ros_graph):
    """The same seeded run idle and with a busy loop on every core beside it: no miss in
    either, and every joint state of the two runs equal to the last bit."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
    from hog import Hog

    states: dict = {}
    lock = threading.Lock()

    def on_state(robot, msg):
        with lock:
            states[(robot, ns(msg.header.stamp))] = (tuple(msg.position), tuple(msg.velocity))

    # a queue for a whole run: under the hog this probe's executor may fall far behind
    whole_run = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
    subs = [
        ros_graph.node.create_subscription(JointState, f"/{r}/joint_states", lambda m, r=r: on_state(r, m), whole_run)
        for r in ROBOTS
    ]
    idle_line = _seeded_cell_run(ros_graph, "idle", states, subs)
    time.sleep(0.5)
    with lock:
        idle = dict(states)
    with Hog(seconds=300):
        hog_line = _seeded_cell_run(ros_graph, "hog", states, subs)
    time.sleep(0.5)
    with lock:
        hogged = dict(states)
    for line in (idle_line, hog_line):
        assert "missed commands={'left': 0, 'right': 0}" in line, line
    print(f"idle: {idle_line}\nhog: {hog_line}")
    steps = [k for k in idle if k[0] == "left"]
    assert len(steps) == 1000 and set(idle) == set(hogged), (len(steps), len(idle), len(hogged))
    moved = max(
        abs(a - b)
        for k in idle
        for a, b in zip(idle[k][0], idle[("left", 0)][0] if k[0] == "left" else idle[("right", 0)][0])
    )
    assert moved > 1e-3, "the seeded disturbance did not move the arms: the comparison would be empty"
    differ = [k for k in idle if idle[k] != hogged[k]]
    assert not differ, f"{len(differ)} joint states differ, first at {min(differ)}"

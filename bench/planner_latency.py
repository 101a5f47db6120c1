"""deformation_planner latency benchmark (issue #6).

    python bench/planner_latency.py [--requests 60] [--node-requests 20] [--trajectory-message both]

Goal: Algorithm 1 from request to published trajectory p99 <= 3 ms. Measured side by side in
one run (the machine is shared: read the ratios):

1. in process, the same seeded requests near the paper example (Sec. V-D; +-3 cm, +-0.2 m/s,
   t_h 0.45-0.6 s ahead, each from rest):
   a. the bare ``Algorithm1.plan`` call (the baseline; as the node runs it, with the 1 kHz
      loop's own error in the bounds), beside the same call with the warm start at tau_nom
      and with the continuous-time loop alone (volley_planner.bounds.sampled_loop),
   b. ``OnlinePlanner.decide + commit`` (start time, start state, trajectory arrays),
   c. b + the ROS messages the node publishes (feasibility DiagnosticArray, and the
      JointTrajectory both ways: rclpy objects serialized, ``objects``, and the CDR bytes
      written from the arrays, ``cdr``, volley_planner.trajectory_cdr, what the node sends);
2. across processes: the real ``deformation_planner`` node (its own process, /clock published
   by this script), wall time from publishing a hit_request to the arrival of the trajectory
   and of the feasibility verdict (raw subscriptions: the probe does not deserialize them);
   side by side, the same probe against two *echo* processes (``--echo-child MODE``):
   ``messages``, the node's message code without Algorithm 1 (takes the hit_request with
   ``hit_request.from_msg``, answers with ``trajectory_message`` of one stored 197-point plan
   and its ``feasibility_message``), the floor of the work a plan adds to; and ``raw``, the
   middleware alone (the request taken raw, the same two answers published as bytes
   serialized once at start-up); the node runs once per ``--trajectory-message`` encoding
   (VOLLEY_TRAJECTORY_MESSAGE), and the summary prints its *overhead*: request -> trajectory
   minus the bare plan timed before each request, p50 and p99, beside the raw echo's
   request -> trajectory (the goal: overhead <= echo + 2 ms);
3. the controller's interpolation error through the published points against the certified
   1 ms samples, per point period (volley_control.reference, the controller's own code).
Writes bench/results/planner_latency.json.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np

from volley_description import load_cell
from volley_common.node_runtime import freeze_startup_objects
from volley_planner.algorithm1 import algorithm1 as a1
from volley_planner.bounds.arm_dynamics import ArmDynamics
from volley_common.hit_request import HitRequest, to_msg
from volley_planner.database.motion_database import MotionDatabase
from volley_planner.online.config import OnlineConfig
from volley_planner.online.decision import interpolation_error
from volley_planner.online.online_planner import OnlinePlanner
from volley_planner.database.optimal_motion import PAPER_HIT, PAPER_HIT_VELOCITY
from volley_planner.bounds.sampled_loop import SampledLoop

HERE = Path(__file__).resolve().parent
BUDGET = 0.05  # generous, so that the figures are not cut by the budget


def requests(n: int, seed: int = 0) -> list[HitRequest]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        t = 10.0 + 3.0 * i
        out.append(
            HitRequest(
                "left",
                t,
                t + rng.uniform(0.45, 0.6),
                np.add(PAPER_HIT, np.r_[rng.uniform(-0.03, 0.03, 2), 0.0]),
                np.add(PAPER_HIT_VELOCITY, np.r_[rng.uniform(-0.2, 0.2, 2), 0.0]),
            )
        )
    return out


def from_rest_input(planner, req: HitRequest, **kw):
    """Algorithm 1's input for ``req`` planned from rest, starting 10 ms after the request
    (the benches that compare certificate variants on the same motions); ``kw`` overrides."""
    kw.setdefault("compute_budget", 1.0)
    return a1.PlanningInput(
        current_time=req.t_request,
        start_time=req.t_request + 0.01,
        motion_start_time=req.t_request + 0.01,
        start_state=a1.TaskState(planner.rest),
        hit_state=a1.TaskState(req.x, req.xd),
        t_hit=req.t_hit,
        **kw,
    )


def timing(ms, base_median_ms: float) -> dict:
    """Median, p90 (ms) and the median's ratio to a baseline median run in the same process."""
    a = np.asarray(ms, float)
    med = float(np.median(a))
    return {"median_ms": med, "p90_ms": float(np.percentile(a, 90)), "ratio": med / base_median_ms}


def write_results(name: str, obj) -> Path:
    """``bench/results/<name>.json``."""
    out = HERE / "results" / f"{name}.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(obj, indent=2) + "\n")
    return out


def stats(ms: list[float]) -> dict:
    a = np.asarray(ms)
    return {
        "n": int(a.size),
        "median_ms": float(np.median(a)),
        "p99_ms": float(np.percentile(a, 99)),
        "max_ms": float(a.max()),
    }


def online_planner(cell=None) -> OnlinePlanner:
    """The left robot's online layer on Algorithm 1 as the node builds it (the 1 kHz loop's
    own error in the bounds, volley_planner.bounds.sampled_loop), with the compute budget ``BUDGET``."""
    cfg = OnlineConfig(compute_budget=BUDGET)
    planner = a1.Algorithm1(
        MotionDatabase.load(),
        load_cell() if cell is None else cell,
        sampled_loop=SampledLoop(point_period=cfg.trajectory_point_period),
    )
    return OnlinePlanner(planner, "left", cfg)


def online_input(op: OnlinePlanner, req: HitRequest) -> a1.PlanningInput:
    """The bare call's input for ``req``: the start time and start state ``op`` chooses (its
    ``decide``, which plans once; ``op`` is left without an active or stopped plan)."""
    d = op.decide(req, req.t_request)
    op.active = op.last_stopped = None
    return a1.PlanningInput(
        current_time=req.t_request,
        start_time=d.t_start,
        motion_start_time=d.motion_start_time,
        start_state=op.desired_state(d.t_start),
        hit_state=a1.TaskState(req.x, req.xd),
        t_hit=req.t_hit,
        compute_budget=BUDGET,
    )


def in_process(n: int) -> dict:
    from volley_planner import trajectory_cdr
    from volley_planner.deformation_planner_node import feasibility_message, trajectory_message

    cell = load_cell()
    op = online_planner(cell)  # as the node runs it
    planner, loop = op.planner, op.planner.sampled_loop
    # side by side: the warm start learnt at tau_nom itself (before warm_start_torque_fraction),
    # and the continuous-time loop alone (before the sampled loop)
    at_tau_nom = a1.Algorithm1(MotionDatabase.load(), cell, warm_start_torque_fraction=1.0, sampled_loop=loop)
    continuous = a1.Algorithm1(MotionDatabase.load(), cell)
    names = ["left_joint_1", "left_joint_2", "left_joint_3"]
    # as every node does once it is built (node_runtime.freeze_startup_objects): without it a
    # full collection of the ~100k start-up objects (~40 ms) lands in some request's time
    freeze_startup_objects()
    bare, online, full, full_cdr, verdicts = [], [], [], [], []
    bare_tau_nom, bare_continuous, passes, passes_tau_nom = [], [], [], []
    clock = time.perf_counter
    for req in requests(n):
        now = req.t_request
        # a: the bare call on the very input the online layer builds
        inp = online_input(op, req)
        t0 = clock()
        r = planner.plan(inp)
        bare.append((clock() - t0) * 1e3)
        t0 = clock()
        r0 = at_tau_nom.plan(inp)
        bare_tau_nom.append((clock() - t0) * 1e3)
        t0 = clock()
        continuous.plan(inp)
        bare_continuous.append((clock() - t0) * 1e3)
        passes.append(1 + sum(v.refinements for v in r.tried))
        passes_tau_nom.append(1 + sum(v.refinements for v in r0.tried))
        # b: decide + commit; c: and the messages
        t0 = clock()
        d = op.commit(op.decide(req, now), now)
        online.append((clock() - t0) * 1e3)
        op.active = op.last_stopped = None
        t0 = clock()
        d = op.decide(req, now)
        msg = trajectory_message(d.trajectory, names) if d.verdict == "execute" else None
        d = op.commit(d, now)
        feasibility_message(d, "left", int(now * 1e9))
        full.append((clock() - t0) * 1e3)
        op.active = op.last_stopped = None
        del msg
        t0 = clock()
        d = op.decide(req, now)
        raw = trajectory_cdr.encode(d.trajectory, names) if d.verdict == "execute" else None
        d = op.commit(d, now)
        feasibility_message(d, "left", int(now * 1e9))
        full_cdr.append((clock() - t0) * 1e3)
        verdicts.append(d.verdict)
        op.active = op.last_stopped = None
        del raw
    return {
        "bare_plan": stats(bare),
        "online_decide_commit": stats(online),
        "online_with_messages": stats(full),
        "online_with_messages_cdr": stats(full_cdr),
        "bare_plan_warm_start_at_tau_nom": stats(bare_tau_nom),
        "bare_plan_continuous_loop_only": stats(bare_continuous),
        "certificate_passes": {
            "warm_start_fraction": float(np.mean(passes)),
            "warm_start_at_tau_nom": float(np.mean(passes_tau_nom)),
        },
        "executed": verdicts.count("execute"),
        "requests": n,
    }


def interpolation(periods=(0.001, 0.002, 0.005, 0.01, 0.02)) -> list[dict]:
    from volley_control.reference import JointTrajectory

    cell = load_cell()
    planner = a1.Algorithm1(MotionDatabase.load(), cell)
    dyn, kin = ArmDynamics.from_cell(cell), cell.kinematics()

    def interp(t, q, qd, qdd):
        j = JointTrajectory(t, q, qd, qdd)
        return lambda tn: (lambda s: (s.q, s.qd, s.qdd))(j.sample(tn))

    out = []
    for period in periods:
        op = OnlinePlanner(planner, "left", OnlineConfig(compute_budget=0.2, trajectory_point_period=period))
        d = op.handle(HitRequest("left", 10.0, 10.7, np.asarray(PAPER_HIT), np.asarray(PAPER_HIT_VELOCITY)), 10.0)
        if d.verdict != "execute":
            raise RuntimeError(f"the reference request did not execute: {d.message}")
        tr = d.result.trajectory
        body = a1.JointTrajectorySamples(tr.t[:-1], tr.q[:-1], tr.qd[:-1], tr.qdd[:-1], tr.tau[:-1])
        e = interpolation_error(body, d.trajectory, interp)
        v = e["values"]
        dtau = np.abs(dyn.inverse_dynamics(v[:, 0], v[:, 1], v[:, 2]) - body.tau).max(axis=0)
        paddle = max(np.linalg.norm(kin.forward(a)[:2] - kin.forward(b)[:2]) for a, b in zip(v[:, 0], body.q))
        out.append(
            {
                "period_ms": period * 1e3,
                "points": int(len(d.trajectory.indices)),
                "q_rad": e["q"].max(),
                "qd_rad_s": e["qd"].max(),
                "qdd_rad_s2": e["qdd"].max(),
                "paddle_mm": paddle * 1e3,
                "tau_Nm": dtau.max(),
                "final_sample_qdd_jump_rad_s2": float(np.abs(tr.qdd[-1]).max()),
            }
        )
    return [{k: float(v) if not isinstance(v, int) else v for k, v in r.items()} for r in out]


def echo_child(mode: str) -> int:
    """The echo process of ``across_processes``: answers each /left/hit_request with one
    stored plan, through the deformation_planner node's own message functions
    (``messages``) or as bytes serialized once (``raw``)."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

    from volley_planner.deformation_planner_node import feasibility_message, trajectory_encoder
    from volley_common.hit_request import from_msg

    op = online_planner()
    req = requests(1)[0]
    d = op.commit(op.decide(req, req.t_request), req.t_request)
    if d.verdict != "execute":
        raise RuntimeError(f"the stored plan did not execute: {d.message}")
    names = ["left_joint_1", "left_joint_2", "left_joint_3"]
    rclpy.init()
    node = rclpy.create_node("planner_latency_echo")
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    pub_traj = node.create_publisher(JointTrajectory, "/left/joint_trajectory", qos)
    pub_feas = node.create_publisher(DiagnosticArray, "/left/feasibility", qos)

    if mode == "raw":
        traj_bytes = serialize_message(trajectory_encoder(names, "objects")(d.trajectory))
        feas_bytes = serialize_message(feasibility_message(d, "left", int(req.t_request * 1e9)))

        def answer(_raw):
            pub_traj.publish(traj_bytes)
            pub_feas.publish(feas_bytes)
    else:
        encode = trajectory_encoder(names, "objects" if mode == "messages" else "cdr")

        def answer(msg):
            from_msg(msg, "left", "puck")
            pub_traj.publish(encode(d.trajectory))
            pub_feas.publish(feasibility_message(d, "left", int(req.t_request * 1e9)))

    node.create_subscription(MultiDOFJointTrajectory, "/left/hit_request", answer, qos, raw=mode == "raw")
    node.create_subscription(Clock, "/clock", lambda m: None, qos)  # as the node follows it
    print(f"echo ({mode}) ready: {len(d.trajectory.indices)} points", flush=True)
    try:
        while rclpy.ok():
            rclpy.spin_once(node, timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def across_processes(n: int, echo: str | None = None, trajectory_message: str = "cdr") -> dict:
    """Request -> arrival of the trajectory / verdict from the deformation_planner node, or
    (``echo``: 'messages' or 'raw') from an echo process. Before each request this process times the bare
    ``Algorithm1.plan`` call on the same request (``bare_interleaved``), so the node's figures
    have a baseline from the same minute: the machine's speed drifts by 2x over minutes.
    ``trajectory_message``: the node's VOLLEY_TRAJECTORY_MESSAGE (cdr | objects)."""
    import subprocess

    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message
    from rosgraph_msgs.msg import Clock
    from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

    from volley_bringup import cells
    from volley_bringup.orchestration import ProcessGroup, allocate_domain_id, release_domain_id

    op = online_planner()
    domain = allocate_domain_id()
    lat_traj, lat_feas, compute, bare = [], [], [], []
    try:
        env = dict(os.environ, VOLLEY_TRAJECTORY_MESSAGE=trajectory_message)
        with ProcessGroup(domain, echo=False, env=env) as group:
            if echo:
                env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
                child = subprocess.Popen([sys.executable, __file__, "--echo-child", echo], env=env)
            else:
                child = None
                spec = cells.cell_node(
                    "volley_planner",
                    "deformation_planner",
                    "deformation_planner",
                    "left",
                    "deformation_planner.yaml",
                    parameters={"compute_budget": BUDGET},
                )
                group.start([spec])
            ctx = rclpy.Context()
            rclpy.init(context=ctx, domain_id=domain)
            node = rclpy.create_node("planner_latency_probe", context=ctx)
            qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
            got: dict[str, float] = {}
            lock = threading.Lock()
            both = threading.Event()  # waited on, not polled: the probe stays off the CPU

            def mark(key, raw=None):
                with lock:
                    got.setdefault(key, time.perf_counter())
                    if raw is not None:
                        got["feas_raw"] = raw
                    if "traj" in got and "feas" in got:
                        both.set()

            # raw: the arrival time, not the probe's own deserialization (~1.7 ms for 197 points)
            node.create_subscription(JointTrajectory, "/left/joint_trajectory", lambda m: mark("traj"), qos, raw=True)
            node.create_subscription(DiagnosticArray, "/left/feasibility", lambda m: mark("feas", m), qos, raw=True)
            pub_clock = node.create_publisher(Clock, "/clock", qos)
            pub = node.create_publisher(MultiDOFJointTrajectory, "/left/hit_request", qos)
            ex = rclpy.executors.SingleThreadedExecutor(context=ctx)
            ex.add_node(node)
            threading.Thread(target=ex.spin, daemon=True).start()

            def clock(t):
                c = Clock()
                c.clock.sec, c.clock.nanosec = int(t), int(round((t % 1) * 1e9))
                pub_clock.publish(c)

            deadline = time.monotonic() + 60
            while (
                pub.get_subscription_count() == 0 or pub_clock.get_subscription_count() == 0
            ) and time.monotonic() < deadline:
                clock(5.0)
                time.sleep(0.05)
            time.sleep(1.0)
            for req in requests(n):
                inp = online_input(op, req)
                t0 = time.perf_counter()
                op.planner.plan(inp)
                bare.append((time.perf_counter() - t0) * 1e3)
                clock(req.t_request)
                time.sleep(0.05)  # the planner has the new time
                with lock:
                    got.clear()
                    both.clear()
                t0 = time.perf_counter()
                pub.publish(to_msg(req))
                both.wait(2.0)
                with lock:
                    if "traj" in got:
                        lat_traj.append((got["traj"] - t0) * 1e3)
                    if "feas" in got:
                        lat_feas.append((got["feas"] - t0) * 1e3)
                        m = deserialize_message(got["feas_raw"], DiagnosticArray)
                        compute.append(float({kv.key: kv.value for kv in m.status[0].values}["compute_time_ms"]))
                time.sleep(0.1)
            ex.shutdown()
            node.destroy_node()
            rclpy.shutdown(context=ctx)
            if child is not None:
                child.send_signal(signal.SIGINT)
                try:
                    child.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    child.kill()
                    child.wait()
    finally:
        release_domain_id(domain)
    k = min(len(lat_traj), len(bare))
    overhead = [lt - b for lt, b in zip(lat_traj, bare)] if k == len(lat_traj) == len(bare) else []
    return {
        "request_to_trajectory": stats(lat_traj) if lat_traj else None,
        "overhead_over_bare": stats(overhead) if overhead else None,
        "request_to_feasibility": stats(lat_feas) if lat_feas else None,
        "node_reported_compute_time": stats(compute) if compute else None,
        "bare_interleaved": stats(bare),
        "trajectories": len(lat_traj),
        "requests": n,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--requests", type=int, default=60)
    ap.add_argument("--node-requests", type=int, default=20)
    ap.add_argument(
        "--trajectory-message",
        choices=("cdr", "objects", "both"),
        default="both",
        help="the node's trajectory encoding (VOLLEY_TRAJECTORY_MESSAGE); both: one node run each",
    )
    ap.add_argument("--echo-child", choices=("messages", "cdr", "raw"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.echo_child:
        return echo_child(args.echo_child)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    res = {
        "in_process": in_process(args.requests),
        "interpolation": interpolation(),
        "across_processes_echo_raw": across_processes(args.node_requests, echo="raw"),
        "across_processes_echo": across_processes(args.node_requests, echo="messages"),
    }
    encodings = ("cdr", "objects") if args.trajectory_message == "both" else (args.trajectory_message,)
    for enc in encodings:
        res[f"across_processes_{enc}"] = across_processes(args.node_requests, trajectory_message=enc)
    base = res["in_process"]["bare_plan"]
    print(
        f"bare Algorithm1.plan (baseline): median {base['median_ms']:.2f} ms, p99 {base['p99_ms']:.2f} ms "
        f"({res['in_process']['executed']}/{args.requests} executed)"
    )
    cp = res["in_process"]["certificate_passes"]
    print(
        f"certificate passes per plan: {cp['warm_start_fraction']:.2f} (warm start at "
        f"{a1.Algorithm1.WARM_START_TORQUE_FRACTION} tau_nom), {cp['warm_start_at_tau_nom']:.2f} (at tau_nom)"
    )
    rows = [
        ("bare plan, warm start at tau_nom (before)", res["in_process"]["bare_plan_warm_start_at_tau_nom"]),
        ("bare plan, continuous-time loop only (before)", res["in_process"]["bare_plan_continuous_loop_only"]),
        ("online decide+commit", res["in_process"]["online_decide_commit"]),
        ("+ ROS messages (trajectory as rclpy objects)", res["in_process"]["online_with_messages"]),
        ("+ ROS messages (trajectory as CDR bytes)", res["in_process"]["online_with_messages_cdr"]),
    ]
    for name, st in rows:
        print(
            f"{name}: median {st['median_ms']:.2f} ms ({st['median_ms'] / base['median_ms']:.2f}x baseline), "
            f"p99 {st['p99_ms']:.2f} ms ({st['p99_ms'] / base['p99_ms']:.2f}x baseline); goal p99 <= 3 ms"
        )
    # across processes: against the bare call timed before each request (the same minutes)
    for key, label in (
        ("across_processes_echo_raw", "echo of bytes (the middleware alone)"),
        ("across_processes_echo", "echo of the node's message code (no Algorithm 1)"),
        *((f"across_processes_{enc}", f"node, trajectory as {enc}") for enc in encodings),
    ):
        r = res[key]
        b = r["bare_interleaved"]
        print(
            f"{label}: the bare plan, timed here before each request: median {b['median_ms']:.2f} ms, "
            f"p99 {b['p99_ms']:.2f} ms"
        )
        # the echo's verdict carries the stored plan's compute time: not a figure of this run
        for what in ("request_to_trajectory", "request_to_feasibility") + (
            () if "echo" in key else ("node_reported_compute_time",)
        ):
            st = r[what]
            if st is None:
                print(f"  {what}: no data")
                continue
            print(
                f"  {what}: median {st['median_ms']:.2f} ms ({st['median_ms'] / b['median_ms']:.2f}x that), "
                f"p99 {st['p99_ms']:.2f} ms ({st['p99_ms'] / b['p99_ms']:.2f}x); goal p99 <= 3 ms"
            )
    echo = res["across_processes_echo_raw"]["request_to_trajectory"]
    for enc in encodings:
        o = res[f"across_processes_{enc}"]["overhead_over_bare"]
        if o is None or echo is None:
            print(f"node overhead ({enc}): no data")
            continue
        print(
            f"node overhead ({enc}) = request->trajectory - bare plan: median {o['median_ms']:.2f} ms, "
            f"p99 {o['p99_ms']:.2f} ms; middleware echo median {echo['median_ms']:.2f} ms, p99 "
            f"{echo['p99_ms']:.2f} ms; goal overhead <= echo + 2 ms: median "
            f"{'met' if o['median_ms'] <= echo['median_ms'] + 2 else 'NOT met'}, p99 "
            f"{'met' if o['p99_ms'] <= echo['p99_ms'] + 2 else 'NOT met'}"
        )
    for r in res["interpolation"]:
        print(
            f"points every {r['period_ms']:.0f} ms ({r['points']}): |Δq| {r['q_rad']:.1e} rad, "
            f"|Δq̇| {r['qd_rad_s']:.1e} rad/s, |Δq̈| {r['qdd_rad_s2']:.2f} rad/s^2, paddle {r['paddle_mm']:.1e} mm, "
            f"|Δτ| {r['tau_Nm']:.3f} Nm"
        )
    res["machine"] = {"cpus": os.cpu_count(), "load_average": list(os.getloadavg())}
    print(f"wrote {write_results('planner_latency', res)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

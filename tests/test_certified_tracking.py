"""What the controller executes lies inside what Algorithm 1 certified.

Hit requests near the paper example, at request and hit times off the 1 ms grid, and for each
a re-deformation 0.1 s into its plan (the hit moved 1 cm), go through the planner's online
layer as the node runs it (``OnlinePlanner.handle``: start time, start state, the sampled
loop's error from the plan in force, the published points of ``trajectory_arrays``). The
points are spliced into the controller's ``Reference`` (its own ``build_trajectory``) and
tracked on the cell's MuJoCo model by its CT+PD law (``ComputedTorquePD``), one command per
whole millisecond of sim time, held over the step, as ``ct_pd_controller`` and
``air_table_sim`` do. On every tick after a plan's start until the next plan's, or, for the
last plan, to the end of the hold it certifies after t_final, the commanded torque lies in
that tick's interval of the bounds the node publishes and the joint angle in its [q_d]
widened by the certified tracking error |e|."""

import numpy as np
import pytest

from volley_common.hit_request import HitRequest
from volley_control.ct_pd import ComputedTorquePD
from volley_control.reference import Reference, build_trajectory, move_to
from volley_description import joint_names, load_cell
from volley_description.arm_model import build_arm_model
from volley_planner.algorithm1 import algorithm1 as a1
from volley_planner.bounds.sampled_loop import SampledLoop
from volley_planner.database.motion_database import MotionDatabase
from volley_planner.database.optimal_motion import PAPER_HIT, PAPER_HIT_VELOCITY
from volley_planner.online.config import OnlineConfig
from volley_planner.online.decision import certified_bounds
from volley_planner.online.online_planner import OnlinePlanner
from volley_common.feasibility import certified_until

DT_NS = 1_000_000
NAMES = joint_names("left")


@pytest.fixture(scope="module")
def cell():
    return load_cell()


def online(cell) -> OnlinePlanner:
    cfg = OnlineConfig()
    planner = a1.Algorithm1(
        MotionDatabase.load(), cell, sampled_loop=SampledLoop(point_period=cfg.trajectory_point_period)
    )
    return OnlinePlanner(planner, "left", cfg)


def handle(op: OnlinePlanner, req: HitRequest, now: float):
    d = op.handle(req, now, sim_clock=lambda: now)
    assert d.verdict == "execute", d.message
    return d


def track(cell, decisions, t0_ns: int, t_end_ns: int):
    """MuJoCo closed loop from ``t0_ns``: each decision's points are spliced when it is made
    (its ``t_now``), as the controller takes a message. Returns per tick (t_ns, q, tau)."""
    import mujoco

    arm_idx = cell.arms["left"]
    d = cell.make_data()
    puck = cell.puck_index("puck")
    d.qpos[puck.qpos] = [0.6, 1.6, 0.0]  # far from the left paddle: no contact in this test
    mujoco.mj_forward(cell.model, d)
    law = ComputedTorquePD(build_arm_model(cell, "left"))
    q0 = d.qpos[arm_idx.qpos].copy()
    ref = Reference(move_to(t0_ns, q0, np.zeros(3), q0, 1.0))
    todo = sorted(decisions, key=lambda x: x.t_now)
    out = []
    for t_ns in range(t0_ns, t_end_ns, DT_NS):
        while todo and todo[0].t_now * 1e9 <= t_ns:
            a = todo.pop(0).trajectory
            pts = (a.positions, a.velocities, a.accelerations)
            traj = build_trajectory(NAMES, NAMES, a.start_ns, a.times_from_start_ns, *pts)
            ref.splice(traj, t_ns, 1e-6, 1e-6, 0)
        q, qd = d.qpos[arm_idx.qpos].copy(), d.qvel[arm_idx.dof].copy()
        s = ref.desired(t_ns)
        tau = law.torque(q, qd, s.q, s.qd, s.qdd)
        out.append((t_ns, q, tau))
        d.ctrl[arm_idx.ctrl] = tau
        mujoco.mj_step(cell.model, d)
    return out


def excess(d, ticks, end: float) -> tuple[int, float, float]:
    """Ticks strictly after the plan's start up to ``end``, against the bounds the node
    publishes (``certified_bounds``: the plan's intervals, then the hold's); the largest excess
    of tau over [tau] and of the arm's q over [q_d] + [-e, e], the desired angle's bound widened
    by the certified tracking error (<= 0: inside; past t_final q_d is the held last point)."""
    res, t0, tf = d.result, d.t_start, d.t_final
    pub = certified_bounds(res)
    qb = res.kinematics.q
    n, worst_tau, worst_q = 0, -np.inf, -np.inf
    for t_ns, q, tau in ticks:
        t = t_ns * 1e-9
        if not t0 < t <= end:
            continue
        k = min(int(np.searchsorted(pub.t, t, side="right")) - 1, pub.t.size - 2)  # an edge: the later
        worst_tau = max(worst_tau, float(np.max(np.maximum(pub.lo[k] - tau, tau - pub.hi[k]))))
        lo, hi = (qb.lo[k], qb.hi[k]) if t < tf else (res.trajectory.q[-1], res.trajectory.q[-1])
        worst_q = max(worst_q, float(np.max(np.maximum(lo - pub.e[k] - q, q - hi - pub.e[k]))))
        n += 1
    return n, worst_tau, worst_q


def requests(n: int, seed: int = 7) -> list[HitRequest]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        t = 10.0 + 3.0 * i + rng.uniform(0.0, 1e-3)  # off the 1 ms grid
        x = np.add(PAPER_HIT, np.r_[rng.uniform(-0.03, 0.03, 2), 0.0])
        v = np.add(PAPER_HIT_VELOCITY, np.r_[rng.uniform(-0.2, 0.2, 2), 0.0])
        out.append(HitRequest("left", t, t + rng.uniform(0.45, 0.6), x, v))
    return out


@pytest.mark.parametrize("req", requests(3), ids=lambda r: f"t_hit={r.t_hit:.5f}")
def test_every_command_of_a_plan_and_its_re_deformation_is_certified(cell, req):
    op = online(cell)
    first = handle(op, req, req.t_request)
    now2 = first.t_start + 0.1 + 3e-4  # while the first plan runs, off the grid
    moved = HitRequest("left", now2, req.t_hit, np.add(req.x, [0.01, 0.0, 0.0]), req.xd)
    second = handle(op, moved, now2)
    assert second.t_start < req.t_hit  # a re-deformation of the running plan, not a new one
    t0_ns = int(np.floor(req.t_request * 1e3)) * DT_NS
    end = certified_until(second.t_final, certified_bounds(second.result).t)
    assert end > second.t_final + 0.4  # the hold is certified too
    ticks = track(cell, [first, second], t0_ns, int(np.ceil(end * 1e3)) * DT_NS)
    for d, last in ((first, second.t_start), (second, end)):
        n, worst_tau, worst_q = excess(d, [x for x in ticks if x[0] * 1e-9 < last], last)
        assert n >= 90, n
        assert worst_tau <= 0.0, f"plan {d.plan_id}: a command {worst_tau:.3g} Nm outside its certified [tau]"
        assert worst_q <= 0.0, f"plan {d.plan_id}: an angle {worst_q:.3g} rad outside [q_d] + [-e, e]"

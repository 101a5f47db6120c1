"""The sampled loop's own tracking error (volley_planner.bounds.sampled_loop) against MuJoCo.

The plant is the cell's MuJoCo model (1 ms semi-implicit steps); the controller is CT + PD on
the Pinocchio model of the same cell (RNEA at q̈_d + u, viscous friction), its torque held for
a step, as the ct_pd_controller does. Nothing here uses the planner's closed-form dynamics.
"""

import numpy as np
import pytest

from volley_planner.algorithm1 import algorithm1 as a1
from volley_planner.algorithm1.types import PlanningInput, ReturnToRest, TaskState
from volley_planner.bounds.arm_dynamics import ArmDynamics
from volley_planner.database.motion_database import MotionDatabase, source_directory
from volley_planner.database.optimal_motion import PAPER_HIT, PAPER_HIT_VELOCITY, PAPER_REST, PAPER_T_FINAL, PAPER_T_HIT
from volley_planner.bounds.sampled_loop import (
    LoopError,
    SampledLoop,
    hermite_reference,
    point_indices,
    sampled_loop_error,
)
from volley_planner.bounds.torque_bounds import PDGains


def run_mujoco(cell, arm, q_d, qd_d, qdd_d, gains=PDGains(), tracked=None, initial=None):
    """CT + PD at every sample (1 ms) on MuJoCo, from the reference's first state: the
    measured e, ė (against q_d) and the commanded torques at the samples (all but the last).
    ``tracked``: (q, qd, qdd) the controller tracks instead of the samples (its
    interpolation through the trajectory points); ``initial``: (e, ė) to start from."""
    q_c, qd_c, qdd_c = (q_d, qd_d, qdd_d) if tracked is None else tracked
    import mujoco
    import pinocchio as pin

    data_pin = arm.data()
    idx = cell.arms["left"]
    d = cell.make_data()
    e0, ed0 = (0.0, 0.0) if initial is None else initial
    d.qpos[idx.qpos], d.qvel[idx.dof] = q_d[0] + e0, qd_d[0] + ed0
    mujoco.mj_forward(cell.model, d)
    e, ed, tau = [], [], []
    for k in range(len(q_d) - 1):
        q, qd = d.qpos[idx.qpos].copy(), d.qvel[idx.dof].copy()
        u = -gains.kp * (q - q_c[k]) - gains.kv * (qd - qd_c[k])
        t = pin.rnea(arm.model, data_pin, q, qd, qdd_c[k] + u) + arm.viscous_friction * qd
        e.append(q - q_d[k]), ed.append(qd - qd_d[k]), tau.append(t)
        d.ctrl[idx.ctrl] = t
        mujoco.mj_step(cell.model, d)
    return np.array(e), np.array(ed), np.array(tau)


def smooth_reference(cell, n=2001, dt=1e-3, t=None):
    """Each joint swings about rest, amplitude ramped in over 0.2 s (q, q̇, q̈ exact), at
    ``t`` (default every ``dt``, ``n`` samples)."""
    t = np.arange(n) * dt if t is None else np.asarray(t, float)
    amp, w = np.array([0.15, 0.2, 0.25]), np.array([4.0, 5.0, 6.0])
    r = 1.0 - np.exp(-((t / 0.2) ** 2))
    rd = 2.0 * t / 0.04 * np.exp(-((t / 0.2) ** 2))
    rdd = (2.0 / 0.04 - 4.0 * t * t / 0.04**2) * np.exp(-((t / 0.2) ** 2))
    tt, r, rd, rdd = t[:, None], r[:, None], rd[:, None], rdd[:, None]
    s, c = np.sin(w * tt), np.cos(w * tt)
    q = cell.rest_q("left") + amp * r * s
    qd = amp * (rd * s + r * w * c)
    qdd = amp * (rdd * s + 2.0 * rd * w * c - r * w * w * s)
    return t, q, qd, qdd


def test_the_predicted_error_is_the_error_mujoco_produces(cell, arm):
    t, q, qd, qdd = smooth_reference(cell)
    e, ed, _ = run_mujoco(cell, arm, q, qd, qdd)
    pred = sampled_loop_error(t, q, qd, qdd, PDGains(), ArmDynamics.from_cell(cell))
    size = np.abs(e).max(axis=0)
    # the loop's error is real (0.1-0.4 mrad here, the continuous certificate says 0) ...
    assert np.all(size > 5e-5)
    # ... and the recursion predicts it (measured: within 3e-4 of its size; 7 % without
    # the implicit damping)
    np.testing.assert_array_less(np.abs(pred.e[:-1] - e).max(axis=0), 2e-3 * size)
    np.testing.assert_array_less(np.abs(pred.ed[:-1] - ed).max(axis=0), 2e-3 * np.abs(ed).max(axis=0))
    rough = sampled_loop_error(
        t, q, qd, qdd, PDGains(), ArmDynamics.from_cell(cell), SampledLoop(implicit_damping=False)
    )
    assert np.abs(rough.e[:-1] - e).max() > 10 * np.abs(pred.e[:-1] - e).max()


def test_the_prediction_carries_an_initial_error(cell, arm):
    """From a 2 mrad / 30 mrad/s error the prediction follows MuJoCo's loop."""
    t, q, qd, qdd = smooth_reference(cell, n=801)
    initial = (np.array([2e-3, -1e-3, 1.5e-3]), np.array([0.03, -0.02, 0.01]))
    pred = sampled_loop_error(t, q, qd, qdd, PDGains(), ArmDynamics.from_cell(cell), initial=initial)
    e, ed, _ = run_mujoco(cell, arm, q, qd, qdd, initial=initial)
    np.testing.assert_allclose(pred.e[0], initial[0])
    # (the implicit damping of the PD part, left out of the recursion, weighs more here: the
    # initial error's PD answer is large; measured 2.4e-3 of |ė| on joint 3)
    np.testing.assert_array_less(np.abs(pred.e[:-1] - e).max(axis=0), 5e-3 * np.abs(e).max(axis=0))
    np.testing.assert_array_less(np.abs(pred.ed[:-1] - ed).max(axis=0), 5e-3 * np.abs(ed).max(axis=0))
    np.testing.assert_array_equal(pred.state_at(t[5])[0], pred.e[5])


def test_on_grid_takes_the_hull_from_the_sample_before_to_the_sample_after_each_interval():
    rng = np.random.default_rng(4)
    t = np.arange(300) * 1e-3
    x = rng.normal(size=(300, 3))
    g = PDGains()
    err = LoopError(t, x, 2 * x, 3 * x, SampledLoop(relative_margin=0.0, absolute_margin=0.0), g.kp, g.kv)
    grid = np.unique(np.r_[0.0, np.sort(rng.uniform(0.0, t[-1], 60)), t[-1], 0.1, 0.1005, 0.1007])
    off = err.on_grid(grid)
    for i in range(grid.size - 1):
        a = np.flatnonzero(t <= grid[i] + 1e-12)[-1]
        b = np.flatnonzero(t >= grid[i + 1] - 1e-12)[0]
        np.testing.assert_array_equal(off.e.lo[i], x[a : b + 1].min(axis=0))
        np.testing.assert_array_equal(off.e.hi[i], x[a : b + 1].max(axis=0))
        np.testing.assert_array_equal(off.u.hi[i], 3 * x[a : b + 1].max(axis=0))
    wide = LoopError(t, x, x, x, SampledLoop(relative_margin=0.1, absolute_margin=1e-6), g.kp, g.kv).on_grid(grid)
    assert np.all(wide.e.hi - off.e.hi >= 0.1 * np.abs(off.e.hi) + 1e-6 - 1e-15)


def controller_reference(tr, t_hit, period):
    """The ct_pd_controller's own interpolation (volley_control.reference) through the points
    the planner sends, at the 1 ms samples."""
    from volley_control.reference import JointTrajectory

    idx = point_indices(tr.t, t_hit, period)
    ns = np.round(tr.t * 1e9).astype(np.int64)
    ref = JointTrajectory(ns[idx], tr.q[idx], tr.qd[idx], tr.qdd[idx])
    got = [ref.sample(int(t)) for t in ns]
    return tuple(np.array([getattr(g, f) for g in got]) for f in ("q", "qd", "qdd"))


@pytest.fixture(scope="module")
def planned(cell):
    """Three plans with the sampled loop of 5 ms points: near the paper request and the paper
    request from rest, and a re-deformation 0.1 s into the first; with the same plans'
    bounds for the continuous loop alone."""
    db = MotionDatabase.load(source_directory())
    planner = a1.Algorithm1(db, cell, sampled_loop=SampledLoop(point_period=0.005))
    plain = a1.Algorithm1(db, cell)

    def request(hit, velocity):
        return PlanningInput(
            current_time=0.0,
            start_state=TaskState(PAPER_REST),
            hit_state=TaskState(hit, velocity),
            t_hit=PAPER_T_HIT,
            return_to_rest=ReturnToRest(t_final=PAPER_T_FINAL),
            compute_budget=10.0,
        )

    near = request(np.add(PAPER_HIT, (-0.03, 0.04, 0.0)), np.add(PAPER_HIT_VELOCITY, (-0.12, 0.16, 0)))
    first = planner.plan(near)
    assert first.feasible
    again = PlanningInput(
        current_time=0.1,
        start_state=first.motion.state(0.1),
        hit_state=TaskState(np.add(PAPER_HIT, (-0.01, 0.04, 0.0)), PAPER_HIT_VELOCITY),
        t_hit=PAPER_T_HIT,
        return_to_rest=ReturnToRest(t_final=PAPER_T_FINAL),
        compute_budget=10.0,
        motion_start_time=0.0,
    )
    inputs = [near, request(PAPER_HIT, PAPER_HIT_VELOCITY), again]
    return [(inp, planner.plan(inp), plain.plan(inp)) for inp in inputs]


def test_hermite_reference_is_the_controllers_interpolation(planned):
    inp, res, _ = planned[0]
    tr = res.trajectory
    mine = hermite_reference(tr.t, tr.q, tr.qd, tr.qdd, point_indices(tr.t, inp.t_hit, 0.005))
    theirs = controller_reference(tr, inp.t_hit, 0.005)
    # (at the final sample the controller already holds rest: q̈ = 0 there, a step the referee
    # leaves out as a plan boundary)
    for a, b, tol in zip(mine, theirs, (1e-12, 1e-9, 1e-6)):
        np.testing.assert_allclose(a[:-1], b[:-1], rtol=0, atol=tol)
    # between the points it is not the certified motion (bench/planner_latency.py: ~1 rad/s^2)
    assert np.abs(mine[2] - tr.qdd).max() > 0.01


def test_the_certified_bounds_hold_every_torque_mujoco_commands(cell, arm, planned):
    """The planned motions tracked on MuJoCo by CT + PD through the controller's interpolation
    of the 5 ms points: every commanded torque inside its interval's bound, every measured
    |e| within e_total. The continuous loop alone bounds e by 0 and leaves the PD torque out."""
    loop_torque = []
    for inp, res, plain in planned:
        assert res.feasible and res.bounds.loop is not None
        tr, tb = res.trajectory, res.bounds
        e, _, tau = run_mujoco(cell, arm, tr.q, tr.qd, tr.qdd, tracked=controller_reference(tr, inp.t_hit, 0.005))
        k = res.kinematics.grid.interval_of(tr.t[:-1])
        assert np.all(tau >= tb.tau.lo[k]) and np.all(tau <= tb.tau.hi[k])
        assert np.all(np.abs(e) <= tb.e_total[k])
        loop_torque.append(np.abs(tau - tr.tau[:-1]).max())
        if inp.start_state.xd is None or not np.any(inp.start_state.xd):
            assert plain.feasible and np.all(plain.bounds.e == 0.0)
    assert max(loop_torque) > 1e-3


def test_a_sampled_loop_must_run_at_the_sampling_period(cell):
    db = MotionDatabase.load(source_directory())
    with pytest.raises(ValueError, match="sampled loop's dt"):
        a1.Algorithm1(db, cell, warm_start=False, sampled_loop=SampledLoop(dt=2e-3))
    with pytest.raises(ValueError, match="dt must be > 0"):
        SampledLoop(dt=0.0)
    with pytest.raises(ValueError, match="margins"):
        SampledLoop(relative_margin=-0.1)


def test_after_the_end_the_prediction_is_the_held_arms_error(cell, arm, planned):
    """After a plan's last sample the controller holds its last point (zero velocity and
    acceleration; the return's own acceleration at the end steps to 0): state_at is the
    discrete free response MuJoCo's held arm shows, which a plan chained after it starts
    from (OnlinePlanner.predicted_loop_state)."""
    inp, res, _ = planned[1]
    tr = res.trajectory
    n_hold = 120
    t = np.r_[tr.t, tr.t[-1] + np.arange(1, n_hold + 1) * 1e-3]
    qi, qdi, qddi = controller_reference(tr, inp.t_hit, 0.005)
    hold = lambda x, v: np.r_[x, np.repeat(v[None], n_hold, axis=0)]  # noqa: E731
    zero = np.zeros(3)
    e, ed, _ = run_mujoco(
        cell,
        arm,
        hold(tr.q, tr.q[-1]),
        hold(tr.qd, zero),
        hold(tr.qdd, zero),
        tracked=(hold(qi, tr.q[-1]), hold(qdi, zero), hold(qddi, zero)),
    )
    err = res.loop_error
    assert np.abs(e[len(tr.t) + 20]).max() > 1e-4  # the step at the end leaves an error
    size, size_d = np.abs(e).max(), np.abs(ed).max()
    for steps in (1, 20, 100):
        e_s, ed_s = err.state_at(tr.t[-1] + steps * 1e-3)
        k = len(tr.t) - 1 + steps
        np.testing.assert_allclose(e_s, e[k], rtol=0, atol=5e-3 * size)
        np.testing.assert_allclose(ed_s, ed[k], rtol=0, atol=5e-3 * size_d)
    assert t.size == len(e) + 1


def test_a_plan_switch_between_steps_starts_the_loop_off_by_the_old_acceleration(cell, arm):
    """The new reference starts at t0 = 99.6 ms, between the simulator's steps: the controller
    takes it over at 100 ms, so the old reference acceleration (here 6-10 rad/s^2 off the
    new one's) acts 0.4 ms longer. With qdd_before the prediction (on the plan's samples,
    0.4 ms ahead) follows MuJoCo's loop; without it, it misses the jump of ė."""
    import mujoco
    import pinocchio as pin

    dt, t0, n = 1e-3, 0.0996, 300
    t_plan = t0 + np.arange(n) * dt
    q, qd, qdd = smooth_reference(cell, t=t_plan)[1:]
    a_old = qdd[0] + np.array([-6.0, 8.0, -10.0])  # (the torque stays within the actuators' range)
    t_s = 0.099  # the last step under the old reference
    q_s = q[0] + qd[0] * (t_s - t0) + 0.5 * a_old * (t_s - t0) ** 2
    qd_s = qd[0] + a_old * (t_s - t0)
    g, data_pin, idx = PDGains(), arm.data(), cell.arms["left"]
    d = cell.make_data()
    d.time = t_s
    d.qpos[idx.qpos], d.qvel[idx.dof] = q_s, qd_s
    mujoco.mj_forward(cell.model, d)
    t_sim = t_s + np.arange(n) * dt  # 99, 100, 101, ... ms
    refs = [(q_s, qd_s, a_old)] + list(zip(*smooth_reference(cell, t=t_sim[1:])[1:]))
    e = []
    for k, (rq, rqd, rqdd) in enumerate(refs):
        qm, qdm = d.qpos[idx.qpos].copy(), d.qvel[idx.dof].copy()
        if k:
            e.append(np.r_[qm - rq, qdm - rqd])
        u = -g.kp * (qm - rq) - g.kv * (qdm - rqd)
        d.ctrl[idx.ctrl] = pin.rnea(arm.model, data_pin, qm, qdm, rqdd + u) + arm.viscous_friction * qdm
        mujoco.mj_step(cell.model, d)
    e = np.array(e)[:-1]  # at 100, 101, ... ms
    dyn = ArmDynamics.from_cell(cell)
    residual = {}
    for name, before in (("with", a_old), ("without", None)):
        pred = sampled_loop_error(t_plan, q, qd, qdd, g, dyn, qdd_before=before)
        # the prediction at the controller's steps: between the plan's samples (0.4 ms apart)
        at = np.array([np.interp(t_sim[1 : len(e) + 1], pred.t, x) for x in np.c_[pred.e, pred.ed].T]).T
        residual[name] = np.abs(at - e).max(axis=0)
    size = np.abs(e).max(axis=0)
    print(
        f"\nswitch 0.4 ms late: residual / size with qdd_before {np.round(residual['with'] / size, 4)}, "
        f"without {np.round(residual['without'] / size, 4)}"
    )
    np.testing.assert_array_less(residual["with"], 0.05 * size)  # measured 0.3-3 %
    assert np.all(residual["without"] > 5 * residual["with"])

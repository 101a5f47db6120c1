"""The online layer of the deformation planner (issue #6): volley_planner.online.online_planner.

Real Algorithm 1 and motion database throughout; the controller's side is the real
volley_control.reference (quintic Hermite interpolation, splice rule with its default
continuity tolerances). ``pytest -s`` prints the measured interpolation errors.
"""

import json
import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "volley_control"))

from volley_control.reference import JointTrajectory, Reference, TrajectoryError, hold  # noqa: E402
from volley_planner.algorithm1 import algorithm1 as a1
from volley_planner.algorithm1.certify import HOLD_EDGES
from volley_planner.bounds.arm_dynamics import ArmDynamics  # noqa: E402
from volley_common.hit_request import HitRequest  # noqa: E402
from volley_planner.database.motion_database import MotionDatabase, source_directory  # noqa: E402
from volley_planner.online.config import OnlineConfig, ReplanThresholds
from volley_planner.online.decision import FEASIBILITY_KEYS, HELD, IGNORED, interpolation_error, point_indices
from volley_planner.online.online_planner import OnlinePlanner
from volley_planner.database.optimal_motion import PAPER_HIT, PAPER_HIT_VELOCITY  # noqa: E402

NOW = 10.0
LEAD = 0.7
BUDGET = 0.2  # generous: the machine is shared (Algorithm 1 takes ~5 ms on an idle core)
# the controller's defaults (ct_pd_controller.yaml)
TOL_Q, TOL_QD, MAX_LAG_NS = 0.01, 0.1, 5_000_000


@pytest.fixture(scope="module")
def cell():
    from volley_description import load_cell

    return load_cell()


@pytest.fixture(scope="module")
def planner(cell):
    return a1.Algorithm1(MotionDatabase.load(source_directory()), cell)


def online(planner, robot="left", **kw):
    """The planner these tests drive: a fixed compute budget (no longer one for a later start)."""
    kw.setdefault("compute_budget", BUDGET)
    kw.setdefault("max_compute_budget", 0.0)
    return OnlinePlanner(planner, robot, OnlineConfig(**kw))


def request(robot="left", t=NOW, lead=LEAD, hit=PAPER_HIT, velocity=PAPER_HIT_VELOCITY):
    return HitRequest(robot, t, t + lead, np.asarray(hit, float), np.asarray(velocity, float))


def controller_interpolation(times_ns, q, qd, qdd):
    traj = JointTrajectory(times_ns, q, qd, qdd)

    def f(t_ns):
        s = traj.sample(t_ns)
        return s.q, s.qd, s.qdd

    return f


def answer(op, d, accepted):
    """The controller's trajectory_status answer to decision ``d``'s published trajectory."""
    return op.controller_answered(d.trajectory.start_ns, len(d.trajectory.times_from_start_ns), accepted)


def controller_trajectory(arrays):
    return JointTrajectory(
        arrays.start_ns + arrays.times_from_start_ns, arrays.positions, arrays.velocities, arrays.accelerations
    )


# ---------------------------------------------------------------------- from rest
def test_request_from_rest_executes_with_points_at_hit_and_end(planner, cell):
    op = online(planner)
    d = op.handle(request(), NOW)
    assert d.verdict == "execute" and d.kind == "execute" and not d.reasons, d.reasons
    res, tr, arr = d.result, d.result.trajectory, d.trajectory
    # start: on the 1 ms grid ending at t_hit, at least the compute budget after now, and from
    # rest at most max_swing_duration before the hit (the arm waits at rest before)
    earliest = max(NOW + BUDGET, NOW + LEAD - op.config.max_swing_duration)
    assert earliest - 1e-9 <= d.t_start < earliest + 1e-3
    assert (NOW + LEAD - d.t_start) / 1e-3 == pytest.approx(round((NOW + LEAD - d.t_start) / 1e-3), abs=1e-6)
    assert tr.t[0] == d.t_start and d.t_final == tr.t[-1] == res.motion.times[-1]
    # from rest, and the controller's idea of rest
    np.testing.assert_allclose(arr.positions[0], cell.rest_q("left"), atol=1e-12)
    np.testing.assert_allclose(arr.velocities[0], 0.0, atol=1e-12)
    # the hit, the sample before it and the end are points, exactly
    t_pts = arr.start_ns + arr.times_from_start_ns
    for t in (NOW + LEAD, NOW + LEAD - 1e-3, d.t_final):
        assert int(round(t * 1e9)) in t_pts.tolist()
    h = tr.index_of(NOW + LEAD)
    j = int(np.flatnonzero(arr.indices == h)[0])
    kin = cell.kinematics()
    np.testing.assert_allclose(kin.forward(arr.positions[j])[:2], PAPER_HIT[:2], atol=1e-9)
    np.testing.assert_allclose(kin.jacobian(arr.positions[j]) @ arr.velocities[j], PAPER_HIT_VELOCITY, atol=1e-9)
    assert np.all(np.diff(arr.times_from_start_ns) > 0) and arr.times_from_start_ns[0] == 0
    assert len(arr.indices) < len(tr.t) / 4  # 5 ms spacing
    assert op.plan_at(NOW + LEAD).plan_id == d.plan_id == 1
    assert op.counts["execute"] == 1 and op.counts["requests"] == 1


def test_feasibility_record_exact_format(planner):
    op = online(planner)
    d = op.handle(request(), NOW)
    v = dict(d.feasibility_values())
    assert [k for k, _ in d.feasibility_values()] == list(FEASIBILITY_KEYS)
    assert v["plan_id"] == "1" and v["verdict"] == "execute" and v["motion_id"] == "paper_example"
    assert v["return_scale"] == "1"  # the motion's own return
    assert v["bound_method"] == "analytic" and float(v["compute_time_ms"]) > 0 and v["stop_kind"] == ""
    assert float(v["t_request"]) == NOW and float(v["t_hit"]) == NOW + LEAD
    assert float(v["t_start"]) == pytest.approx(d.t_start, abs=1e-9)
    assert float(v["t_final"]) == pytest.approx(d.t_final, abs=1e-9)
    np.testing.assert_allclose(json.loads(v["min_margin"]), d.result.min_margin)
    assert json.loads(v["reasons"]) == []
    b = json.loads(v["bounds"])
    tb, hold = d.result.bounds, d.result.hold
    k, kh = tb.tau.lo.shape[0], hold.tau.lo.shape[0]  # the plan's intervals, then the hold's
    assert len(b["t"]) == k + kh + 1 and np.shape(b["lo"]) == np.shape(b["hi"]) == (k + kh, 3)
    np.testing.assert_array_equal(b["t"][: k + 1], tb.grid_times)  # JSON floats round-trip exactly
    np.testing.assert_array_equal(b["t"][k:], hold.grid_times)
    np.testing.assert_array_equal(b["lo"], np.vstack([tb.tau.lo, hold.tau.lo]))
    np.testing.assert_array_equal(b["hi"], np.vstack([tb.tau.hi, hold.tau.hi]))
    assert b["t"][0] == pytest.approx(d.t_start) and b["t"][k] == pytest.approx(d.t_final)
    assert b["t"][-1] == pytest.approx(d.t_final + HOLD_EDGES[-1])
    # the nominal torques of the samples are inside the published bounds
    tr = d.result.trajectory
    i = np.clip(np.searchsorted(b["t"], tr.t, side="right") - 1, 0, k - 1)
    assert np.all(tr.tau >= np.array(b["lo"])[i] - 1e-9) and np.all(tr.tau <= np.array(b["hi"])[i] + 1e-9)
    assert "execute paper_example" in d.message


@pytest.mark.parametrize("period", [0.001, 0.005, 0.01])
def test_controller_interpolation_error_is_small(planner, cell, period):
    """The controller's quintic Hermite through the points against the certified 1 ms samples
    (the last sample excluded: after t_final the controller holds with q̈ = 0, see below)."""
    op = online(planner, trajectory_point_period=period)
    d = op.handle(request(), NOW)
    tr, arr = d.result.trajectory, d.trajectory
    body = a1.JointTrajectorySamples(tr.t[:-1], tr.q[:-1], tr.qd[:-1], tr.qdd[:-1], tr.tau[:-1])
    e = interpolation_error(body, arr, controller_interpolation)
    dyn = ArmDynamics.from_cell(cell)
    v = e["values"]
    dtau = np.abs(dyn.inverse_dynamics(v[:, 0], v[:, 1], v[:, 2]) - body.tau).max(axis=0)
    kin = cell.kinematics()
    paddle = max(np.linalg.norm(kin.forward(a)[:2] - kin.forward(b)[:2]) for a, b in zip(v[:, 0], body.q))
    print(
        f"\npoints every {period * 1e3:.0f} ms ({len(arr.indices)} points): max |Δq| {e['q'].max():.2e} rad, "
        f"|Δq̇| {e['qd'].max():.2e} rad/s, |Δq̈| {e['qdd'].max():.2e} rad/s^2, paddle {paddle * 1e3:.2e} mm, "
        f"|Δτ| {dtau.max():.3f} Nm"
    )
    if period <= 0.0011:
        assert e["q"].max() == 0.0 and e["qdd"].max() < 1e-9  # every sample a point: exact
    # small against the controller's tracking (< 1 mm, test_controller) and its continuity tolerances
    assert paddle < 1e-5 and e["q"].max() < 1e-4 and e["qd"].max() < TOL_QD / 10
    assert dtau.max() < 0.5


def test_point_indices():
    t = 1.0 + np.arange(0, 101) * 1e-3  # 1.000 .. 1.100
    idx = point_indices(t, 1.0371, 0.01)  # hit not on the grid: no extra point
    assert idx.tolist() == list(range(0, 101, 10))
    idx = point_indices(t, t[37], 0.01)
    assert {0, 36, 37, 100} <= set(idx.tolist()) and len(idx) == 13
    idx = point_indices(t[:96], t[37], 0.01)  # the end is a point even off the spacing
    assert idx[-1] == 95


# ---------------------------------------------------------------------- re-deformation
def test_updated_request_mid_motion_redeforms_continuously(planner, cell):
    op = online(planner)
    first = op.handle(request(), NOW)
    ref = Reference(hold(cell.rest_q("left")))
    ref.splice(controller_trajectory(first.trajectory), int(NOW * 1e9), TOL_Q, TOL_QD, MAX_LAG_NS)
    t1 = NOW + 0.3  # mid-swing (the first plan starts at NOW + 0.2)
    moved = np.add(PAPER_HIT, (0.02, -0.01, 0.0))
    second = op.handle(request(t=t1, lead=NOW + LEAD - t1, hit=moved), t1)
    assert second.verdict == "execute", second.reasons
    assert second.plan_id == 2 and second.motion_start_time == first.t_start  # same swing
    assert second.result.motion_id == first.result.motion_id
    # starts from the first plan's desired state at its start time
    s = first.result.motion.state(second.t_start)
    np.testing.assert_allclose(second.result.task.x[0], s.x, atol=1e-12)
    np.testing.assert_allclose(second.result.task.xd[0], s.xd, atol=1e-12)
    # the controller accepts it: continuous with the reference it is following
    ref.splice(controller_trajectory(second.trajectory), int(round(t1 * 1e9)), TOL_Q, TOL_QD, MAX_LAG_NS)
    here = controller_trajectory(first.trajectory).sample(second.trajectory.start_ns)
    assert np.abs(second.trajectory.positions[0] - here.q).max() < 1e-5
    assert np.abs(second.trajectory.velocities[0] - here.qd).max() < 1e-3
    # and hits the moved point
    h = second.result.trajectory.index_of(NOW + LEAD)
    np.testing.assert_allclose(cell.kinematics().forward(second.result.trajectory.q[h])[:2], moved[:2], atol=1e-9)
    assert op.plan_at(NOW + LEAD).plan_id == 2


def test_request_within_thresholds_is_ignored_while_active(planner):
    op = online(planner)
    assert op.handle(request(), NOW).verdict == "execute"
    near = request(t=NOW + 0.05, lead=LEAD - 0.05 + 0.001, hit=np.add(PAPER_HIT, (0.001, 0.0, 0.0)))
    d = op.handle(near, NOW + 0.05)
    assert d.verdict == IGNORED and d.plan_id is None and op.counts[IGNORED] == 1
    far = request(t=NOW + 0.05, lead=LEAD - 0.05, hit=np.add(PAPER_HIT, (0.01, 0.0, 0.0)))
    assert op.handle(far, NOW + 0.05).verdict == "execute"
    # after the plan ended the same request is planned again (from rest)
    later = NOW + 2.0
    d = op.handle(request(t=later), later)
    assert d.verdict == "execute" and d.motion_start_time == d.t_start
    np.testing.assert_allclose(d.result.task.x[0], planner.rest, atol=1e-12)
    th = ReplanThresholds()
    assert th.same(request(), request()) and not th.same(request(), request(lead=LEAD + 0.01))
    assert not th.same(request(), request(velocity=np.add(PAPER_HIT_VELOCITY, (0, 0, 0.5))))


def test_desired_state_falls_back_to_rest(planner):
    op = online(planner)
    np.testing.assert_array_equal(op.desired_state(NOW).x, planner.rest)
    d = op.handle(request(), NOW)
    mid = NOW + 0.3
    np.testing.assert_allclose(op.desired_state(mid).x, d.result.motion.state(mid).x)
    np.testing.assert_array_equal(op.desired_state(d.t_final + 0.01).x, planner.rest)
    assert op.plan_at(d.t_final + 0.01) is None


# ---------------------------------------------------------------------- stops
def test_stale_request_stops_without_planning(planner):
    op = online(planner)
    d = op.handle(request(t=NOW, lead=0.03), NOW + 0.01)  # hit 20 ms ahead, budget 200 ms
    assert d.verdict == "stop" and d.kind == "stale" and d.result is None and d.trajectory is None
    assert "stale" in d.reasons[0] and "compute budget" in d.reasons[0]
    v = dict(d.feasibility_values())
    assert v["verdict"] == "stop" and "bounds" not in v and json.loads(v["min_margin"]) == [None] * 3
    assert json.loads(v["reasons"]) == d.reasons and v["t_final"] == "nan"
    assert d.message.startswith("stop (stale)")
    assert op.counts["stale"] == 1 and op.active is None
    d = op.handle(request(t=NOW, lead=0.5), NOW + 0.6)  # hit in the past
    assert d.kind == "stale"


def test_infeasible_request_stops_with_reasons_and_keeps_the_current_plan(planner):
    op = online(planner)
    first = op.handle(request(), NOW)
    t1 = NOW + 0.1
    d = op.handle(request(t=t1, lead=NOW + LEAD - t1, velocity=(-8.0, 0.0, 0.0)), t1)
    assert d.verdict == "stop" and d.kind == "infeasible" and d.trajectory is None
    assert d.reasons and all(isinstance(r, str) and r for r in d.reasons)
    v = dict(d.feasibility_values())
    assert json.loads(v["reasons"]) == d.reasons and "bounds" not in v and v["motion_id"] == ""
    assert v["stop_kind"] == "infeasible"
    assert d.message == d.result.summary() and d.message.startswith("stop")
    assert op.active.plan_id == first.plan_id  # the certified plan goes on
    # the same request again is not re-planned (no storm of stops)
    again = op.handle(request(t=t1 + 0.004, lead=NOW + LEAD - t1 - 0.004, velocity=(-8.0, 0.0, 0.0)), t1 + 0.004)
    assert again.verdict == IGNORED


def test_late_commit_becomes_a_stop(planner):
    op = online(planner)
    d = op.decide(request(), NOW)
    assert d.verdict == "execute" and op.active is None  # not active before commit
    d = op.commit(d, latest_sim_time=d.t_start - 0.0001)  # the sim is already at the start
    assert d.verdict == "stop" and d.kind == "late" and d.trajectory is None and "late" in d.reasons[0]
    assert op.active is None and op.counts["late"] == 1
    assert d.message.startswith("stop (late)")
    # no sim time seen: a slow wall clock, 300 ms of computing at real-time factor 1, passes
    # the start (200 ms after now)
    wall = [0.0]
    op2 = OnlinePlanner(
        planner, "left", OnlineConfig(compute_budget=BUDGET, max_compute_budget=0.0), wall_clock=lambda: wall[0]
    )
    d = op2.decide(request(), NOW)
    wall[0] = 0.3
    d = op2.commit(d)
    assert d.kind == "late" and d.compute_time == pytest.approx(0.3)
    # but the latest sim time seen wins over the estimate
    d = op2.decide(request(t=NOW + 5), NOW + 5)
    wall[0] = 0.6
    assert op2.commit(d, latest_sim_time=NOW + 5.01).verdict == "execute"


def test_spent_budget_stops(db_cell=None):
    from volley_description import load_cell

    ticks = iter(range(10**6))
    slow = a1.Algorithm1(
        MotionDatabase.load(source_directory()), load_cell(), warm_start=False, clock=lambda: next(ticks) * 1e-3
    )  # 1 ms per reading
    op = OnlinePlanner(slow, "left", OnlineConfig(compute_budget=0.006, publish_reserve=0.002, max_compute_budget=0.0))
    d = op.handle(request(), NOW)
    assert d.verdict == "stop" and d.kind == "compute_budget"
    assert any("compute budget" in r for r in d.reasons)
    assert op.last_stopped is None  # may be retried


def test_budget_in_sim_seconds_with_a_sim_clock():
    """budget_clock 'sim': in lockstep the sim (and the arm) moves slower than the wall clock,
    so Algorithm 1 may compute until compute_budget - min_start_lead - publish_reserve sim
    seconds passed. The same slow computation that spends a 6 ms wall budget (1 ms per
    reading of the planner's clock) executes when the sim advanced 0.1 ms per reading, and
    stops once the sim clock says the budget is spent."""
    from volley_description import load_cell

    ticks = iter(range(10**6))
    slow = a1.Algorithm1(
        MotionDatabase.load(source_directory()), load_cell(), warm_start=False, clock=lambda: next(ticks) * 1e-3
    )  # 1 ms per reading
    cfg = OnlineConfig(compute_budget=0.006, publish_reserve=0.002, min_real_time_factor=1e-6, max_compute_budget=0.0)
    assert cfg.sim_budget == pytest.approx(0.006 - 0.0005 - 0.002)
    reads = []

    def lockstep_sim():  # 0.1 ms of sim time per reading
        reads.append(None)
        return NOW + 1e-4 * len(reads)

    d = OnlinePlanner(slow, "left", cfg).decide(request(), NOW, sim_clock=lockstep_sim)
    assert d.verdict == "execute", d.reasons
    assert reads, "the sim clock was never read"
    # the sim clock is read while certifying: a sim that jumped past the budget stops it
    d = OnlinePlanner(slow, "left", cfg).decide(request(), NOW, sim_clock=lambda: NOW + 0.004)
    assert d.verdict == "stop" and d.kind == "compute_budget", d.reasons
    # a stalled sim: at least min_real_time_factor sim s per wall s are counted
    stalled = OnlinePlanner(slow, "left", replace(cfg, min_real_time_factor=1.0), wall_clock=lambda: next(ticks) * 1e-3)
    d = stalled.decide(request(), NOW, sim_clock=lambda: NOW)
    assert d.verdict == "stop" and d.kind == "compute_budget", d.reasons
    # a swing from rest starts max_swing_duration before the hit (here 0.25 s from now): with
    # max_compute_budget the time until that start may be used, so the sim that jumped 4 ms
    # does not stop it, one that jumped past the start does
    later = replace(cfg, max_compute_budget=0.2)
    assert later.budgets(0.25) == pytest.approx((0.2 - 0.002, 0.2 - 0.002))
    assert later.budgets(0.004) == pytest.approx((cfg.sim_budget, cfg.wall_budget))  # never below
    d = OnlinePlanner(slow, "left", later).decide(request(), NOW, sim_clock=lambda: NOW + 0.004)
    assert d.verdict == "execute" and d.t_start - NOW == pytest.approx(LEAD - 0.45), d.reasons
    d = OnlinePlanner(slow, "left", later).decide(request(), NOW, sim_clock=lambda: NOW + 0.199)
    assert d.verdict == "stop" and d.kind == "compute_budget", d.reasons
    # budget_clock 'wall' ignores the sim clock: the 6 ms wall budget is spent as before
    d = OnlinePlanner(slow, "left", replace(cfg, budget_clock="wall")).decide(request(), NOW, sim_clock=lockstep_sim)
    assert d.verdict == "stop" and d.kind == "compute_budget", d.reasons


def test_a_plan_the_controller_refused_gives_way_to_the_one_it_replaced(planner):
    """/<robot>/trajectory_status: the controller keeps its motion when it refuses a
    trajectory, so the planner must deform the next request from that motion, not from the
    refused one -- also when the refused one was replaced again before the answer came
    (answer_timeout 0: the requests do not wait for the answers, see the test below)."""
    op = online(planner, controller_answer_timeout=0.0)
    a = op.handle(request(), NOW)
    b = op.handle(request(hit=np.add(PAPER_HIT, [0.01, 0, 0])), NOW + 0.01)
    assert a.verdict == b.verdict == "execute" and op.active.plan_id == b.plan_id

    assert answer(op, a, True) is None and op.active.plan_id == b.plan_id
    assert answer(op, b, False).plan_id == b.plan_id  # b was active: back to a
    assert op.active.plan_id == a.plan_id and op.counts["refused"] == 1
    np.testing.assert_allclose(op.desired_state(NOW + 0.5).x, a.result.motion.state(NOW + 0.5).x)
    # an answer that matches nothing published (another planner's, a repeated one): ignored
    assert answer(op, b, False) is None and op.active.plan_id == a.plan_id and op.counts["refused"] == 1
    # c replaces a, d replaces c; c is refused while d is active (d stays: its own answer
    # decides), then d is refused: back past c (refused) to a
    c = op.handle(request(hit=np.add(PAPER_HIT, [0.02, 0, 0])), NOW + 0.02)
    d = op.handle(request(hit=np.add(PAPER_HIT, [0.03, 0, 0])), NOW + 0.03)
    assert c.verdict == d.verdict == "execute"
    assert answer(op, c, False) is None and op.active.plan_id == d.plan_id
    assert answer(op, d, False).plan_id == d.plan_id and op.active.plan_id == a.plan_id
    assert op.counts["refused"] == 3


def test_a_request_waits_for_the_controllers_answer_to_the_active_plan(planner, cell):
    """A request that comes before the controller answered the active plan is held: deformed
    from that plan it would be refused with it (the CI run of online_planner's docstring).
    Here plan b, a re-deformation of a mid-swing, is refused (it reached the controller after
    its start); the request that came meanwhile is planned from a once the answer is in, and
    the controller's own splice check (volley_control.reference) takes it. Without the hold it
    is deformed from b and the controller refuses it too. A controller that has never answered
    is not waited for, and the wait ends after answer_timeout."""
    hit_b, hit_c = np.add(PAPER_HIT, [0.03, 0, 0]), np.add(PAPER_HIT, [0.0, 0.03, 0])

    def run(answer_timeout):
        op = online(planner, controller_answer_timeout=answer_timeout)
        ref = Reference(hold(cell.rest_q("left")))
        a = op.handle(request(), NOW)  # the swing starts at NOW + 0.25
        ref.splice(controller_trajectory(a.trajectory), int(NOW * 1e9), TOL_Q, TOL_QD, MAX_LAG_NS)
        answer(op, a, True)
        b = op.handle(request(t=NOW + 0.15, lead=LEAD - 0.15, hit=hit_b), NOW + 0.15)
        assert b.verdict == "execute" and b.motion_start_time == a.t_start, b.reasons  # re-deformed from a
        c = op.decide(request(t=NOW + 0.3, lead=LEAD - 0.3, hit=hit_c), NOW + 0.3)
        return op, ref, a, b, c

    op, ref, a, b, c = run(answer_timeout=0.5)
    assert (c.verdict, c.kind, c.plan_id) == ("queued", HELD, None) and op.counts[HELD] == 1, c.reasons
    assert f"plan {b.plan_id}" in c.reasons[0] and op.held is c.request
    assert op.pending_due(NOW + 0.31) is None  # still no answer
    assert answer(op, b, False).plan_id == b.plan_id and op.active.plan_id == a.plan_id
    req = op.pending_due(NOW + 0.31)
    assert req is c.request and op.held is None
    d = op.commit(op.decide(req, NOW + 0.31), NOW + 0.31)  # published at NOW + 0.31
    assert d.verdict == "execute" and d.motion_start_time == a.t_start, d.reasons
    ref.splice(controller_trajectory(d.trajectory), int(round((NOW + 0.31) * 1e9)), TOL_Q, TOL_QD, MAX_LAG_NS)
    # the wait times out: answer_timeout after d's publication the held request is due anyway
    e = op.decide(request(t=NOW + 0.32, lead=LEAD - 0.32, hit=hit_b), NOW + 0.32)
    assert e.kind == HELD
    assert op.pending_due(NOW + 0.31 + 0.45) is None and op.pending_due(NOW + 0.31 + 0.5) is e.request

    # without the hold: c is deformed from the refused b, and the controller refuses it too
    op, ref, a, b, c = run(answer_timeout=0.0)
    assert c.verdict == "execute" and c.motion_start_time == a.t_start
    c = op.commit(c)
    assert answer(op, b, False) is None and op.active.plan_id == c.plan_id  # c's own answer decides
    with pytest.raises(TrajectoryError, match="jumps"):
        ref.splice(controller_trajectory(c.trajectory), int(round((NOW + 0.3) * 1e9)), TOL_Q, TOL_QD, MAX_LAG_NS)

    # no answer ever heard (a controller that does not answer, a replay with a probe): no wait
    op = online(planner)
    op.handle(request(), NOW)
    assert op.handle(request(t=NOW + 0.15, lead=LEAD - 0.15, hit=hit_b), NOW + 0.15).verdict == "execute"


def test_right_arm_plans_in_its_own_base_frame(planner, cell):
    left = online(planner, "left").handle(request("left"), NOW)
    right = online(planner, "right").handle(request("right"), NOW)
    assert right.verdict == "execute"
    np.testing.assert_allclose(right.trajectory.positions, left.trajectory.positions)
    np.testing.assert_allclose(right.trajectory.positions[0], cell.rest_q("right"), atol=1e-12)


def test_config_is_validated():
    with pytest.raises(ValueError, match="bound_method"):
        OnlineConfig(bound_method="fast")
    with pytest.raises(ValueError, match="publish_reserve"):
        OnlineConfig(compute_budget=0.01, publish_reserve=0.02)
    with pytest.raises(ValueError, match="budget_clock"):
        OnlineConfig(budget_clock="cpu")
    with pytest.raises(ValueError, match="min_real_time_factor"):
        OnlineConfig(min_real_time_factor=0.0)
    with pytest.raises(ValueError, match="min_start_lead - publish_reserve"):
        OnlineConfig(compute_budget=0.003, min_start_lead=0.002, publish_reserve=0.0015)
    with pytest.raises(ValueError, match="trajectory_point_period"):
        OnlineConfig(trajectory_point_period=0.0001)
    with pytest.raises(ValueError, match="duration_scales"):
        OnlineConfig(return_duration_scales=(1.0, 0.0))
    assert OnlineConfig(return_duration_scales=[1, 1.25]).return_duration_scales == (1.0, 1.25)
    assert OnlineConfig(
        compute_budget=0.02, max_real_time_factor=0.8, publish_reserve=0.002
    ).wall_budget == pytest.approx(0.023)
    assert math.isfinite(OnlineConfig().wall_budget)


def test_updates_before_and_after_the_swing_starts_stay_continuous_for_the_controller(planner, cell):
    """A request, an update while the arm still waits at rest (the swing starts
    max_swing_duration before the hit), and one after the swing started: every trajectory
    is accepted by the controller's own continuity check (volley_control.reference)."""
    op = online(planner, compute_budget=0.04, max_real_time_factor=0.02)
    ref = Reference(hold(cell.rest_q("left")))
    t_hit = NOW + 0.7  # the swing from rest starts at NOW + 0.25
    x, xd = np.asarray(PAPER_HIT, float), np.asarray(PAPER_HIT_VELOCITY, float)
    starts = []
    for now, dx in ((NOW, 0.0), (NOW + 0.1, 0.004), (NOW + 0.2, 0.008), (NOW + 0.3, 0.012)):
        d = op.handle(HitRequest("left", now, t_hit + dx / 10, x + [dx, 0, 0], xd), now)
        assert d.verdict == "execute", d.reasons
        a = d.trajectory
        ref.splice(
            JointTrajectory(a.start_ns + a.times_from_start_ns, a.positions, a.velocities, a.accelerations),
            int(now * 1e9),
            0.01,
            0.1,
            5_000_000,
        )  # raises on a jump
        starts.append((round(d.t_start, 4), round(d.motion_start_time, 4)))
    # the first three start the swing from rest, max_swing_duration before their hit (the last
    # no later than the swing it replaces), the fourth re-deforms the running swing
    assert starts[0][0] == starts[0][1] == pytest.approx(t_hit - 0.45, abs=1e-9)
    assert all(s == m for s, m in starts[:3]) and starts[2][0] <= starts[1][0]
    assert starts[3][0] > starts[3][1] == starts[2][1]


# ---------------------------------------------------------------------- chaining hits (juggling)
def test_a_later_hit_waits_for_the_active_one_then_chains_from_rest(planner, cell):
    op = online(planner)
    first = op.handle(request(), NOW)  # hit at NOW + 0.7
    assert first.verdict == "execute"
    t1 = NOW + 0.35  # mid-swing: a second puck's request
    gap = first.t_final - first.request.t_hit + 0.45  # the next hit after the return and a full swing
    second_req = request(t=t1, lead=NOW + LEAD + gap - t1)
    d = op.handle(second_req, t1)
    assert d.verdict == "queued" and d.plan_id is None and op.counts["queued"] == 1
    assert op.active.plan_id == first.plan_id  # the running swing is untouched
    # an update of the active hit (within same_hit_window) still re-deforms the active swing
    upd = op.handle(request(t=t1 + 0.01, lead=NOW + LEAD - t1 - 0.01, hit=np.add(PAPER_HIT, (0.01, 0, 0))), t1 + 0.01)
    assert upd.verdict == "execute" and upd.motion_start_time == first.t_start
    # a newer request for the next hit replaces the queued one
    newer = request(t=t1 + 0.02, lead=second_req.t_hit - t1 - 0.02, hit=np.add(PAPER_HIT, (-0.01, 0, 0)))
    assert op.handle(newer, t1 + 0.02).verdict == "queued"
    assert op.pending_due(NOW + LEAD) is None  # the active hit is not over yet
    now = NOW + LEAD + op.config.hit_done_after
    req = op.pending_due(now)
    assert req is newer and op.pending is None
    d = op.handle(req, now)
    assert d.verdict == "execute", d.reasons
    # from rest, after the first motion ended, on the grid ending at the new hit
    assert d.t_start >= upd.t_final - 1e-9
    assert d.request.t_hit - d.t_start <= op.config.max_swing_duration + 1e-9
    np.testing.assert_allclose(d.trajectory.positions[0], cell.rest_q("left"), atol=1e-12)
    np.testing.assert_allclose(d.trajectory.velocities[0], 0.0, atol=1e-12)
    # the controller takes it after the first one: continuous at its start
    ref = Reference(hold(cell.rest_q("left")))
    ref.splice(controller_trajectory(first.trajectory), int(NOW * 1e9), TOL_Q, TOL_QD, MAX_LAG_NS)
    ref.splice(controller_trajectory(upd.trajectory), int(round((t1 + 0.01) * 1e9)), TOL_Q, TOL_QD, MAX_LAG_NS)
    ref.splice(controller_trajectory(d.trajectory), int(round(now * 1e9)), TOL_Q, TOL_QD, MAX_LAG_NS)
    h = d.result.trajectory.index_of(req.t_hit)
    np.testing.assert_allclose(cell.kinematics().forward(d.result.trajectory.q[h])[:2], req.x[:2], atol=1e-9)


def test_another_pucks_request_never_reshapes_the_swing_and_an_earlier_one_takes_it_over(planner):
    """Juggling, with the puck known from the request's topic: puck2's hit 50 ms after the
    active one (inside same_hit_window, which an update of the same puck may move by) is the
    next hit and waits; puck2's hit 50 ms before it comes first, takes the swing over, and the
    displaced request of the first puck is queued to be planned after it."""
    op = online(planner)
    first = op.handle(request(), NOW)  # puck, hit at NOW + 0.7
    assert first.verdict == "execute"
    t1 = NOW + 0.1
    near = replace(request(t=t1, lead=LEAD + 0.05 - 0.1, hit=np.add(PAPER_HIT, (0.02, 0, 0))), puck="puck2")
    d = op.handle(near, t1)
    assert d.verdict == "queued" and op.active.plan_id == first.plan_id and op.pending is near
    # without the puck (same puck), the same request is an update of the active hit
    same = online(planner)
    same.handle(request(), NOW)
    assert same.handle(replace(near, puck="puck"), t1).verdict == "execute"
    early = replace(request(t=t1 + 0.01, lead=LEAD - 0.05 - 0.11, hit=np.add(PAPER_HIT, (0.02, 0, 0))), puck="puck2")
    d = op.handle(early, t1 + 0.01)
    assert d.verdict == "execute" and d.displaced is first.request, d.reasons
    assert op.active.request is early and op.pending is first.request
    assert d.motion_start_time == first.t_start  # the running swing, re-deformed
    assert op.pending_due(early.t_hit) is None  # waits until puck2's hit is over
    assert op.pending_due(early.t_hit + op.config.hit_done_after) is first.request


def test_a_next_hit_too_close_for_a_swing_from_rest_is_redeformed_from_the_returning_arm(planner, cell):
    op = online(planner, compute_budget=0.05)
    first = op.handle(request(), NOW)
    t_hit2 = first.t_final + 0.25  # less than min_swing_from_rest after the end
    assert op.handle(request(t=NOW + 0.3, lead=t_hit2 - NOW - 0.3), NOW + 0.3).verdict == "queued"
    # it waits for the returning arm until the hit is max_swing_duration + Δt_comp ahead
    cfg = op.config
    due = t_hit2 - cfg.max_swing_duration - cfg.compute_budget
    assert NOW + LEAD + cfg.hit_done_after < due - 0.05
    assert op.pending_due(NOW + LEAD + 0.05) is None and op.pending_due(due - 0.002) is None
    # an update meanwhile waits too (the newest one is kept)
    upd = request(t=due - 0.01, lead=t_hit2 - (due - 0.01), hit=np.add(PAPER_HIT, (0.005, 0, 0)))
    assert op.handle(upd, due - 0.01).verdict == "queued" and op.pending is upd
    now = due + 0.001
    req = op.pending_due(now)
    assert req is upd
    d = op.handle(req, now)
    if d.verdict == "execute":  # from the desired state of the returning arm
        s = first.result.motion.state(d.t_start)
        np.testing.assert_allclose(d.result.task.x[0], s.x, atol=1e-12)
        assert d.t_start < first.t_final
        assert t_hit2 - d.t_start <= cfg.max_swing_duration + 1e-9
    else:  # or a stop that says why; never published
        # ('late': on a loaded machine the 50 ms budget can pass before the commit)
        assert d.kind in ("infeasible", "compute_budget", "late") and d.reasons and d.trajectory is None
        assert op.active.plan_id == first.plan_id


def test_chaining_config_is_validated():
    with pytest.raises(ValueError, match="hit_done_after"):
        OnlineConfig(hit_done_after=0.2, same_hit_window=0.1)


def test_an_update_of_a_chained_plan_never_starts_before_the_arm_is_back_at_rest(planner, cell):
    """A plan chained after another (from rest once that one ended) and then updated before
    its swing starts is replaced from rest -- but not earlier than the first motion's end: until
    then the arm is still returning (the controller would refuse the jump, or worse, follow a
    plan the planner no longer has)."""
    op = online(planner)
    first = op.handle(request(), NOW)
    t_hit2 = first.t_final + 0.44
    assert op.handle(request(t=NOW + 0.3, lead=t_hit2 - NOW - 0.3), NOW + 0.3).verdict == "queued"
    now = NOW + LEAD + op.config.hit_done_after
    chained = op.handle(op.pending_due(now), now)
    assert chained.verdict == "execute" and chained.t_start >= first.t_final - 1e-9
    t = now + 0.01  # still before the first motion's end
    upd = op.handle(request(t=t, lead=t_hit2 - t, hit=np.add(PAPER_HIT, (0.01, 0, 0))), t)
    assert upd.verdict == "execute", upd.reasons
    assert upd.t_start >= first.t_final - 1e-9, (upd.t_start, first.t_final)
    assert op.active.rest_from == pytest.approx(first.t_final)
    np.testing.assert_allclose(upd.trajectory.positions[0], cell.rest_q("left"), atol=1e-12)
    # the controller takes both: the first motion, then the updated chained one
    ref = Reference(hold(cell.rest_q("left")))
    ref.splice(controller_trajectory(first.trajectory), int(NOW * 1e9), TOL_Q, TOL_QD, MAX_LAG_NS)
    ref.splice(controller_trajectory(chained.trajectory), int(round(now * 1e9)), TOL_Q, TOL_QD, MAX_LAG_NS)
    ref.splice(controller_trajectory(upd.trajectory), int(round(t * 1e9)), TOL_Q, TOL_QD, MAX_LAG_NS)


def _ct_pd_commands(cell, d, e0, ed0, n=60):
    """The CT + PD commands (volley_control.ct_pd, the controller's law) over the first ``n``
    certified samples of decision ``d`` when the arm starts ``(e0, ed0)`` off the plan and the
    error then follows the free error dynamics (exact model); and the certified bounds there."""
    from volley_control.ct_pd import ComputedTorquePD
    from volley_description.arm_model import build_arm_model

    law = ComputedTorquePD(build_arm_model(cell, "left"))
    w = np.sqrt(law.kp)
    tr, b = d.result.trajectory, d.result.bounds
    k = b.tau.lo.shape[0]
    out = []
    for i in range(n):
        s = tr.t[i] - tr.t[0]
        decay = np.exp(-w * s)
        e = decay * (e0 * (1 + w * s) + ed0 * s)
        ed = decay * (ed0 * (1 - w * s) - w * w * e0 * s)
        tau = law.torque(tr.q[i] + e, tr.qd[i] + ed, tr.q[i], tr.qd[i], tr.qdd[i])
        j = min(max(int(np.searchsorted(b.grid_times, tr.t[i] + 1e-12, side="right")) - 1, 0), k - 1)
        out.append((tau, b.tau.lo[j], b.tau.hi[j]))
    return out


def test_a_redeformation_is_certified_from_the_measured_tracking_error(planner, cell):
    """The arm is off its reference when a re-deformation takes over (the 1 kHz loop): with the
    controller's measured error the certified bounds hold the commands the CT + PD law then
    computes; assuming zero error (the former behaviour) they do not."""
    from volley_planner.online.decision import TrackingError, initial_error_bound

    # a 30 s rally had up to 0.3 / 1.1 / 3.5 mrad and 8 / 50 / 180 mrad/s at re-deformation starts;
    # joint 1 here is larger, so that the zero-error bounds of this (not tight) plan visibly fail
    e0, ed0 = np.array([1e-3, -1e-3, 2e-3]), np.array([0.03, -0.03, 0.1])
    t1 = NOW + 0.3
    moved = np.add(PAPER_HIT, (0.02, -0.01, 0.0))
    outside = {}
    for inherit in (True, False):
        op = online(planner, initial_error_from_tracking=inherit)
        op.handle(request(), NOW)
        d = op.handle(request(t=t1, lead=NOW + LEAD - t1, hit=moved), t1, tracking_error=TrackingError(t1, e0, ed0))
        assert d.verdict == "execute", d.reasons
        values = dict(d.feasibility_values())
        cmds = _ct_pd_commands(cell, d, e0, ed0)
        outside[inherit] = max(float(np.max(np.maximum(lo - tau, tau - hi))) for tau, lo, hi in cmds)
        if inherit:
            bound = initial_error_bound(e0, ed0, planner.gains.omega)
            np.testing.assert_allclose(d.initial_error[0], bound[0])
            np.testing.assert_allclose(d.initial_error[1], bound[1])
            assert np.all(bound[0] >= np.abs(e0)) and np.all(bound[1] >= np.abs(ed0))
            np.testing.assert_allclose(json.loads(values["initial_error"])["ed"], bound[1])
        else:
            assert d.initial_error is None and json.loads(values["initial_error"]) is None
    print(
        f"\nmax excess of the CT+PD commands over the first 60 ms: certified from the measured error "
        f"{outside[True]:+.4f} Nm, from zero error {outside[False]:+.4f} Nm"
    )
    assert outside[True] <= 1e-9
    assert outside[False] > 0.05


def test_an_old_or_negligible_tracking_error_is_not_used(planner):
    from volley_planner.online.online_planner import TrackingError

    op = online(planner)
    op.handle(request(), NOW)
    t1 = NOW + 0.3
    e, ed = np.full(3, 1e-3), np.full(3, 0.02)
    assert op._inherited_error(TrackingError(t1 - 0.2, e, ed), t1) is None  # 0.2 s old > 0.05 s
    assert op._inherited_error(TrackingError(t1, np.zeros(3), np.full(3, 1e-6)), t1) is None
    assert op._inherited_error(TrackingError(t1, np.full(3, np.nan), ed), t1) is None
    assert op._inherited_error(TrackingError(t1 - 0.01, e, ed), t1) is not None
    with pytest.raises(ValueError, match="tracking_error_max_age"):
        OnlineConfig(tracking_error_max_age=0.0)


def test_the_sample_at_the_hit_is_the_next_pieces_and_inside_the_interval_from_the_hit(planner):
    """A swing from rest re-times the stored phase 1 onto the time until the hit (here
    0.375 s onto 0.45 s) and keeps phase 2, so the acceleration, and the torque, step at t_h.
    The 1 ms sample at t_h -- the trajectory point the controller executes there -- is the
    later piece's, and it lies inside the certified interval that starts at t_h; the value
    just before t_h lies inside the interval that ends there. The referee and
    tests/test_deformation_planner.py count a stamp on an edge to the interval that starts
    there for this reason (a clean-clone run compared it with the interval before)."""
    op = online(planner)
    d = op.handle(request(lead=0.9), NOW)
    assert d.verdict == "execute" and d.request.t_hit - d.t_start == pytest.approx(0.45, abs=1e-9)
    th, m, tr, b = d.request.t_hit, d.result.motion, d.result.trajectory, d.result.bounds
    before, after = m(th - 1e-7, 2).ravel(), m(th + 1e-7, 2).ravel()
    assert np.max(np.abs(after - before)) > 1.0, (before, after)  # the step exists
    i = int(np.argmin(np.abs(np.asarray(tr.t) - th)))
    assert abs(tr.t[i] - th) < 1e-9
    tau_at, tau_before = np.asarray(tr.tau)[i], np.asarray(tr.tau)[i - 1]
    g = np.asarray(b.grid_times)
    k = int(np.argmin(np.abs(g - th)))
    assert abs(g[k] - th) < 1e-9  # t_h is an edge
    lo, hi = np.asarray(b.tau.lo), np.asarray(b.tau.hi)
    assert np.all(lo[k] <= tau_at) and np.all(tau_at <= hi[k]), (tau_at, lo[k], hi[k])
    # the sample 1 ms before lies in the interval(s) before t_h
    j = int(np.searchsorted(g, tr.t[i - 1], side="right")) - 1
    assert j < k and np.all(lo[j] <= tau_before) and np.all(tau_before <= hi[j])
    # and the step is real: the sample at t_h is outside the last interval before t_h
    assert np.any(tau_at < lo[k - 1]) or np.any(tau_at > hi[k - 1]), (tau_at, lo[k - 1], hi[k - 1])


def test_with_the_sampled_loop_a_plan_starts_from_the_loop_state_the_plans_in_force_predict(cell):
    """Algorithm 1 with the sampled loop: a re-deformation's loop prediction starts from the
    running plan's at its start, a measured error only passes on what that prediction does
    not explain, and after a plan's end the prediction is the held arm's."""
    from volley_planner.online.online_planner import TrackingError
    from volley_planner.bounds.sampled_loop import SampledLoop

    planner = a1.Algorithm1(MotionDatabase.load(source_directory()), cell, sampled_loop=SampledLoop(point_period=0.005))
    with pytest.raises(ValueError, match="points every"):
        online(planner, trajectory_point_period=0.01)
    op = online(planner)
    first = op.handle(request(), NOW)
    assert first.verdict == "execute" and first.result.loop_error is not None
    assert np.all(first.result.loop_error.e[0] == 0.0)  # from rest
    t1 = NOW + 0.3
    e_p, ed_p = first.result.loop_error.state_at(t1)
    assert np.abs(e_p).max() > 1e-5  # the loop's own error mid-swing
    d = op.handle(
        request(t=t1, lead=NOW + LEAD - t1, hit=np.add(PAPER_HIT, (0.02, -0.01, 0.0))),
        t1,
        tracking_error=TrackingError(t1, e_p, ed_p),
    )
    assert d.verdict == "execute", d.reasons
    assert d.initial_error is None  # all of it predicted
    assert d.t_start > t1 and op._plan_in_force(t1) is not None and op._plan_in_force(t1).plan_id == first.plan_id
    np.testing.assert_allclose(d.result.loop_error.e[0], first.result.loop_error.state_at(d.t_start)[0])
    np.testing.assert_allclose(d.result.loop_error.ed[0], first.result.loop_error.state_at(d.t_start)[1])
    off = op._inherited_error(TrackingError(t1, e_p + np.array([1e-3, 0, 0]), ed_p), t1)
    np.testing.assert_allclose(off[0], [1e-3, 0, 0], atol=1e-15)  # only the unexplained part
    t_after = d.t_final + 0.05
    np.testing.assert_allclose(op.predicted_loop_state(t_after)[0], d.result.loop_error.state_at(t_after)[0])

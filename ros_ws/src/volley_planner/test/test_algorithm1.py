"""Algorithm 1 (issue #3 part 6; the paper's Algorithm 1, Sec. V-B eq. 41, Sec. IV).

The returned 1 ms joint samples are checked against an independent model: Pinocchio
(volley_description.arm_model, built from the MuJoCo cell) for forward kinematics, frame
velocities and inverse dynamics (RNEA + viscous friction), never against the closed forms the
planner uses. ``pytest -s`` prints the median planning time of a nearby request.
"""

import time

import numpy as np
import pytest

from volley_planner.algorithm1 import algorithm1 as a1
from volley_planner.algorithm1.types import PlanningInput, Reason, ReturnToRest, SelectionWeights, TaskState
from volley_planner.algorithm1.motions import DatabaseMotion
from volley_planner.bounds.torque_bounds import Disturbance
from volley_planner.deformation.deformation import BoundaryConditions, deform_trajectory
from volley_planner.database.motion_database import MotionDatabase, source_directory
from volley_planner.database.optimal_motion import PAPER_HIT, PAPER_HIT_VELOCITY, PAPER_REST, PAPER_T_FINAL, PAPER_T_HIT
from planner_reference import pin_task, pin_tau, wrap

NEAR_HIT = np.add(PAPER_HIT, (-0.03, 0.04, 0.0))  # 5 cm away
NEAR_VELOCITY = np.add(PAPER_HIT_VELOCITY, (-0.12, 0.16, 0.0))  # 0.2 m/s away
KNOWN_BOUNDS = {
    "timing",
    "compute_budget",
    "reach",
    "joint_position",
    "joint_velocity",
    "joint_acceleration",
    "torque",
    "tracking_certificate",
}


@pytest.fixture(scope="module")
def db():
    return MotionDatabase.load(source_directory())


@pytest.fixture(scope="module")
def planner(db, cell):
    return a1.Algorithm1(db, cell)


def request(hit=PAPER_HIT, velocity=PAPER_HIT_VELOCITY, t_hit=PAPER_T_HIT, t_final=PAPER_T_FINAL, budget=10.0, **kw):
    return PlanningInput(
        current_time=0.0,
        start_state=TaskState(PAPER_REST),
        hit_state=TaskState(hit, velocity),
        t_hit=t_hit,
        return_to_rest=ReturnToRest(t_final=t_final),
        compute_budget=budget,
        **kw,
    )


def check_boundaries(arm, res, inp, tol=1e-9):
    """FK / J qd of the returned joint samples at start, hit and end (Pinocchio)."""
    tr = res.trajectory
    rest = PAPER_REST if inp.return_to_rest.pose is None else inp.return_to_rest.pose
    for t, x, xd in (
        (inp.t_start, inp.start_state.x, inp.start_state.xd),
        (inp.t_hit, inp.hit_state.x, inp.hit_state.xd),
        (res.motion.times[-1], rest, np.zeros(3)),
    ):
        i = tr.index_of(t)
        px, pv = pin_task(arm, tr.q[i], tr.qd[i])
        np.testing.assert_allclose(px[:2], x[:2], atol=tol, rtol=0)
        assert abs(wrap(px[2] - x[2])) < tol
        np.testing.assert_allclose(pv, xd, atol=tol, rtol=0)


def check_torques_inside_bounds(arm, res):
    """Pinocchio inverse dynamics of every 1 ms sample inside its interval's certified bound."""
    tr, kin, tb = res.trajectory, res.kinematics, res.bounds
    tau = pin_tau(arm, tr.q, tr.qd, tr.qdd)
    np.testing.assert_allclose(tau, tr.tau, atol=1e-9)  # the samples' nominal torques
    k = kin.grid.interval_of(tr.t)
    assert np.all(tau >= tb.tau.lo[k] - 1e-9) and np.all(tau <= tb.tau.hi[k] + 1e-9)
    assert np.all(np.abs(tau) <= arm.tau_nom)
    # and the kinematic bounds hold the joint samples
    for iv, v in ((kin.q, tr.q), (kin.qd, tr.qd), (kin.qdd, tr.qdd)):
        assert np.all(v >= iv.lo[k] - 1e-9) and np.all(v <= iv.hi[k] + 1e-9)


# ---------------------------------------------------------------------- eq. 41
def test_sorting_follows_eq41(planner, db):
    inp = request(NEAR_HIT, NEAR_VELOCITY, t_hit=0.4, t_final=0.85)
    w = inp.weights
    manual = np.array(
        [
            w.k_c1 * np.sum((inp.hit_state.xd - np.array(m.spec.hit_velocity)) ** 2)
            + w.k_c2 * np.sum((inp.hit_state.x - np.array(m.spec.hit)) ** 2)
            + w.k_c3 * ((0.4 - m.spec.t_hit) ** 2 + (0.45 - (m.spec.t_final - m.spec.t_hit)) ** 2)
            for m in db
        ]
    )
    ranking = planner.ranking(inp)
    np.testing.assert_allclose([c for _, c in ranking], np.sort(manual), rtol=1e-12)
    assert [i for i, _ in ranking] == list(np.argsort(manual, kind="stable"))
    res = planner.plan(inp)
    assert [v.motion_id for v in res.tried] == [db[i].name for i, _ in ranking][: len(res.tried)]
    # a request equal to a stored motion selects it at zero cost
    m = db["varied_03"]
    exact = request(m.spec.hit, m.spec.hit_velocity, m.spec.t_hit, m.spec.t_final)
    assert planner.ranking(exact)[0] == (db.names.index("varied_03"), 0.0)
    # duration term only: order by phase-duration mismatch
    only_time = request(NEAR_HIT, NEAR_VELOCITY, t_hit=0.44, t_final=0.805, weights=SelectionWeights(0.0, 0.0, 1.0))
    assert db[planner.ranking(only_time)[0][0]].name == "varied_05"


# ---------------------------------------------------------------------- feasible requests
def test_paper_request_returns_its_own_motion(planner, db, arm):
    inp = request()
    res = planner.plan(inp)
    assert res.feasible and res.verdict == "execute" and res.motion_id == "paper_example"
    assert res.tried[0].motion_id == "paper_example" and res.tried[0].cost == 0.0
    assert res.motion.time_scale == (1.0, 1.0)
    pos, vel = res.tried[0].deformation_size
    assert pos < 1e-9 and vel < 1e-9  # tiny deformation
    assert np.abs(res.motion.spline.coeffs).max() < 1e-9
    # the executed motion is the stored optimal motion
    stored = db["paper_example"].dense
    np.testing.assert_allclose(res.trajectory.t, stored.t, atol=1e-12)
    np.testing.assert_allclose(res.trajectory.q, stored.q, atol=1e-8)
    np.testing.assert_allclose(res.trajectory.qd, stored.qd, atol=1e-7)
    assert np.all(res.min_margin >= 0) and res.bounds.certified and not res.reasons
    assert np.allclose(np.diff(res.trajectory.t), 1e-3)
    check_boundaries(arm, res, inp)
    check_torques_inside_bounds(arm, res)


def test_nearby_request_feasible_and_exact(planner, arm):
    inp = request(NEAR_HIT, NEAR_VELOCITY, t_final=None)
    res = planner.plan(inp)
    assert res.feasible, [str(r) for r in res.reasons]
    assert res.motion_id == "paper_example"
    assert res.tried[0].deformation_size == pytest.approx((0.04, 0.16))
    check_boundaries(arm, res, inp)
    check_torques_inside_bounds(arm, res)
    # the certified bounds and margins are the result's
    np.testing.assert_allclose(res.margins, 18.4 - res.bounds.tau.mag)
    assert res.min_margin.shape == (3,) and np.all(res.min_margin >= 0)
    times = []
    for _ in range(15):
        t0 = time.perf_counter()
        planner.plan(inp)
        times.append(time.perf_counter() - t0)
    print(
        f"\nAlgorithm 1, nearby request (5 cm, 0.2 m/s; {res.motion_id}, {res.tried[0].n_intervals} intervals, "
        f"{res.tried[0].refinements} refinement(s), mixed bounds): median {np.median(times) * 1e3:.2f} ms, "
        f"min {np.min(times) * 1e3:.2f} ms over {len(times)} runs"
    )


def test_retimed_request_meets_requested_times(planner, arm):
    """Hit 40 ms later and return 50 ms sooner than the stored motion: x_o re-timed per phase."""
    inp = request(NEAR_HIT, NEAR_VELOCITY, t_hit=0.415, t_final=0.85)
    res = planner.plan(inp)
    assert res.feasible, [str(r) for r in res.reasons]
    m = planner.motions[res.motion_index]
    s1, s2 = res.motion.time_scale
    assert s1 == pytest.approx(m.t_hit / 0.415) and s2 == pytest.approx((m.t_final - m.t_hit) / (0.85 - 0.415))
    assert res.trajectory.t[-1] == 0.85
    check_boundaries(arm, res, inp)
    check_torques_inside_bounds(arm, res)


def test_per_phase_deformation_is_the_papers(planner, db):
    """Unscaled, the per-phase deformation equals deform_trajectory on [t_0, t_h, t_f]."""
    res = planner.plan(request(NEAR_HIT, NEAR_VELOCITY))
    traj = db["paper_example"].trajectory()
    bc = BoundaryConditions.from_derivatives(
        [0.0, PAPER_T_HIT, PAPER_T_FINAL],
        [[PAPER_REST, NEAR_HIT, PAPER_REST], [np.zeros(3), NEAR_VELOCITY, np.zeros(3)]],
    )
    d = deform_trajectory(bc, lambda t, k: traj(t, k), 2)
    t = np.linspace(0, PAPER_T_FINAL, 301)
    for k in range(3):
        ref = traj(t, k) + d.evaluate(t, k) + (d.offset if k == 0 else 0.0)
        np.testing.assert_allclose(res.motion(t, k), ref, atol=1e-9)


def test_redeformation_mid_motion(planner, arm):
    """Re-plan at t = 0.1 s from the current plan's desired state with the hit moved 2 cm."""
    first = planner.plan(request(NEAR_HIT, NEAR_VELOCITY))
    assert first.feasible
    t1 = 0.1
    state = first.motion.state(t1)
    inp = PlanningInput(
        current_time=t1,
        start_state=state,
        hit_state=TaskState(NEAR_HIT + np.array([0.02, 0.0, 0.0]), NEAR_VELOCITY),
        t_hit=PAPER_T_HIT,
        return_to_rest=ReturnToRest(t_final=PAPER_T_FINAL),
        compute_budget=10.0,
        motion_start_time=0.0,
    )
    res = planner.plan(inp)
    assert res.feasible and res.motion_id == first.motion_id
    assert res.trajectory.t[0] == t1
    np.testing.assert_allclose(res.task.x[0], state.x, atol=1e-12)
    np.testing.assert_allclose(res.task.xd[0], state.xd, atol=1e-12)
    # the re-planned motion differs from the old one by the cubic that moves the hit 2 cm
    old = first.task.x[first.trajectory.index_of(t1) :]
    assert np.abs(res.task.x - old).max() == pytest.approx(0.02, abs=1e-9)
    i = res.trajectory.index_of(PAPER_T_HIT)
    np.testing.assert_allclose(res.task.x[i] - old[i], [0.02, 0, 0], atol=1e-12)
    check_boundaries(arm, res, inp)
    check_torques_inside_bounds(arm, res)


def test_other_methods_and_disturbance(planner, arm):
    res = planner.plan(request(bound_method="analytic", disturbance=Disturbance(tau_dist=0.001)))
    assert res.feasible and res.bounds.method == "analytic"
    assert np.all(res.bounds.e > 0)  # the disturbance was accounted for
    check_torques_inside_bounds(arm, res)
    # inf-norm (eq. 37) is too conservative for this fast motion: stop, naming the torque bound
    res = planner.plan(request(bound_method="inf_norm", max_candidates=1))
    assert not res.feasible and res.reasons[0].bound == "torque" and not res.reasons[0].sampled


# ---------------------------------------------------------------------- stop verdicts
def assert_named(reasons):
    assert reasons
    for r in reasons:
        assert r.bound in KNOWN_BOUNDS and r.motion_id and str(r)
        assert r.interval is not None and r.t_start < r.t_end


def test_unreachable_request_stops(planner, db):
    res = planner.plan(request(hit=(1.7, 0.5, 0.64)))  # 1.5 m arm: out of reach
    assert not res.feasible and res.verdict == "stop" and res.trajectory is None
    assert len(res.tried) == len(db) and all(v.verdict == "infeasible" for v in res.tried)
    assert_named(res.reasons)
    assert all(r.bound == "reach" and r.sampled for r in res.reasons)
    assert all(r.t_start <= PAPER_T_HIT + 0.2 for r in res.reasons)


def test_too_fast_request_stops_naming_joint(planner):
    res = planner.plan(request(velocity=(-6.0, 4.2, 0.0)))
    assert not res.feasible and res.verdict == "stop"
    assert_named(res.reasons)
    torque = [r for r in res.reasons if r.bound == "torque"]
    assert torque
    for r in torque:
        assert r.joint in (1, 2, 3) and r.value > r.limit == 18.4
        assert r.t_start <= r.t_end


def test_conservative_bound_stops_with_interval(planner):
    """Without refinement the stored 34-interval grid cannot certify the motion: the stop names
    the bound, the interval and the joint, and says that the samples are fine."""
    strict = a1.Algorithm1.__new__(a1.Algorithm1)
    strict.__dict__.update(planner.__dict__)
    strict.max_refinements = 0
    strict.motions = [DatabaseMotion(**{**m.__dict__, "grid_hint": np.zeros(0)}) for m in planner.motions]
    res = strict.plan(request(max_candidates=1))
    assert not res.feasible
    r = next(r for r in res.reasons if r.bound == "torque")
    assert r.joint in (1, 2, 3) and r.value > r.limit and not r.sampled
    assert 0 <= r.interval < res.tried[0].n_intervals == 34 and "samples are within" in r.message


def test_zero_budget_stops(planner):
    res = planner.plan(request(budget=0.0))
    assert not res.feasible and res.verdict == "stop"
    assert res.reasons[0].bound == "compute_budget" and res.reasons[0].limit == 0.0
    assert all(v.verdict == "not checked" for v in res.tried)


def test_budget_spent_mid_search(db, cell):
    """A deterministic clock (1 ms per reading): the search stops after a few candidates."""
    ticks = iter(range(10**6))
    planner = a1.Algorithm1(db, cell, warm_start=False, clock=lambda: next(ticks) * 1e-3)
    res = planner.plan(request(hit=(1.7, 0.5, 0.64), budget=0.01))
    checked = [v for v in res.tried if v.verdict != "not checked"]
    assert 1 <= len(checked) < len(db)
    assert res.reasons[-1].bound == "compute_budget" and "not checked" in res.reasons[-1].message


def test_bad_timing_stops(planner):
    res = planner.plan(request(t_hit=0.0))
    assert not res.feasible and res.reasons[0].bound == "timing"
    res = planner.plan(request(t_hit=0.1, t_final=None))  # s = 3.75: outside the re-timing range
    assert not res.feasible and all(r.bound == "timing" for r in res.reasons)


# ---------------------------------------------------------------------- slower returns
#: a hit request of a recorded 30 s juggle run (the left robot, rounded), planned from rest:
#: with each stored return every juggle motion fails only after the hit (juggle_high_8 by
#: 0.46 Nm of joint-1 torque, sampled); with a return 1.25 x as long juggle_high_8 certifies
JUGGLE_HIT, JUGGLE_VELOCITY = (1.086, 0.6685, 1.1348), (0.0365, 0.3681, 0.0)


@pytest.fixture(scope="module")
def juggle_planner(cell):
    return a1.Algorithm1(MotionDatabase.load("juggle"), cell)


def from_rest(planner, scales, hit=JUGGLE_HIT, velocity=JUGGLE_VELOCITY, t_hit=0.45):
    return PlanningInput(
        current_time=0.0,
        start_state=TaskState(planner.rest),
        hit_state=TaskState(hit, velocity),
        t_hit=t_hit,
        return_to_rest=ReturnToRest(duration_scales=scales),
        compute_budget=10.0,
    )


def test_a_motion_that_fails_only_after_the_hit_is_tried_again_with_a_slower_return(juggle_planner, arm):
    planner = juggle_planner
    fixed = planner.plan(from_rest(planner, (1.0,)))
    assert not fixed.feasible and len(fixed.tried) == len(planner.motions)
    assert all(a1._only_after(v.reasons, 0.45) for v in fixed.tried)
    assert any(r.bound == "torque" and r.sampled for r in fixed.reasons)
    inp = from_rest(planner, (1.0, 1.25, 1.5))
    res = planner.plan(inp)
    assert res.feasible and res.motion_id == "juggle_high_8" and res.return_scale == 1.25
    m = next(m for m in planner.motions if m.name == "juggle_high_8")
    assert res.motion.times[-1] == pytest.approx(0.45 + 1.25 * (m.t_final - m.t_hit), abs=1e-12)
    # the first pass is the fixed return's, verdict for verdict; then the slower return
    n = len(planner.motions)
    assert [(v.motion_id, v.verdict) for v in res.tried[:n]] == [(v.motion_id, v.verdict) for v in fixed.tried]
    assert all(v.return_scale == 1.0 for v in res.tried[:n])
    assert all(v.return_scale == 1.25 for v in res.tried[n:]) and res.tried[-1].verdict == "feasible"
    assert res.tried[-1].time_scale[1] == pytest.approx(1 / 1.25) and "juggle_high_8 (return x1.25)" in res.summary()
    # the certificate covers the whole slower plan: Pinocchio's torques of its samples inside
    assert res.kinematics.grid.times[-1] == res.motion.times[-1] == res.trajectory.t[-1]
    check_boundaries(arm, res, inp)
    check_torques_inside_bounds(arm, res)


def test_a_motion_that_fails_before_the_hit_is_not_tried_again(juggle_planner):
    """Phase 1 does not depend on the return: failures there are final. A hit 0.15 s ahead
    needs every stored swing re-timed beyond time_scale_range, so no motion is retried."""
    planner = juggle_planner
    res = planner.plan(from_rest(planner, (1.0, 1.25, 1.5), t_hit=0.15))
    assert not res.feasible and len(res.tried) == len(planner.motions)
    assert all(v.return_scale == 1.0 for v in res.tried)
    assert all(r.bound == "timing" and r.message.startswith("phase 1") for r in res.reasons)
    assert not a1._only_after(res.reasons[:1], 0.15)
    after = Reason("torque", "x", t_start=0.15)
    before = Reason("torque", "x", t_start=0.149)
    assert a1._only_after([after], 0.15) and not a1._only_after([after, before], 0.15)
    assert not a1._only_after([], 0.15)
    assert not a1._only_after([Reason("tracking_certificate", "x")], 0.15)


def test_duration_scales_are_validated_and_ignored_with_a_fixed_t_final(planner):
    for bad in ((), (0.0,), (1.0, -1.25), (float("nan"),), (float("inf"),)):
        with pytest.raises(ValueError, match="duration_scales"):
            ReturnToRest(duration_scales=bad)
    assert ReturnToRest(duration_scales=[1, 1.25]).duration_scales == (1.0, 1.25)
    # an explicit t_final fixes phase 2: one pass, whatever the scales
    res = planner.plan(
        PlanningInput(
            current_time=0.0,
            start_state=TaskState(PAPER_REST),
            hit_state=TaskState(PAPER_HIT, PAPER_HIT_VELOCITY),
            t_hit=PAPER_T_HIT,
            return_to_rest=ReturnToRest(t_final=0.5, duration_scales=(1.0, 1.5)),
            compute_budget=10.0,
        )
    )
    assert not res.feasible or res.motion.times[-1] == 0.5
    assert all(v.return_scale == 1.0 for v in res.tried)


def test_warm_start_refined_below_tau_nom_spares_the_requests_a_refinement(db, cell, planner):
    """warm_start_torque_fraction: the hint learnt at 0.8 tau_nom contains the one learnt at
    tau_nom, within half of max_intervals, and requests near the paper example (as in
    bench/planner_latency.py: +-3 cm, +-0.2 m/s) certify without a refinement pass of their
    own, where with the hint at tau_nom some need one; the verdicts are the same."""
    at_nom = a1.Algorithm1(db, cell, warm_start_torque_fraction=1.0)
    assert planner.warm_start_torque_fraction == a1.Algorithm1.WARM_START_TORQUE_FRACTION == 0.8
    for fine, coarse in zip(planner.motions, at_nom.motions):
        assert np.all(np.isin(coarse.grid_hint, fine.grid_hint)), fine.name
    assert all(
        n <= max(planner.max_intervals // 2, c)
        for (_, n, _), (_, c, _) in zip(planner.warm_start_report, at_nom.warm_start_report)
    )
    assert [r[2] for r in planner.warm_start_report] == [r[2] for r in at_nom.warm_start_report]
    rng = np.random.default_rng(0)
    passes, passes_nom = [], []
    for _ in range(12):
        inp = request(
            hit=np.add(PAPER_HIT, np.r_[rng.uniform(-0.03, 0.03, 2), 0.0]),
            velocity=np.add(PAPER_HIT_VELOCITY, np.r_[rng.uniform(-0.2, 0.2, 2), 0.0]),
        )
        r, r0 = planner.plan(inp), at_nom.plan(inp)
        assert r.feasible == r0.feasible and r.motion_id == r0.motion_id
        passes.append(sum(v.refinements for v in r.tried))
        passes_nom.append(sum(v.refinements for v in r0.tried))
    assert sum(passes) == 0 and sum(passes_nom) > 0, (passes, passes_nom)


@pytest.mark.parametrize("fraction", [0.0, -0.5, 1.5, float("nan")])
def test_a_warm_start_fraction_outside_0_1_is_refused(db, cell, fraction):
    with pytest.raises(ValueError, match="warm_start_torque_fraction"):
        a1.Algorithm1(db, cell, warm_start_torque_fraction=fraction)

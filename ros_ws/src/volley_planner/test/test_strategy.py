"""Strategy (eq. 40): unit checks of its parts, the modes, the hysteresis, and the open-loop
check of issue #5 -- 100 seeded human throws, the paddle moved kinematically through the
requested hit state in MuJoCo, returns over the net into the opponent's field."""

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from volley_description import load_cell
from volley_perception.flight_predictor import FlightPredictor, PuckState
from volley_planner.strategy.impact_model import ImpactParams, solve_hit
from volley_planner.database.motion_database import MotionDatabase
from volley_planner.strategy.config import FilterConfig, StrategyConfig, weights_for_mode
from volley_planner.strategy.hit_search import HitStrategy
from volley_planner.strategy.impact_batch import damped_flight, release_velocities, solve_hit_batch
from volley_planner.strategy.request_filter import REPLAN_STOP_KINDS, RequestFilter
from volley_planner.strategy.traffic import PuckTraffic
from volley_sim.sim_core import AirTableSim
from volley_sim.throws import Thrower


@pytest.fixture(scope="module")
def cell():
    return load_cell()


@pytest.fixture(scope="module")
def fp(cell):
    return FlightPredictor(cell)


@pytest.fixture(scope="module")
def database_hits():
    return [(m.spec.hit, m.spec.hit_velocity) for m in MotionDatabase.load()]


def throws(cell, robot, n, seed):
    th = Thrower(cell.gravity_in_plane, cell.params["puck"]["linear_damping"], seed=seed)
    return [th.throw(robot) for _ in range(n)]


def test_release_velocity_reaches_the_landing_point(cell):
    g, c = cell.gravity_in_plane, cell.params["puck"]["linear_damping"]
    rng = np.random.default_rng(0)
    p0, p1 = rng.uniform(-1, 1, (20, 2)), rng.uniform(-1, 1, (20, 2))
    T = rng.uniform(0.3, 1.5, 20)
    v0 = release_velocities(p0, p1, T, g, c)
    pT, _ = damped_flight(p0, v0, T, g, c)
    np.testing.assert_allclose(pT, p1, atol=1e-12)


def test_batch_inverse_impact_equals_the_scalar_one(cell):
    p = ImpactParams.from_cell(cell.params, "paddle")
    rng = np.random.default_rng(1)
    v_in, w_in = rng.uniform(-2, 2, (50, 2)), rng.uniform(-10, 10, 50)
    v_out = rng.uniform(-2, 2, (50, 2))
    n, u, w_out, _ = solve_hit_batch(v_in, w_in, v_out, p, omega_d=0.0)
    for k in range(50):
        sol = solve_hit(PuckState(0.0, 0.5, *v_in[k], w_in[k]), v_out[k], p, 0.0, side=1.0)
        np.testing.assert_allclose(sol.paddle.normal, n[k], atol=1e-12)
        np.testing.assert_allclose([sol.paddle.vx, sol.paddle.vy], u[k], atol=1e-12)
        assert sol.omega_out == pytest.approx(w_out[k], abs=1e-12)


def test_modes_order_the_opponent_terms(cell, fp):
    """Cooperative returns need smaller opponent paddle speeds at a better conditioned point
    than competitive ones; every plan is reachable and clears the net (eq. 40 constraints)."""
    stats = {}
    for mode in ("cooperative", "competitive", "human"):
        st = HitStrategy(cell, "left", StrategyConfig(mode=mode), fp)
        speeds, mani = [], []
        for s in throws(cell, "left", 30, seed=3):
            res = st.plan(fp.predict(PuckState(s.x, s.y, s.vx, s.vy, s.wz), 1.6), 0.0)
            assert res.plan is not None, res.reason
            p = res.plan
            assert st.region.ik(p.x_base[None, :])[1][0]
            assert np.linalg.norm(p.xd_base[:2]) <= st.config.max_paddle_speed + 1e-9
            assert p.landing[0] > 0 and p.apex + st.r <= st.length
            speeds.append(np.linalg.norm(p.opponent_velocity[:2]))
            mani.append(p.opponent_manipulability)
        stats[mode] = (np.median(speeds), np.median(mani))
    print(
        "median opponent paddle speed [m/s], manipulability:",
        {k: tuple(round(x, 3) for x in v) for k, v in stats.items()},
    )
    assert stats["cooperative"][0] < stats["competitive"][0]
    assert stats["cooperative"][1] > stats["competitive"][1]
    assert stats["cooperative"][1] > 0.5
    with pytest.raises(ValueError, match="mode"):
        weights_for_mode("friendly")


def test_apex_band_gives_orbits(cell, fp):
    """Juggling needs non-intersecting orbits: an apex band is honoured."""
    low = HitStrategy(cell, "left", StrategyConfig(apex_band=(0.5, 0.8), flight_time=(0.4, 1.0)), fp)
    high = HitStrategy(cell, "left", StrategyConfig(apex_band=(1.0, 1.4), flight_time=(0.9, 1.6)), fp)
    for s in throws(cell, "left", 10, seed=4):
        pred = fp.predict(PuckState(s.x, s.y, s.vx, s.vy, s.wz), 1.6)
        a, b = low.plan(pred, 0.0).plan, high.plan(pred, 0.0).plan
        assert 0.5 <= a.apex <= 0.8 and 1.0 <= b.apex <= 1.4


def test_request_filter_has_hysteresis(cell, fp):
    """Noisy re-estimates of the same flight: the first frame issues, small changes are
    suppressed, t_h stays, nothing is issued in the last freeze_lead."""
    st = HitStrategy(cell, "left", StrategyConfig(), fp)
    flt = RequestFilter(st, FilterConfig())
    s = throws(cell, "left", 1, seed=5)[0]
    truth = fp.predict(PuckState(s.x, s.y, s.vx, s.vy, s.wz), 2.0)
    rng = np.random.default_rng(0)
    issued, t_hits = 0, set()
    for k in range(0, 200):
        now = k * 0.004
        x = truth.state_at(now).as_array()
        x[:2] += rng.normal(0, 0.0003, 2)
        x[2:4] += rng.normal(0, 0.003, 2)
        d = flt.step(now, PuckState.from_array(x))
        if d.publish:
            issued += 1
            t_hits.add(round(d.plan.t_hit, 3))
            assert d.plan.t_hit - now >= flt.config.freeze_lead
        if t_hits and now > min(t_hits) + 0.05:  # this hit is over (the free flight goes on)
            break
    print(f"filter over {k + 1} frames: {flt.counters}")
    assert issued >= 1 and issued <= 5
    assert max(t_hits) - min(t_hits) <= flt.config.t_window + 1e-9
    assert flt.counters["suppressed"] + flt.counters["skipped"] > 10 * issued


def test_a_hit_the_planner_could_not_certify_is_avoided_for_that_flight(cell, fp, database_hits):
    """feasibility 'stop' (infeasible) for the committed request: the filter drops it and the
    next evaluation chooses a hit away from it (another hit time or return); a verdict for
    another hit time is not ours; the avoided hits are forgotten with the flight (reset)."""
    st = HitStrategy(cell, "left", StrategyConfig(), fp, database_hits=database_hits)
    flt = RequestFilter(st, FilterConfig())
    s = throws(cell, "left", 1, seed=5)[0]
    puck = PuckState(s.x, s.y, s.vx, s.vy, s.wz)
    first = flt.step(0.0, puck)
    assert first.publish
    a = first.plan
    assert not flt.planner_stopped(a.request_t_hit + 0.01) and flt.committed is a
    assert flt.planner_stopped(a.request_t_hit)
    assert flt.committed is None and flt.counters["refused"] == 1 and flt.refused == [a]
    again = flt.step(0.004, puck)
    assert again.publish and "could not certify 1" in again.why
    b = again.plan
    apart = (
        np.linalg.norm(b.x_base[:2] - a.x_base[:2]) >= st.config.avoid_position
        or np.linalg.norm(b.xd_base[:2] - a.xd_base[:2]) >= st.config.avoid_velocity
    )
    assert apart, (a.x_base, b.x_base, a.xd_base, b.xd_base)
    # halved database distance, doubled weight: closer to a stored motion's hit than before
    dist = lambda p: min(np.linalg.norm(np.asarray(h[0][:2]) - p.x_base[:2]) for h in database_hits)  # noqa: E731
    assert dist(b) <= st.config.max_database_distance / 2 + 1e-9
    flt.reset()
    again = flt.step(0.0, puck)  # the same frame as the first: the same hit again
    assert flt.refused == [] and again.publish and again.plan.t_hit == a.t_hit


def test_which_planner_stops_drop_the_committed_hit(cell, fp, database_hits):
    """The filter drops and avoids its committed hit after the stops that leave it unserved
    (REPLAN_STOP_KINDS), and only after those: not after a request the active or a pending plan
    serves ('ignored', 'queued'), nor an unknown kind, nor a stop for time of an update while
    the plan of an earlier request of the hit runs; a new hit is unserved again."""
    st = HitStrategy(cell, "left", StrategyConfig(), fp, database_hits=database_hits)
    s = throws(cell, "left", 1, seed=5)[0]
    puck = PuckState(s.x, s.y, s.vx, s.vy, s.wz)
    assert REPLAN_STOP_KINDS == ("infeasible", "compute_budget", "late")
    for kind in REPLAN_STOP_KINDS:
        flt = RequestFilter(st, FilterConfig())
        a = flt.step(0.0, puck).plan
        assert flt.planner_stopped(a.request_t_hit, kind) and flt.committed is None, kind
    flt = RequestFilter(st, FilterConfig())
    a = flt.step(0.0, puck).plan
    for kind in ("ignored", "queued", "stale", "no_controller", "", "something new"):
        assert not flt.planner_stopped(a.request_t_hit, kind) and flt.committed is a, kind
    # an execute of another hit time is not ours; of the committed request, it serves the hit
    assert not flt.planner_executed(a.request_t_hit + 0.01) and not flt.served
    assert flt.planner_executed(a.request_t_hit) and flt.served
    # an update of the committed hit (the same flight, moved): its stop for time leaves the
    # first plan running; a hit state that cannot be certified is avoided all the same
    b = dataclasses.replace(a, t_hit=a.t_hit + 0.004)  # t_h within t_window
    assert flt._publish(0.04, b, "prediction moved the hit state", "updated").publish
    assert flt.commitment_t_hits == [a.request_t_hit, b.request_t_hit] and flt.served
    for kind in ("compute_budget", "late"):
        assert not flt.planner_stopped(b.request_t_hit, kind) and flt.committed is b, kind
    assert flt.planner_stopped(b.request_t_hit, "infeasible") and flt.committed is None
    # the next commitment is a new hit: not served until one of its requests is executed
    c = flt.step(0.004, puck).plan
    assert c is not None and not flt.served and flt.commitment_t_hits == [c.request_t_hit]
    assert flt.planner_stopped(c.request_t_hit, "compute_budget") and flt.committed is None


def test_puck_traffic_takes_the_newest_prediction_of_each_puck():
    tr = PuckTraffic()
    assert tr.positions([0.5]).shape == (0, 1, 2)
    tr.update("puck2", "left", 0.0, [0.0, 1.0, 2.0], [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    # a newer prediction from t = 1.5 on: it owns the times from its start, the old one before
    tr.update("puck2", "right", 1.0, [1.5, 3.0], [[0.0, 1.0], [0.0, 2.5]])
    got = tr.positions([0.5, 1.2, 1.5, 2.0, 3.0, 3.5])[0]
    np.testing.assert_allclose(got[:5], [[0.5, 0.0], [1.2, 0.0], [0.0, 1.0], [0.0, 1.5], [0.0, 2.5]])
    assert np.isnan(got[5]).all()  # nothing covers t = 3.5
    tr.forget_before(2.5)  # the first one ended at 2.0
    assert np.isnan(tr.positions([0.5])[0]).all()
    tr.update("puck3", "left", 0.0, [0.0, 1.0, 1.0, 2.0], [[0, 0], [1, 0], [9, 9], [2, 0]])  # a repeated stamp
    np.testing.assert_allclose(tr.positions([1.0, 1.5])[1], [[1.0, 0.0], [1.5, 0.0]])
    for bad in (
        ([0.0, 0.0], [[0, 0], [1, 1]]),
        ([0.0], [[0, 0]]),
        ([0.0, 1.0], [[0, math.nan], [1, 1]]),
        ([1.0, 0.0], [[0, 0], [1, 1]]),
        ([0.0, 1.0], [[0, 0, 0], [1, 1, 1]]),
    ):
        with pytest.raises(ValueError):
            tr.update("puck2", "left", 5.0, *bad)
    np.testing.assert_allclose(tr.positions([2.0])[0, 0], [0.0, 1.5])  # untouched by bad input


def test_a_return_keeps_clear_of_another_pucks_predicted_flight(cell, fp):
    """Juggling: a second puck sits on the best return's path. With puck_clearance the
    strategy picks another return that passes it at least that far; one that cannot avoid it
    still hits (the closest approach is then no criterion)."""
    cfg = StrategyConfig(puck_clearance=0.12)
    free = HitStrategy(cell, "left", cfg, fp)
    s = throws(cell, "left", 1, seed=3)[0]
    pred = fp.predict(PuckState(s.x, s.y, s.vx, s.vy, s.wz), 1.6)
    best = free.plan(pred, 0.0).plan
    # the other puck hovers where the best return is 40 % into its flight, for the whole run
    t_cross = best.t_hit + 0.4 * best.flight_time
    at, _ = damped_flight(
        np.array([best.puck_in.x, best.puck_in.y]), best.v_out, 0.4 * best.flight_time, free.g, free.c
    )
    t = np.linspace(0.0, t_cross + 2.0, 50)
    st = HitStrategy(cell, "left", cfg, fp)
    st.traffic = PuckTraffic()
    st.traffic.update("puck2", "right", 0.0, t, np.tile(at, (t.size, 1)))
    other = st.plan(pred, 0.0).plan
    assert other is not None and st.last_clearance >= 0.12
    assert (
        other.flight_time != best.flight_time
        or not np.allclose(other.landing, best.landing)
        or other.t_hit != best.t_hit
    )
    # everywhere on the table at once: nothing keeps clear, the strategy still returns the puck
    xs, ys = np.meshgrid(np.linspace(-1.4, 1.4, 15), np.linspace(0.05, 1.6, 9))
    st.traffic = PuckTraffic()
    for i, (x, y) in enumerate(zip(xs.ravel(), ys.ravel())):
        st.traffic.update(f"p{i}", "left", 0.0, t, np.tile([x, y], (t.size, 1)))
    crowded = st.plan(pred, 0.0).plan
    assert crowded is not None and st.last_clearance < 0.12


def test_a_hit_keeps_its_spacing_from_the_robots_other_hits(cell, fp):
    """Juggling: the robot's plan for the other puck hits 0.77 s before the best hit here.
    With hit_spacing 0.8 s the strategy picks a hit at least 0.8 s after it (later in the
    flight's window); when no hit of the window can keep the spacing, it still hits, as far
    from the other hits as the window allows."""
    s = throws(cell, "left", 1, seed=3)[0]
    pred = fp.predict(PuckState(s.x, s.y, s.vx, s.vy, s.wz), 1.6)
    best = HitStrategy(cell, "left", StrategyConfig(), fp).plan(pred, 0.0).plan
    st = HitStrategy(cell, "left", StrategyConfig(hit_spacing=0.8), fp)
    assert st.plan(pred, 0.0).plan.t_hit == best.t_hit  # no other hits: no effect
    st.other_hits = [best.t_hit - 0.77]
    spaced = st.plan(pred, 0.0).plan
    assert spaced is not None and spaced.t_hit - st.other_hits[0] >= 0.8 - 1e-9, (spaced.t_hit, best.t_hit)
    # no hit of the window can keep 3 s from a hit 0.3 s before the best one: the strategy
    # still hits, as far from that hit as the window allows (before: the best hit itself)
    far = HitStrategy(cell, "left", StrategyConfig(hit_spacing=3.0), fp)
    far.other_hits = [best.t_hit - 0.3]
    crowded = far.plan(pred, 0.0).plan
    assert crowded is not None and crowded.t_hit > best.t_hit + 0.05, (crowded.t_hit, best.t_hit)
    far.other_hits = [crowded.t_hit + 0.01]  # just after it: now the earliest hit is farthest
    early = far.plan(pred, 0.0).plan
    assert early is not None and early.t_hit < best.t_hit, (early.t_hit, best.t_hit)


def _wrist_distance(cell, plan):
    l3 = cell.params["arm"]["link_lengths"][2]
    x, y, phi = plan.x_base
    return math.hypot(x - l3 * math.cos(phi), y - l3 * math.sin(phi))


def test_a_hit_keeps_the_wrist_within_max_wrist_distance_while_some_hit_can(cell, fp):
    """The best hit of a throw has its wrist at w from the base. With max_wrist_distance
    w - 0.03 m the strategy takes another hit of the flight, with its wrist within that; with a
    limit no hit can keep (0.1 m) it still hits, the best hit as without the limit."""
    s = throws(cell, "left", 1, seed=3)[0]
    pred = fp.predict(PuckState(s.x, s.y, s.vx, s.vy, s.wz), 1.6)
    best = HitStrategy(cell, "left", StrategyConfig(), fp).plan(pred, 0.0).plan
    w = _wrist_distance(cell, best)
    inner = HitStrategy(cell, "left", StrategyConfig(max_wrist_distance=w - 0.03), fp).plan(pred, 0.0).plan
    assert inner is not None and _wrist_distance(cell, inner) <= w - 0.03 + 1e-12, (w, inner)
    assert best.cost < inner.cost  # the limit, not the cost, moved it
    none = HitStrategy(cell, "left", StrategyConfig(max_wrist_distance=0.1), fp).plan(pred, 0.0).plan
    assert none is not None and none.t_hit == best.t_hit and np.allclose(none.x_base, best.x_base)


def test_a_return_reaches_the_partner_apart_from_the_other_pucks_visits(cell, fp):
    """Juggling: another puck is predicted in the partner's hitting region for 0.2 s around
    when the partner would best hit this puck's best return. With opponent_spacing 0.6 s the
    strategy picks a return (hit time, flight) the partner meets at least 0.6 s from that
    visit; when every return would meet it too soon, it still returns the best one."""
    s = throws(cell, "left", 1, seed=3)[0]
    pred = fp.predict(PuckState(s.x, s.y, s.vx, s.vy, s.wz), 1.6)
    best = HitStrategy(cell, "left", StrategyConfig(), fp).plan(pred, 0.0).plan
    st = HitStrategy(cell, "left", StrategyConfig(opponent_spacing=0.6), fp)
    st.traffic = PuckTraffic()
    assert st.plan(pred, 0.0).plan.t_partner == best.t_partner  # no other pucks: no effect
    tp = best.t_partner
    at, _ = damped_flight(np.array([best.puck_in.x, best.puck_in.y]), best.v_out, tp - best.t_hit, st.g, st.c)
    assert st.opp_map(at) > 0  # the partner's region
    t = np.linspace(tp - 0.1, tp + 0.1, 11)
    st.traffic.update("puck2", "right", 0.0, t, np.tile(at, (t.size, 1)))
    spaced = st.plan(pred, 0.0).plan
    assert spaced is not None and min(abs(spaced.t_partner - t)) >= 0.6 - 0.02, (spaced.t_partner, tp)
    # the partner's region busy for the whole run: no return keeps the spacing, one still goes
    t = np.linspace(0.0, 5.0, 251)
    st.traffic.update("puck2", "right", 1.0, t, np.tile(at, (t.size, 1)))
    crowded = st.plan(pred, 0.0).plan
    assert crowded is not None and crowded.t_partner == best.t_partner


# ----------------------------------------------------------------------- open-loop check
def _disable_paddle(sim, robot):
    for i in range(sim.model.npair):
        names = [
            mujoco.mj_id2name(sim.model, mujoco.mjtObj.mjOBJ_GEOM, g)
            for g in (sim.model.pair_geom1[i], sim.model.pair_geom2[i])
        ]
        if any(n and "paddle" in n and robot in n for n in names):
            sim.model.pair_margin[i] = -10.0


def _kinematic_hit(sim, cell, robot, plan, window=0.03):
    """Step the sim, moving ``robot``'s paddle along x(t) = x_h + ẋ_h (t - t_h) (IK every
    step, q̇ = J⁻¹ ẋ) for |t - t_h| <= window, held at the start of that line before; then
    classify what the puck does: 'return', 'net', 'out', 'miss', 'short' (own field)."""
    arm, idx = cell.kinematics(), cell.arms[robot]
    half_w = cell.params["table"]["width"] / 2
    L, r, net_h = cell.params["table"]["length"], cell.params["puck"]["radius"], cell.params["table"]["net_height"]
    opp_sign = 1.0 if robot == "left" else -1.0
    crossed = False
    hit_seen, v_ref = False, None
    for k in range(int((plan.t_hit + 2.5) / sim.dt)):
        t = sim.step_index * sim.dt
        tau = min(max(t - plan.t_hit, -window), window)
        x = plan.x_base + plan.xd_base * tau
        q = arm.inverse(x)
        q[2] = (q[2] + np.pi) % (2 * np.pi) - np.pi
        qd = np.linalg.solve(arm.jacobian(q), plan.xd_base) if abs(t - plan.t_hit) <= window else np.zeros(3)
        sim.data.qpos[idx.qpos], sim.data.qvel[idx.dof] = q, qd
        before = sim.puck_state()
        sim.step()
        s = sim.puck_state()
        if v_ref is None and t >= plan.t_hit - 0.05:
            v_ref = np.array([before.vx, before.vy])
        if v_ref is not None and np.linalg.norm(np.array([s.vx, s.vy]) - v_ref) > 0.5:
            hit_seen = True  # the soft contact takes ~15 steps: compare with before it
        if not hit_seen:
            if t > plan.t_hit + 0.1:
                return "miss"
            continue
        if abs(s.x) < cell.params["table"]["net_thickness"] / 2 + r + 1e-3 and s.y < net_h + r:
            return "net"
        if s.x * opp_sign > 0:
            crossed = True
        if abs(s.x) >= half_w - r - 2e-3 or s.y >= L - r - 2e-3:
            return "out"
        if s.y <= r + 2e-3 and s.vy <= 0.0:
            return "return" if crossed else "short"
    return "miss"


@pytest.mark.slow
def test_open_loop_return_rate(cell, fp, database_hits):
    """Issue #5: >= 95 % of 100 random throws return over the net into the opponent's field
    when the paddle passes the requested hit state (kinematically, real MuJoCo contacts)."""
    sim = AirTableSim()
    _disable_paddle(sim, "right")  # the partner's paddle at rest must not catch the return
    # A kinematic paddle does not yield and keeps its velocity through the contact: the
    # strategy's arm-inertia and contact-centring corrections are for the real arm (below).
    st = HitStrategy(
        cell,
        "left",
        StrategyConfig(mode="cooperative", arm_inertia=False, contact_shift=0.0),
        fp,
        database_hits=database_hits,
    )
    outcomes = {}
    for s in throws(cell, "left", 100, seed=11):
        sim.reset()
        sim.set_puck_state(s)
        t0 = sim.step_index * sim.dt
        res = st.plan(fp.predict(PuckState(s.x, s.y, s.vx, s.vy, s.wz), 1.6, t0), t0)
        if res.plan is None:
            outcome = "no plan"
        else:
            outcome = _kinematic_hit(sim, cell, "left", res.plan)
        outcomes[outcome] = outcomes.get(outcome, 0) + 1
    rate = outcomes.get("return", 0) / 100
    print(f"open-loop check, 100 throws: {outcomes}; return rate {rate:.2f}")
    assert rate >= 0.95


@pytest.mark.slow
def test_closed_loop_returns_with_the_real_arm(cell, fp, database_hits):
    """The same throws with the dynamic arm: Algorithm 1 plans the swing from rest to the
    requested hit state, the CT+PD law (1 ms zero-order hold) drives it in MuJoCo. Without the
    strategy's arm inertia and contact centring the returns come out 15-35 % slow and most
    end in the net; with them the return rate is that of the kinematic check."""
    from volley_control.ct_pd import ComputedTorquePD
    from volley_description.arm_model import build_arm_model
    from volley_planner.algorithm1.algorithm1 import Algorithm1, PlanningInput, TaskState

    alg = Algorithm1(MotionDatabase.load(), cell, warm_start=True)
    law = ComputedTorquePD(build_arm_model(cell, "left"))
    sim = AirTableSim()
    _disable_paddle(sim, "right")
    st = HitStrategy(cell, "left", StrategyConfig(mode="human"), fp, database_hits=database_hits)
    rest = cell.rest_q("left")
    r, net_h = cell.params["puck"]["radius"], cell.params["table"]["net_height"]
    outcomes, speed_ratio = {}, []
    for s in throws(cell, "left", 20, seed=4):
        sim.reset()
        sim.set_puck_state(s)
        for _ in range(100):  # the strategy sees the flight 0.1 s after the throw
            sim.step()
        p, now = sim.puck_state(), sim.step_index * sim.dt
        res = st.plan(fp.predict(PuckState(p.x, p.y, p.vx, p.vy, p.wz), 1.6, now), now)
        if res.plan is None:
            outcomes["no plan"] = outcomes.get("no plan", 0) + 1
            continue
        h = res.plan
        t_hit = h.request_t_hit
        t_start = t_hit - round((t_hit - max(now + 0.04, t_hit - 0.45)) / 1e-3) * 1e-3
        pl = alg.plan(
            PlanningInput(
                current_time=now,
                start_time=t_start,
                start_state=TaskState(alg.rest),
                hit_state=TaskState(h.request_x, h.xd_base),
                t_hit=t_hit,
                compute_budget=1.0,
            )
        )
        if not pl.feasible:
            outcomes["infeasible"] = outcomes.get("infeasible", 0) + 1
            continue
        tr, outcome, crossed, t_touch = pl.trajectory, "miss", False, None
        while sim.step_index * sim.dt < h.t_hit + 2.0:
            t = sim.step_index * sim.dt
            q, qd = sim.arm_state("left")
            i = int(round((t - tr.t[0]) / 1e-3))
            if 0 <= i < len(tr.t):
                des = (tr.q[i], tr.qd[i], tr.qdd[i])
            else:
                des = (rest if i < 0 else tr.q[-1], np.zeros(3), np.zeros(3))
            sim.apply_effort("left", law.torque(q, qd, *des))
            before = sim.puck_state()
            sim.step()
            ps = sim.puck_state()
            if t_touch is None and abs(t - h.t_hit) < 0.05 and math.hypot(ps.vx - before.vx, ps.vy - before.vy) > 0.02:
                t_touch = t
            if t_touch is None:
                continue
            if t - t_touch > 0.03 and len(speed_ratio) < sum(outcomes.values()) + 1:
                speed_ratio.append(math.hypot(ps.vx, ps.vy) / np.linalg.norm(h.v_out))
            if abs(ps.x) < cell.params["table"]["net_thickness"] / 2 + r + 1e-3 and ps.y < net_h + r:
                outcome = "net"
                break
            crossed |= ps.x > 0
            if ps.y <= r + 2e-3 and ps.vy <= 0:
                outcome = "return" if crossed else "short"
                break
        outcomes[outcome] = outcomes.get(outcome, 0) + 1
    ratio = np.array(speed_ratio)
    print(
        f"closed loop, 20 throws: {outcomes}; outgoing speed / planned: median {np.median(ratio):.3f}, "
        f"range {ratio.min():.3f}-{ratio.max():.3f}"
    )
    planned = sum(v for k, v in outcomes.items() if k not in ("no plan", "infeasible"))
    assert outcomes.get("return", 0) >= 0.9 * planned and planned >= 15
    assert 0.9 <= np.median(ratio) <= 1.1

"""Strategy (eq. 40): unit checks of its parts, the modes, the hysteresis, and the open-loop
check of issue #5 -- 100 seeded human throws, the paddle moved kinematically through the
requested hit state in MuJoCo, returns over the net into the opponent's field."""
import math

import mujoco
import numpy as np
import pytest

from volley_description import load_cell
from volley_planner.flight_predictor import FlightPredictor, PuckState
from volley_planner.impact_model import ImpactParams, solve_hit
from volley_planner.motion_database import MotionDatabase
from volley_planner.strategy import (FilterConfig, HitStrategy, RequestFilter, StrategyConfig, damped_flight,
                                     release_velocities, solve_hit_batch, weights_for_mode)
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
    print("median opponent paddle speed [m/s], manipulability:", {k: tuple(round(x, 3) for x in v) for k, v in stats.items()})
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
        if t_hits and now > min(t_hits) + 0.05:     # this hit is over (the free flight goes on)
            break
    print(f"filter over {k + 1} frames: {flt.counters}")
    assert issued >= 1 and issued <= 5
    assert max(t_hits) - min(t_hits) <= flt.config.t_window + 1e-9
    assert flt.counters["suppressed"] + flt.counters["skipped"] > 10 * issued


# ----------------------------------------------------------------------- open-loop check
def _disable_paddle(sim, robot):
    for i in range(sim.model.npair):
        names = [mujoco.mj_id2name(sim.model, mujoco.mjtObj.mjOBJ_GEOM, g)
                 for g in (sim.model.pair_geom1[i], sim.model.pair_geom2[i])]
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
            hit_seen = True     # the soft contact takes ~15 steps: compare with before it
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


def test_open_loop_return_rate(cell, fp, database_hits):
    """Issue #5: >= 95 % of 100 random throws return over the net into the opponent's field
    when the paddle passes the requested hit state (kinematically, real MuJoCo contacts)."""
    sim = AirTableSim()
    _disable_paddle(sim, "right")     # the partner's paddle at rest must not catch the return
    st = HitStrategy(cell, "left", StrategyConfig(mode="cooperative"), fp, database_hits=database_hits)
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

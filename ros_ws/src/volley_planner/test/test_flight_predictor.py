"""Flight predictor: closed form vs. integration, hitting region vs. IK, hit candidates, and
0.3 s-ahead prediction against the MuJoCo sim (AirTableSim, paddle contacts disabled so
the puck flies freely; ground-truth states, no estimation noise)."""

import math

import mujoco
import numpy as np
import pytest

from volley_description import load_cell
from volley_perception.flight_predictor import FlightPredictor, PuckState
from volley_sim.sim_core import AirTableSim
from volley_sim.sim_core import PuckState as SimPuck


@pytest.fixture(scope="module")
def cell():
    return load_cell()


@pytest.fixture(scope="module")
def fp(cell):
    return FlightPredictor(cell)


def test_closed_form_matches_integration(fp):
    m = fp.model
    s0 = np.array([0.0, 0.8, 1.0, 0.5, 7.0])
    dt, s = 1e-5, s0.copy()
    for _ in range(30000):  # 0.3 s, RK-free fine Euler of dv = (a - c v) dt
        s[2:4] += dt * (m.acc - m.c * s[2:4])
        s[:2] += dt * s[2:4]
        s[4] -= dt * m.c_w * s[4]
    np.testing.assert_allclose(m.propagate(s0, 0.3)[0], s, atol=2e-5)


def test_bounce_reflects_at_the_board(fp):
    pred = fp.predict(PuckState(-0.9, 0.8, -2.0, 0.0, 0.0), horizon=0.5)
    b = pred.bounces[0]
    assert b.obstacle == "board_left" and b.before.x == pytest.approx(-1.2 + 0.035, abs=1e-6)
    assert b.after.vx == pytest.approx(-fp.model.e * b.before.vx, rel=1e-9)


def test_hitting_region_is_reachable(cell, fp):
    rng = np.random.default_rng(0)
    arm = cell.kinematics()
    lim = np.asarray(cell.params["arm"]["joint_range"])
    for robot in ("left", "right"):
        reg = fp.regions[robot]
        pts = np.column_stack([rng.uniform(-1.2, 1.2, 3000), rng.uniform(0, 1.6, 3000)])
        inside = reg.contains(pts)
        assert 0.2 < inside.mean() < 0.5
        assert np.all(np.sign(pts[inside, 0]) == (-1 if robot == "left" else 1))
        for p in pts[inside][:200]:  # some face/angle reaches it with the elbow-branch IK
            ok = False
            for phi in reg.phis:
                for side in (1.0, -1.0):
                    task, accepted = reg.hit_pose(p, phi, side)
                    if accepted:
                        q = arm.inverse(task)
                        q[2] = (q[2] + np.pi) % (2 * np.pi) - np.pi
                        assert np.all(q >= lim[:, 0]) and np.all(q <= lim[:, 1])
                        np.testing.assert_allclose(arm.forward(q)[:2], task[:2], atol=1e-9)
                        ok = True
                        break
                if ok:
                    break
            assert ok


def test_hit_candidates(fp):
    pred = fp.predict(PuckState(0.6, 1.2, -1.6, 0.4, 3.0), horizon=2.0)
    cands = fp.hit_candidates(pred, "left")
    assert len(cands) > 10
    t = np.array([c.t for c in cands])
    np.testing.assert_allclose(np.diff(t), 0.005, atol=1e-9)
    xy = np.array([[c.state.x, c.state.y] for c in cands])
    assert fp.regions["left"].contains(xy).all()
    assert fp.hit_candidates(pred, "right") == [] or fp.hit_candidates(pred, "right")[0].t < t[0]


def test_prediction_0p3s_ahead_matches_mujoco(fp):
    """30 seeded throws of 0.5..3 m/s in any direction with ±20 rad/s spin, each predicted
    0.3 s ahead from the simulated state at 0, 0.15, ..., 0.75 s."""
    sim = AirTableSim()
    for i in range(sim.model.npair):  # free flight: no paddle contacts
        if "paddle" in mujoco.mj_id2name(sim.model, mujoco.mjtObj.mjOBJ_GEOM, sim.model.pair_geom2[i]):
            sim.model.pair_margin[i] = -10.0
    rng = np.random.default_rng(7)
    errs, bounced = [], []
    starts = [0, 150, 300, 450, 600, 750]
    for _ in range(30):
        x, y = rng.uniform(0.15, 1.0) * rng.choice([-1, 1]), rng.uniform(0.5, 1.4)
        sp, ang, w = rng.uniform(0.5, 3.0), rng.uniform(0, 2 * np.pi), rng.uniform(-20, 20)
        sim.set_puck_state(SimPuck(x, y, 0.0, sp * math.cos(ang), sp * math.sin(ang), w))
        preds = {}
        for k in range(starts[-1] + 301):
            if k in starts:
                s = sim.puck_state()
                preds[k + 300] = fp.predict(PuckState(s.x, s.y, s.vx, s.vy, s.wz), horizon=0.3)
            if k in preds:
                pred = preds.pop(k)
                s, p = sim.puck_state(), pred.state_at(0.3)
                errs.append(math.hypot(s.x - p.x, s.y - p.y))
                bounced.append(len(pred.bounces) > 0)
            sim.step()
    errs, bounced = 1e3 * np.array(errs), np.array(bounced)
    eb = errs[bounced]
    print(
        f"0.3 s-ahead position error [mm] over {errs.size} predictions: median {np.median(errs):.2f}  "
        f"p75 {np.percentile(errs, 75):.2f}  p90 {np.percentile(errs, 90):.2f}  max {errs.max():.1f}"
    )
    print(
        f"  with a board/net contact in the window ({eb.size}): median {np.median(eb):.2f}  "
        f"p90 {np.percentile(eb, 90):.2f}; without: median {np.median(errs[~bounced]):.2f}  "
        f"max {errs[~bounced].max():.2f}"
    )
    assert np.median(errs) <= 5.0
    assert np.median(eb) <= 5.0
    assert errs[~bounced].max() <= 1.0

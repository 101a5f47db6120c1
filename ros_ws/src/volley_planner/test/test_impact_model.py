"""Impact model (paper Sec. V-A, ref. [34]): forward/inverse consistency, the φ_h choice, the
base<->table conversion, and agreement with MuJoCo collisions against a kinematically driven
paddle (a heavy planar test body whose velocity is re-imposed every step, built from
cell.yaml with build_mjcf + MjSpec; gravity and air damping off, as in
volley_description.calibrate_restitution)."""

import math

import mujoco
import numpy as np
import pytest

from volley_description import load_cell
from volley_description.mjcf import build_mjcf
from volley_perception.flight_predictor import PuckState
from volley_planner.strategy.impact_model import (
    ImpactParams,
    PaddleState,
    impact,
    paddle_from_task,
    solve_hit,
    task_from_paddle,
)


@pytest.fixture(scope="module")
def cell():
    return load_cell()


@pytest.fixture(scope="module")
def prm(cell):
    return ImpactParams.from_cell(cell.params)


def test_inverse_then_forward_gives_the_desired_velocity(prm):
    rng = np.random.default_rng(3)
    for _ in range(200):
        puck = PuckState(*rng.uniform(-1, 1, 2), *rng.uniform(-3, 3, 2), rng.uniform(-20, 20))
        v_out = rng.uniform(-3, 3, 2)
        if np.linalg.norm(v_out - puck.velocity) < 0.1:
            continue
        sol = solve_hit(
            puck,
            v_out,
            prm,
            omega_d=0.0,
            paddle_omega=rng.uniform(-2, 2),
            side=rng.choice([-1.0, 1.0]),
            offset=rng.uniform(-0.05, 0.05),
        )
        res = impact(puck, sol.paddle, prm)
        assert res.approaching and res.on_face
        np.testing.assert_allclose(res.after.velocity, v_out, atol=1e-9)
        assert res.after.omega == pytest.approx(sol.omega_out, abs=1e-9)


def test_phi_h_minimises_spin_error(prm):
    """(ω' - ω_d)² of solve_hit's φ_h is the minimum over a grid of paddle angles (each
    with the paddle velocity that still gives v')."""
    rng = np.random.default_rng(4)
    for omega_d in (0.0, 15.0, -15.0):
        puck = PuckState(0.0, 0.0, *rng.uniform(-2, 2, 2), rng.uniform(-10, 10))
        v_out = np.array([1.0, 1.5])
        sol = solve_hit(puck, v_out, prm, omega_d)
        dv = v_out - puck.velocity
        best = math.inf
        for beta in np.linspace(-math.atan(prm.mu), math.atan(prm.mu), 2001):  # the feasible cone
            w = puck.omega - 2 * np.linalg.norm(dv) * math.sin(beta) / prm.radius
            best = min(best, (w - omega_d) ** 2)
        assert (sol.omega_out - omega_d) ** 2 <= best + 1e-9
    # cooperative, small incoming spin: zero spin is reachable
    sol = solve_hit(PuckState(0, 0, -1.0, -0.5, 3.0), [1.0, 1.5], prm, 0.0)
    assert sol.omega_out == pytest.approx(0.0, abs=1e-9) and not sol.sliding


def test_base_frame_round_trip(cell):
    for robot in ("left", "right"):
        x, xd = np.array([1.1, 0.5, 0.64]), np.array([-1.0, 0.7, 0.3])
        pad = paddle_from_task(cell, robot, x, xd, side=1.0)
        pos, rot = cell.base_pose(robot)
        want = np.asarray(pos)[:2] + np.asarray(rot)[:2, :2] @ x[:2]
        np.testing.assert_allclose([pad.x, pad.y], want, atol=1e-12)
        x2, xd2, side = task_from_paddle(cell, robot, pad)
        np.testing.assert_allclose(x2, x, atol=1e-12)
        np.testing.assert_allclose(xd2, xd, atol=1e-12)
        assert side == 1.0
        # the +y face of link 3 (its frame's y axis mapped into the table) is pad.normal
        n_base = np.array([-math.sin(x[2]), math.cos(x[2]), 0.0])
        np.testing.assert_allclose((np.asarray(rot) @ n_base)[:2], pad.normal, atol=1e-12)


# --- MuJoCo agreement ----------------------------------------------------------------------
def _paddle_model(params, mass=100.0):
    spec = mujoco.MjSpec.from_string(build_mjcf(params))
    hx, hy, hz = params["arm"]["paddle_half_size"]
    body = spec.worldbody.add_body(name="test_paddle", pos=[0, 0, params["table"]["surface_z"]])
    for name, typ, axis in (
        ("tp_x", mujoco.mjtJoint.mjJNT_SLIDE, [1, 0, 0]),
        ("tp_y", mujoco.mjtJoint.mjJNT_SLIDE, [0, 1, 0]),
        ("tp_yaw", mujoco.mjtJoint.mjJNT_HINGE, [0, 0, 1]),
    ):
        body.add_joint(name=name, type=typ, axis=axis)
    body.mass, body.inertia, body.explicitinertial = mass, [mass * 0.01] * 3, True
    body.add_geom(name="test_paddle_geom", type=mujoco.mjtGeom.mjGEOM_BOX, size=[hx, hy, hz], contype=0, conaffinity=0)
    c, fp = params["contact"], params["friction"]["paddle"]
    spec.add_pair(
        geomname1="puck_collision",
        geomname2="test_paddle_geom",
        condim=3,
        friction=[fp, fp, 0.005, 0.0001, 0.0001],
        solref=[c["timeconst"], c["paddle_dampratio"]],
        solimp=c["solimp"],
    )
    model = spec.compile()
    model.opt.gravity[:] = 0.0
    for n in ("puck_x", "puck_y", "puck_yaw"):
        model.dof_damping[model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)]] = 0.0
    return model


def _simulate(model, cell, puck, paddle, max_steps=400):
    """Paddle driven kinematically (its velocity re-imposed every step). Returns the puck
    just before contact, the paddle at contact and the puck after separation."""
    data = mujoco.MjData(model)
    for robot, idx in cell.arms.items():
        data.qpos[idx.qpos] = cell.rest_q(robot)
    jid = lambda n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)  # noqa: E731
    pq = [model.jnt_qposadr[jid(n)] for n in ("puck_x", "puck_y", "puck_yaw")]
    pd = [model.jnt_dofadr[jid(n)] for n in ("puck_x", "puck_y", "puck_yaw")]
    tq = [model.jnt_qposadr[jid(n)] for n in ("tp_x", "tp_y", "tp_yaw")]
    td = [model.jnt_dofadr[jid(n)] for n in ("tp_x", "tp_y", "tp_yaw")]
    gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "test_paddle_geom")
    pgid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "puck_collision")
    data.qpos[pq] = [puck.x, puck.y, 0.0]
    data.qvel[pd] = [puck.vx, puck.vy, puck.omega]
    data.qpos[tq] = [paddle.x, paddle.y, paddle.phi]
    mujoco.mj_forward(model, data)
    before = at_contact = None
    after = 0
    for _ in range(max_steps):
        prev = data.qpos[pq].copy(), data.qvel[pd].copy(), data.qpos[tq].copy()
        data.qvel[td] = [paddle.vx, paddle.vy, paddle.omega]
        mujoco.mj_step(model, data)
        pairs = [{int(c.geom[0]), int(c.geom[1])} for c in data.contact[: data.ncon]]
        assert all(p == {pgid, gid} for p in pairs if pgid in p), "puck touched another geom"
        if {pgid, gid} in pairs:
            if before is None:
                q, v, tp = prev
                before = PuckState(q[0], q[1], v[0], v[1], v[2])
                at_contact = PaddleState(tp[0], tp[1], tp[2], paddle.vx, paddle.vy, paddle.omega, paddle.side)
            after = 0
        elif before is not None:
            after += 1
            if after >= 2:
                v = data.qvel[pd]
                return before, at_contact, PuckState(data.qpos[pq[0]], data.qpos[pq[1]], v[0], v[1], v[2])
    raise RuntimeError("no completed impact")


def test_outgoing_velocity_matches_mujoco(cell, prm):
    """100 random hits: paddle at a random angle and face moving towards the puck (up to
    1 m/s normal, ±0.5 m/s tangential, ±1 rad/s), puck arriving at 0.5..3 m/s relative, up to
    60° off the normal, spin ±15 rad/s, contact point within ±4 cm of the paddle centre."""
    model = _paddle_model(cell.params)
    rigid = ImpactParams.from_cell(cell.params, soft=False)
    rng = np.random.default_rng(1)
    err, err_dv, err_rigid = [], [], []
    while len(err) < 100:
        phi, side = rng.uniform(-np.pi, np.pi), rng.choice([-1.0, 1.0])
        n = side * np.array([-math.sin(phi), math.cos(phi)])
        t = np.array([-n[1], n[0]])
        v_pad = rng.uniform(0.0, 1.0) * n + rng.uniform(-0.5, 0.5) * t
        pad = PaddleState(-0.4, 1.0, phi, v_pad[0], v_pad[1], rng.uniform(-1, 1), side)
        c0 = (
            np.array([pad.x, pad.y])
            + rng.uniform(-0.04, 0.04) * pad.axis
            + (prm.radius + prm.half_thickness + 0.012) * n
        )
        a = rng.uniform(-1.05, 1.05)
        v = rng.uniform(0.5, 3.0) * (-math.cos(a) * n + math.sin(a) * t) + pad.point_velocity(c0 - prm.radius * n)
        before, at_contact, out = _simulate(model, cell, PuckState(*c0, *v, rng.uniform(-15, 15)), pad)
        pred = impact(before, at_contact, prm).after.velocity
        if np.linalg.norm(out.velocity) < 0.5:  # not a return stroke (puck nearly stopped)
            continue
        err.append(np.linalg.norm(out.velocity - pred) / np.linalg.norm(out.velocity))
        err_dv.append(np.linalg.norm(out.velocity - pred) / np.linalg.norm(out.velocity - before.velocity))
        err_rigid.append(
            np.linalg.norm(out.velocity - impact(before, at_contact, rigid).after.velocity)
            / np.linalg.norm(out.velocity)
        )
    err, err_dv, err_rigid = (100 * np.array(e) for e in (err, err_dv, err_rigid))
    for name, e in (("|dv'|/|v'|", err), ("|dv'|/|v'-v|", err_dv), ("rigid Coulomb |dv'|/|v'|", err_rigid)):
        print(
            f"impact model error {name} [%]: median {np.median(e):.2f}  p90 {np.percentile(e, 90):.2f}  "
            f"p95 {np.percentile(e, 95):.2f}  max {e.max():.2f}"
        )
    assert err.max() <= 5.0
    assert np.median(err) <= 2.0

"""Physics of the MuJoCo cell against closed-form and Pinocchio references.

- The free puck flies the parabola of in-plane gravity g sin(alpha).
- Measured restitution (volley_description.calibrate_restitution) matches cell.yaml.
- An unactuated arm in MuJoCo follows Pinocchio's forward dynamics (ABA) with the viscous
  friction of eq. 21, step by step and integrated over 1 s.
"""

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from volley_description.arm_model import build_arm_model
from volley_description.calibrate_restitution import phase_restitutions
from volley_description.cell import load_cell


def test_free_puck_parabola(cell_path):
    cell = load_cell(cell_path, {"puck": {"linear_damping": 0.0, "angular_damping": 0.0}})
    model = cell.model
    data = cell.make_data()
    ix, iy, _ = cell.puck_qpos
    # Across the net (x from -0.6 to +0.4) high above it; apex ~1.39 m, below the top board.
    data.qpos[[ix, iy]] = [-0.6, 0.6]
    data.qvel[cell.puck_dof] = [1.0, 2.0, 0.0]
    for idx in cell.arms.values():  # arms clear of the flight: held at rest
        data.qvel[idx.dof] = 0.0
    mujoco.mj_forward(model, data)
    ts, xs, ys = [], [], []
    rest = {r: data.qpos[idx.qpos].copy() for r, idx in cell.arms.items()}
    for _ in range(1000):
        ts.append(data.time)
        xs.append(data.qpos[ix])
        ys.append(data.qpos[iy])
        for r, idx in cell.arms.items():
            data.qpos[idx.qpos] = rest[r]
            data.qvel[idx.dof] = 0.0
        mujoco.mj_step(model, data)
        assert data.ncon == 0, "the puck must fly free"
    ts, xs, ys = map(np.asarray, (ts, xs, ys))
    cy = np.polyfit(ts, ys, 2)
    cx = np.polyfit(ts, xs, 1)
    res_y = np.abs(np.polyval(cy, ts) - ys).max()
    res_x = np.abs(np.polyval(cx, ts) - xs).max()
    t = cell.params["table"]
    g_in_plane = t["gravity"] * np.sin(np.radians(t["tilt_deg"]))
    print(f"\nparabola: residual x {res_x:.2e} m, y {res_y:.2e} m, accel {2 * cy[0]:.6f} vs {-g_in_plane:.6f}")
    assert res_x < 1e-3 and res_y < 1e-3
    assert abs(-2 * cy[0] - g_in_plane) < 1e-3 * g_in_plane
    assert cell.gravity_in_plane == pytest.approx(g_in_plane, rel=1e-12)


SPEEDS = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0)


@pytest.mark.parametrize("kind", ["board", "paddle"])
def test_restitution_matches_cell(cell, kind):
    """Every speed and every arrival phase within the time step: within 5 % of cell.yaml."""
    target = float(cell.params["restitution"][kind])
    lines = []
    for speed in SPEEDS:
        es = phase_restitutions(cell, kind, speed)
        lines.append(f"{speed} m/s: {es.mean():.4f} [{es.min():.4f}, {es.max():.4f}]")
        assert np.all(np.abs(es / target - 1.0) < 0.05), (speed, es)
        assert abs(es.mean() / target - 1.0) < 0.02, (speed, es.mean())
    print(f"\n{kind} e (target {target}): " + "; ".join(lines))


@pytest.mark.parametrize(
    "kind,where",
    [("board", {"board": "board_top"}), ("board", {"board": "board_right"}), ("paddle", {"robot": "right"})],
)
def test_restitution_other_surfaces(cell, kind, where):
    """The same calibration holds for the other boards and the other (mirrored) paddle."""
    target = float(cell.params["restitution"][kind])
    es = phase_restitutions(cell, kind, 1.5, **where)
    assert abs(es.mean() / target - 1.0) < 0.02 and np.all(np.abs(es / target - 1.0) < 0.05)


def _arm_rollout(cell, robot, q0, v0, timestep):
    """Run MuJoCo with zero ctrl from (q0, v0) for 1 s; return the max |qacc - ABA| over
    the steps and the final (q, v) of ``robot``'s arm."""
    model = cell.model
    saved = model.opt.timestep
    model.opt.timestep = timestep
    try:
        arm = build_arm_model(cell, robot)
        pdata = arm.data()
        data = cell.make_data()
        idx = cell.arms[robot]
        data.qpos[idx.qpos], data.qvel[idx.dof] = q0, v0
        data.ctrl[:] = 0.0
        worst = 0.0
        for _ in range(int(round(1.0 / timestep))):
            mujoco.mj_forward(model, data)
            q, v = data.qpos[idx.qpos].copy(), data.qvel[idx.dof].copy()
            assert np.all(data.qfrc_constraint[idx.dof] == 0.0), "contact or joint limit on the arm"
            a = pin.aba(arm.model, pdata, q, v, -arm.viscous_friction * v)
            worst = max(worst, float(np.abs(a - data.qacc[idx.dof]).max()))
            mujoco.mj_step(model, data)
        return worst, data.qpos[idx.qpos].copy(), data.qvel[idx.dof].copy()
    finally:
        model.opt.timestep = saved


@pytest.mark.parametrize("robot", ["left", "right"])
def test_unactuated_arm_matches_aba(cell, robot):
    rng = np.random.default_rng(7 if robot == "left" else 8)
    q0 = cell.rest_q(robot) + rng.uniform(-0.4, 0.4, 3)
    v0 = rng.uniform(-1.0, 1.0, 3)
    worst, q_mj, v_mj = _arm_rollout(cell, robot, q0, v0, cell.model.opt.timestep)

    arm = build_arm_model(cell, robot)
    pdata = arm.data()

    def f(_, s):
        q, v = s[:3], s[3:]
        return np.concatenate([v, pin.aba(arm.model, pdata, q, v, -arm.viscous_friction * v)])

    sol = solve_ivp(f, (0.0, 1.0), np.concatenate([q0, v0]), method="RK45", rtol=1e-11, atol=1e-12)
    q_ref, v_ref = sol.y[:3, -1], sol.y[3:, -1]
    err_q, err_v = np.abs(q_mj - q_ref).max(), np.abs(v_mj - v_ref).max()
    # The error is MuJoCo's time discretisation (semi-implicit Euler, first order in h):
    # one tenth of the step must give about one tenth of the error.
    _, q_fine, _ = _arm_rollout(cell, robot, q0, v0, cell.model.opt.timestep / 10)
    err_fine = np.abs(q_fine - q_ref).max()
    print(
        f"\n{robot}: max |qacc_mj - aba| {worst:.2e}; after 1 s |dq| {err_q:.2e} rad, |dv| {err_v:.2e} rad/s "
        f"(h/10: |dq| {err_fine:.2e})"
    )
    assert np.abs(q_ref - q0).max() > 0.1, "the arm should actually swing"
    assert worst < 1e-9
    # Semi-implicit Euler's global error ~ h/2 * T * |d qdd/dt| ~ 1e-3 rad here; 5 mrad bounds it.
    assert err_q < 5e-3 and err_v < 2e-2
    assert err_fine < 0.2 * err_q

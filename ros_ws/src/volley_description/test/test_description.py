"""The cell description: MuJoCo and Pinocchio agree, the generated MJCF is current and
honours the paper's numbers, the paper's example motion is feasible, and the closed-form
kinematics is self-consistent."""

import copy
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from volley_description.arm_model import build_arm_model
from volley_description.cell import load_cell_params
from volley_description.kinematics import PlanarArm
from volley_description.mjcf import ROBOTS, build_mjcf

ROBOT_LIST = list(ROBOTS)


def _random_state(rng, arm):
    lo, hi = arm.joint_range[:, 0], arm.joint_range[:, 1]
    return rng.uniform(lo, hi), rng.uniform(-3.0, 3.0, 3)


@pytest.mark.parametrize("robot", ROBOT_LIST)
def test_pinocchio_matches_mujoco_dynamics(cell, robot):
    """crba + armature, nonLinearEffects and gravity of the Pinocchio arm equal MuJoCo's
    mass-matrix block and qfrc_bias for that arm's dofs at 100 random states."""
    arm = build_arm_model(cell, robot)
    pdata = arm.data()
    bare = copy.deepcopy(arm.model)  # rigid bodies only: add the armature by hand
    bare.armature = np.zeros(3)
    bdata = bare.createData()
    idx = cell.arms[robot]
    data = cell.make_data()
    full = np.zeros((cell.model.nv, cell.model.nv))
    rng = np.random.default_rng(1 if robot == "left" else 2)
    worst = 0.0
    for _ in range(100):
        q, v = _random_state(rng, arm)
        data.qpos[idx.qpos], data.qvel[idx.dof] = q, v
        mujoco.mj_forward(cell.model, data)
        mujoco.mj_fullM(cell.model, data, full)
        m_mj = full[np.ix_(idx.dof, idx.dof)]
        m_pin = pin.crba(bare, bdata, q)
        m_pin = np.triu(m_pin) + np.triu(m_pin, 1).T + np.diag(arm.model.armature)
        nle = pin.nonLinearEffects(arm.model, pdata, q, v)
        worst = max(worst, np.abs(m_pin - m_mj).max(), np.abs(nle - data.qfrc_bias[idx.dof]).max())

        data.qvel[idx.dof] = 0.0
        mujoco.mj_forward(cell.model, data)
        grav = pin.computeGeneralizedGravity(arm.model, pdata, q)
        worst = max(worst, np.abs(grav - data.qfrc_bias[idx.dof]).max())
    print(f"\n{robot}: max |Pinocchio - MuJoCo| over M, nle, g: {worst:.2e}")
    assert worst < 1e-9
    np.testing.assert_allclose(arm.model.armature, cell.params["arm"]["armature"], rtol=0, atol=0)


def _segment(a, b, n):
    s = np.linspace(0.0, 1.0, n)[:, None]
    return (1 - s) * np.asarray(a) + s * np.asarray(b)


def test_paper_example_is_feasible(cell):
    """Sec. V-D: rest x = (1.3, 0.3, pi/4) -> hit x_h = (1.1, 0.5, 0.64) -> rest, sampled
    along straight task-space segments: reachable on the configured elbow branch, inside
    the joint limits, and away from singularity."""
    kin = cell.kinematics()
    rest = np.array([1.3, 0.3, np.pi / 4])
    hit = np.array([1.1, 0.5, 0.64])
    np.testing.assert_allclose(cell.params["arm"]["rest_task"], rest, atol=1e-15)
    rng = np.asarray(cell.params["arm"]["joint_range"], float)
    path = np.vstack([_segment(rest, hit, 200), _segment(hit, rest, 200)])
    sigma_min = np.inf
    for x in path:
        q = kin.inverse(x)
        assert np.all(q >= rng[:, 0]) and np.all(q <= rng[:, 1]), (x, q)
        assert np.sign(q[1]) == kin.elbow_sign
        np.testing.assert_allclose(kin.forward(q), x, atol=1e-12, rtol=0)
        sigma_min = min(sigma_min, np.linalg.svd(kin.jacobian(q), compute_uv=False)[-1])
    print(
        f"\nSec. V-D path: smallest Jacobian singular value {sigma_min:.4f}; "
        f"q_rest {np.round(kin.inverse(rest), 4)}, q_hit {np.round(kin.inverse(hit), 4)}"
    )
    assert sigma_min > 0.05


def test_committed_mjcf_is_current(cell_path):
    xml = Path(__file__).resolve().parents[1] / "mjcf" / "cell.xml"
    assert xml.read_text(encoding="utf-8") == build_mjcf(load_cell_params(cell_path)), (
        "mjcf/cell.xml is stale: regenerate it with `write_mjcf mjcf/cell.xml`"
    )


def test_mjcf_numbers(cell):
    model = cell.model
    assert cell.tau_nom == 18.4
    for a in range(model.nu):
        np.testing.assert_array_equal(model.actuator_ctrlrange[a], [-18.4, 18.4])
        assert model.actuator_ctrllimited[a]
    assert model.nu == 6
    t = cell.params["table"]
    alpha = np.radians(t["tilt_deg"])
    np.testing.assert_allclose(
        model.opt.gravity, [0.0, -t["gravity"] * np.sin(alpha), -t["gravity"] * np.cos(alpha)], atol=1e-12
    )
    assert 10.0 <= t["tilt_deg"] <= 20.0
    assert model.opt.timestep == cell.params["timestep"]


def test_arms_are_mirror_images(cell):
    """Same joint angles -> paddle positions mirrored in table x (x -> -x)."""
    model, data = cell.model, cell.make_data()
    sites = {r: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"{r}_paddle_centre") for r in ROBOTS}
    rng = np.random.default_rng(3)
    kin = cell.kinematics()
    for _ in range(10):
        q = rng.uniform(-1.5, 1.5, 3)
        for r in ROBOTS:
            data.qpos[cell.arms[r].qpos] = q
        mujoco.mj_forward(model, data)
        left, right = data.site_xpos[sites["left"]], data.site_xpos[sites["right"]]
        np.testing.assert_allclose(left, right * [-1.0, 1.0, 1.0], atol=1e-12)
        # and the site is the closed-form FK in the base frame
        for r in ROBOTS:
            pos, rot = cell.base_pose(r)
            np.testing.assert_allclose(rot.T @ (data.site_xpos[sites[r]] - pos), [*kin.forward(q)[:2], 0.0], atol=1e-12)


def _branch_q(rng, kin, n):
    """Random joint angles inside the limits on the configured elbow branch."""
    q = np.column_stack(
        [rng.uniform(-1.5, 1.5, n), kin.elbow_sign * rng.uniform(0.05, 2.7, n), rng.uniform(-2.7, 2.7, n)]
    )
    return q


def test_jacobian_matches_finite_differences(cell):
    kin = cell.kinematics()
    rng = np.random.default_rng(4)
    eps = 1e-6
    for q in rng.uniform(-3, 3, (50, 3)):
        fd = np.column_stack([(kin.forward(q + eps * e) - kin.forward(q - eps * e)) / (2 * eps) for e in np.eye(3)])
        np.testing.assert_allclose(kin.jacobian(q), fd, atol=1e-8)


def test_ik_inverts_fk_on_branch(cell):
    kin = cell.kinematics()
    rng = np.random.default_rng(5)
    for q in _branch_q(rng, kin, 200):
        np.testing.assert_allclose(kin.inverse(kin.forward(q)), q, atol=1e-10)
    np.testing.assert_allclose(kin.forward(cell.rest_q("left")), cell.params["arm"]["rest_task"], atol=1e-12)


def test_kinematics_errors():
    kin = PlanarArm([0.7, 0.6, 0.2])
    with pytest.raises(ValueError, match="out of reach"):
        kin.inverse([2.0, 0.0, 0.0])
    with pytest.raises(ValueError):
        PlanarArm([0.7, 0.6])
    with pytest.raises(ValueError):
        PlanarArm([0.7, 0.6, 0.2], elbow_sign=0)


@pytest.mark.parametrize("text", ["table: {width: 2.4}\n", "- 1\n- 2\n", ""])
def test_bad_cell_file_raises(tmp_path, text):
    bad = tmp_path / "bad.yaml"
    bad.write_text(text, encoding="utf-8")
    with pytest.raises(ValueError, match="not a cell description"):
        load_cell_params(bad)


def test_wrap_angle_keeps_floats_floats_and_wraps_arrays_alike():
    import math

    from volley_description.kinematics import wrap_angle

    a = np.array([-3 * math.pi, -math.pi, 0.0, math.pi, 2.5 * math.pi])
    wrapped = wrap_angle(a)
    assert isinstance(wrap_angle(3.5), float) and isinstance(wrapped, np.ndarray)
    np.testing.assert_allclose(wrapped, [-math.pi, -math.pi, 0.0, -math.pi, 0.5 * math.pi], atol=1e-12)
    assert [wrap_angle(float(v)) for v in a] == wrapped.tolist()
    assert np.all((wrapped >= -math.pi) & (wrapped < math.pi))

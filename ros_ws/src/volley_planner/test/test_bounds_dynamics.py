"""Closed-form 3R dynamics vs Pinocchio, and the interval extensions of M, N, M^-1."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from volley_description import load_cell
from volley_description.arm_model import build_arm_model
from volley_planner.bounds.arm_dynamics import ArmDynamics
from volley_planner.bounds.intervals import Interval
from volley_planner.bounds.kinematic_bounds import jacobian_inverse_interval
from volley_planner.bounds.contact_torque import jacobian_transpose_interval
from volley_planner.bounds.torque_bounds import inverse_mass_matrix_adj_det


@pytest.fixture(scope="module")
def cell():
    return load_cell()


@pytest.fixture(scope="module")
def dyn(cell):
    return ArmDynamics.from_cell(cell)


@pytest.mark.parametrize("robot", ["left", "right"])
def test_closed_form_matches_pinocchio(cell, dyn, robot):
    pin = pytest.importorskip("pinocchio")
    am = build_arm_model(cell, robot)
    data = am.data()
    rng = np.random.default_rng(42)
    np.testing.assert_allclose(am.viscous_friction, dyn.viscous_friction)
    for _ in range(100):
        q = rng.uniform(-np.pi, np.pi, 3)
        qd = rng.uniform(-8, 8, 3)
        qdd = rng.uniform(-50, 50, 3)
        m = pin.crba(am.model, data, q)  # includes model.armature (Pinocchio 4.1)
        m = np.triu(m) + np.triu(m, 1).T
        g = pin.computeGeneralizedGravity(am.model, data, q)
        nle = pin.nonLinearEffects(am.model, data, q, qd)
        np.testing.assert_allclose(dyn.mass_matrix(q), m, atol=1e-10, rtol=0)
        np.testing.assert_allclose(dyn.gravity_torque(q), g, atol=1e-10, rtol=0)
        np.testing.assert_allclose(dyn.coriolis(q, qd), nle - g, atol=1e-10, rtol=0)
        tau = pin.rnea(am.model, data, q, qd, qdd)  # rnea also includes armature
        np.testing.assert_allclose(dyn.inverse_dynamics(q, qd, qdd, friction=False), tau, atol=1e-9, rtol=0)
    np.testing.assert_allclose(dyn.friction(np.array([1.0, -2.0, 3.0])), [0.05, -0.1, 0.06])


def _box(rng, n, center_scale, width):
    c = rng.uniform(-center_scale, center_scale, (n, 3))
    r = rng.uniform(0, width, (n, 3))
    return Interval(c - r, c + r)


def _inside(rng, box, k):
    u = rng.uniform(0, 1, (k,) + box.shape)
    u[0], u[1] = 0, 1
    return np.clip(box.lo + u * box.width, box.lo, box.hi)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), width=st.sampled_from([1e-4, 0.02, 0.2]), coulomb=st.booleans())
def test_interval_extensions_enclose_samples(dyn, seed, width, coulomb):
    rng = np.random.default_rng(seed)
    d = (
        dyn
        if not coulomb
        else ArmDynamics(
            dyn.link_lengths,
            dyn.link_masses,
            dyn.link_com,
            dyn.link_izz,
            dyn.armature,
            dyn.viscous_friction,
            [0.1, 0.05, 0.02],
            dyn.gravity + [0.0, 0.7],
        )
    )
    n = 16
    q = _box(rng, n, np.pi, width)
    qd = _box(rng, n, 6.0, 10 * width)
    m = d.mass_matrix_interval(q)
    nn = d.nonlinear_interval(q, qd)
    g = d.gravity_interval(q)
    c = d.coriolis_interval(q, qd)
    minv = inverse_mass_matrix_adj_det(m)
    cbar = d.coriolis_norm_coefficients(q)
    qs, qds = _inside(rng, q, 60), _inside(rng, qd, 60)
    for qi, qdi in zip(qs, qds):
        mi = d.mass_matrix(qi)
        assert np.all(m.lo <= mi) and np.all(mi <= m.hi)
        ni = d.nonlinear(qi, qdi)
        assert np.all(nn.lo <= ni) and np.all(ni <= nn.hi)
        gi, ci = d.gravity_torque(qi), d.coriolis(qi, qdi)
        assert np.all(g.lo <= gi) and np.all(gi <= g.hi)
        assert np.all(c.lo <= ci) and np.all(ci <= c.hi)
        inv = np.linalg.inv(mi)
        assert np.all(minv.lo <= inv + 1e-9 * np.abs(inv)) and np.all(inv - 1e-9 * np.abs(inv) <= minv.hi)
        assert np.all(np.abs(ci) <= cbar * np.abs(qdi).max(-1, keepdims=True) ** 2 + 1e-12)


def test_interval_jacobians_enclose_samples(cell):
    arm = cell.kinematics()
    rng = np.random.default_rng(3)
    q = Interval(np.array([[-0.3, 0.8, 0.1]]) - 0.02, np.array([[-0.3, 0.8, 0.1]]) + 0.02)
    jinv = jacobian_inverse_interval(arm.l, q)
    theta = Interval(
        np.stack([q.lo[:, 0], q.lo[:, 0] + q.lo[:, 1], q.lo.sum(-1)], -1),
        np.stack([q.hi[:, 0], q.hi[:, 0] + q.hi[:, 1], q.hi.sum(-1)], -1),
    )
    jt = jacobian_transpose_interval(arm.l, theta)
    for qi in _inside(rng, q, 200):
        j = arm.jacobian(qi[0])
        inv = np.linalg.inv(j)
        assert np.all(jinv.jinv.lo[0] <= inv + 1e-12) and np.all(inv - 1e-12 <= jinv.jinv.hi[0])
        w2 = inv[0] + inv[1]
        assert np.all(jinv.row_w2.lo[0] <= w2 + 1e-12) and np.all(w2 - 1e-12 <= jinv.row_w2.hi[0])
        assert np.all(jt.lo[0] <= j.T + 1e-12) and np.all(j.T - 1e-12 <= jt.hi[0])


def test_typical_inverse_mass_is_a_fair_guess(dyn):
    lam, minv = dyn.typical_inverse_mass
    rng = np.random.default_rng(0)
    q = rng.uniform(-np.pi, np.pi, (500, 3))
    ev = np.linalg.eigvalsh(dyn.mass_matrix(q))[:, 0]
    assert lam <= ev.min() * 1.05 and lam > 0
    assert np.all(np.abs(np.linalg.inv(dyn.mass_matrix(q))) <= minv * 1.05)

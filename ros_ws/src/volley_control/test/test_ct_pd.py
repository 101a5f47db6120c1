"""CT+PD law and reference interpolation without ROS (issue #4, unit tests)."""

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from volley_control.ct_pd import PAPER_KP, PAPER_KV, ComputedTorquePD
from volley_control.reference import JointTrajectory, Reference, TrajectoryError, build_trajectory, hold, move_to
from volley_description import joint_names, load_cell
from volley_description.arm_model import build_arm_model

CELL = load_cell()
ARM = build_arm_model(CELL, "left")
KP, KV = np.array(PAPER_KP), np.array(PAPER_KV)


def plant_acceleration(data, q, qd, tau):
    """The true arm: Pinocchio ABA with the cell's viscous friction."""
    return pin.aba(ARM.model, data, q, qd, tau - ARM.viscous_friction * qd)


def desired(t):
    """A smooth test reference around the rest pose."""
    q0 = CELL.rest_q("left")
    w = np.array([3.0, 4.0, 5.0])
    a = np.array([0.2, 0.3, 0.4])
    return q0 + a * np.sin(w * t), a * w * np.cos(w * t), -a * w * w * np.sin(w * t)


def test_closed_loop_error_obeys_the_linear_error_dynamics_under_disturbance():
    """Exact model: ë + K_v ė + K_p e = M⁻¹ τ_dist at every instant (Sec. IV-C). Integrate the
    arm with ABA under the CT+PD law plus a disturbance, and beside it the linear error ODE
    driven by w(t) = M(q(t))⁻¹ τ_dist(t); the two errors must coincide."""
    law = ComputedTorquePD(ARM)
    data = ARM.model.createData()

    def tau_dist(t):
        return np.array([0.8 * np.sin(7 * t), -0.5 * np.cos(11 * t), 0.3 * np.sin(13 * t + 1.0)])

    def rhs(t, x):
        q, qd, e_lin, ed_lin = x[0:3], x[3:6], x[6:9], x[9:12]
        qd_, qdd_ = desired(t)[1:]
        q_d = desired(t)[0]
        tau = law.torque(q, qd, q_d, qd_, qdd_) + tau_dist(t)
        qdd = plant_acceleration(data, q, qd, tau)
        w = np.linalg.solve(law.mass_matrix(q), tau_dist(t))
        edd_lin = -KV * ed_lin - KP * e_lin + w
        return np.concatenate([qd, qdd, ed_lin, edd_lin])

    e0 = np.array([0.01, -0.02, 0.015])
    q_d0, qd_d0, _ = desired(0.0)
    x0 = np.concatenate([q_d0 + e0, qd_d0, e0, np.zeros(3)])
    sol = solve_ivp(rhs, (0.0, 1.0), x0, method="DOP853", rtol=1e-10, atol=1e-12, dense_output=True)
    ts = np.linspace(0, 1, 201)
    xs = sol.sol(ts)
    e_true = xs[0:3] - np.array([desired(t)[0] for t in ts]).T
    np.testing.assert_allclose(e_true, xs[6:9], atol=1e-8)
    assert np.abs(xs[6:9]).max() > 1e-3  # the disturbance does move the error


def test_step_response_is_critically_damped():
    """No disturbance, initial error e0: e(t) = e0 (1 + ωt) e^{-ωt}, ω = sqrt(k_p): no overshoot."""
    law = ComputedTorquePD(ARM)
    data = ARM.model.createData()
    q_ref = CELL.rest_q("left")
    e0 = np.array([0.05, -0.04, 0.03])

    def rhs(t, x):
        q, qd = x[:3], x[3:]
        tau = law.torque(q, qd, q_ref, np.zeros(3), np.zeros(3))
        return np.concatenate([qd, plant_acceleration(data, q, qd, tau)])

    ts = np.linspace(0, 0.5, 101)
    sol = solve_ivp(rhs, (0, 0.5), np.concatenate([q_ref + e0, np.zeros(3)]), t_eval=ts, rtol=1e-10, atol=1e-12)
    e = sol.y[:3] - q_ref[:, None]
    omega = np.sqrt(KP)[:, None]
    np.testing.assert_allclose(e, e0[:, None] * (1 + omega * ts) * np.exp(-omega * ts), atol=1e-8)
    assert np.all(np.sign(e) == np.sign(e0)[:, None]) or np.all(np.abs(e[:, -1]) < 1e-6)


def test_quintic_hermite_reproduces_points_and_derivatives_exactly():
    rng = np.random.default_rng(2)
    t = np.array([0, 7_000_000, 20_000_000, 21_000_000, 50_000_000])
    q, qd, qdd = rng.normal(size=(5, 3)), rng.normal(size=(5, 3)), rng.normal(size=(5, 3)) * 10
    traj = JointTrajectory(1_000_000_000 + t, q, qd, qdd)
    for i in range(4):  # at every point, approached from the segment that starts there
        d = traj.sample(1_000_000_000 + int(t[i]))
        np.testing.assert_allclose(d.q, q[i], atol=1e-12)
        np.testing.assert_allclose(d.qd, qd[i], atol=1e-10)
        np.testing.assert_allclose(d.qdd, qdd[i], atol=1e-8)
    # ... and at the segment ends (1 ns before the next point)
    for i in range(1, 5):
        d = traj.sample(1_000_000_000 + int(t[i]) - 1)
        np.testing.assert_allclose(d.q, q[i], atol=1e-6)
        np.testing.assert_allclose(d.qd, qd[i], atol=1e-3)
    end = traj.sample(2_000_000_000)
    np.testing.assert_allclose(end.q, q[-1])
    assert not end.qd.any() and not end.qdd.any()


def test_interpolation_is_consistent_with_its_own_derivatives():
    rng = np.random.default_rng(3)
    traj = JointTrajectory(
        [0, 100_000_000, 250_000_000], rng.normal(size=(3, 3)), rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
    )
    h = 1000  # ns
    for t in (10_000_000, 123_456_789, 200_000_000):
        a, b = traj.sample(t - h), traj.sample(t + h)
        np.testing.assert_allclose((b.q - a.q) / (2 * h * 1e-9), traj.sample(t).qd, atol=1e-5)
        np.testing.assert_allclose((b.qd - a.qd) / (2 * h * 1e-9), traj.sample(t).qdd, atol=1e-3)


NAMES = joint_names("left")


def _points(n=3, q=None):
    q = np.zeros((n, 3)) if q is None else q
    return [list(x) for x in q], [[0.0] * 3] * n, [[0.0] * 3] * n


@pytest.mark.parametrize(
    "names, tfs, q, v, a, field",
    [
        (["left_joint_1", "left_joint_2", "wrist"], [0, 1, 2], *_points(), "joint_names"),
        (NAMES, [], [], [], [], "points"),
        (NAMES, [0, 1, 2], [[0, 0, 0], [0, 0], [0, 0, 0]], *_points()[1:], "points[1].positions"),
        (NAMES, [0, 1, 2], [[0, 0, 0], [0, float("nan"), 0], [0, 0, 0]], *_points()[1:], "points[1].positions"),
        (
            NAMES,
            [0, 1, 2],
            _points()[0],
            [[0, 0, 0], [0, 0, 0], [0, 0, float("inf")]],
            _points()[2],
            "points[2].velocities",
        ),
        (NAMES, [0, 2, 2], *_points(), "points[2].time_from_start"),
        (NAMES, [0, 1, 2], [[0, 0, 0], [0, 9.0, 0], [0, 0, 0]], *_points()[1:], "points[1].positions"),  # joint range
    ],
)
def test_malformed_trajectories_are_rejected_naming_the_field(names, tfs, q, v, a, field):
    with pytest.raises(TrajectoryError) as err:
        build_trajectory(NAMES, names, 0, tfs, q, v, a, ARM.joint_range)
    assert err.value.field == field


def test_names_in_any_order_are_reordered():
    traj = build_trajectory(
        NAMES, list(reversed(NAMES)), 5, [0, 10], [[3, 2, 1], [3, 2, 1]], [[0, 0, 0]] * 2, [[0, 0, 0]] * 2
    )
    np.testing.assert_allclose(traj.q[0], [1, 2, 3])


def test_splice_replaces_the_rest_of_the_motion_from_its_start_and_checks_continuity():
    rest = CELL.rest_q("left")
    ref = Reference(hold(rest))
    t0 = 1_000_000_000
    target = rest + np.array([0.1, 0.0, 0.0])
    motion = move_to(t0 + 100_000_000, rest, np.zeros(3), target, 0.5)
    ref.splice(motion, t0, 0.01, 0.1, 5_000_000)
    np.testing.assert_allclose(ref.desired(t0 + 50_000_000).q, rest)  # before it starts
    assert ref.desired(t0 + 300_000_000).q[0] > rest[0]  # while it runs
    np.testing.assert_allclose(ref.desired(t0 + 700_000_000).q, target)  # held after its end
    jump = move_to(t0 + 800_000_000, rest, np.zeros(3), rest, 0.2)  # starts far from target
    with pytest.raises(TrajectoryError) as err:
        ref.splice(jump, t0 + 700_000_000, 0.01, 0.1, 5_000_000)
    assert err.value.field == "points[0].positions"
    late = move_to(t0, target, np.zeros(3), rest, 0.2)
    with pytest.raises(TrajectoryError) as err:
        ref.splice(late, t0 + 700_000_000, 0.01, 0.1, 5_000_000)
    assert err.value.field == "header.stamp"
    np.testing.assert_allclose(ref.desired(t0 + 900_000_000).q, target)  # rejections changed nothing

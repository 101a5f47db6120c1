"""AirTableSim without ROS: validation, clipping, resets, instability recovery."""

import math

import numpy as np
import pytest

from volley_sim.sim_core import AirTableSim, CommandError, PuckState


@pytest.fixture(scope="module")
def sim():
    return AirTableSim()


def test_time_is_an_exact_step_counter(sim):
    t0 = sim.time_ns
    for _ in range(7):
        sim.step()
    assert sim.time_ns - t0 == 7 * 1_000_000


def test_effort_reordered_by_joint_name(sim):
    tau = sim.parse_effort("left", ["left_joint_3", "left_joint_1", "left_joint_2"], [3.0, 1.0, 2.0])
    assert tau.tolist() == [1.0, 2.0, 3.0]


@pytest.mark.parametrize(
    "names, efforts, field",
    [
        (["left_joint_1", "left_joint_2"], [0.0, 0.0], "name"),  # missing joint
        (["left_joint_1", "left_joint_2", "right_joint_3"], [0, 0, 0], "name"),  # wrong arm
        (["left_joint_1", "left_joint_2", "left_joint_3"], [0.0, 0.0], "effort"),  # wrong length
        (["left_joint_1", "left_joint_2", "left_joint_3"], [0.0, math.nan, 0.0], "effort"),
        (["left_joint_1", "left_joint_2", "left_joint_3"], [math.inf, 0.0, 0.0], "effort"),
    ],
)
def test_bad_effort_commands_name_the_field(sim, names, efforts, field):
    with pytest.raises(CommandError) as err:
        sim.parse_effort("left", names, efforts)
    assert err.value.field == field


def test_clipping_is_counted_per_joint(sim):
    before = sim.counters.clips["right_joint_2"]
    clipped = sim.apply_effort("right", np.array([1.0, -40.0, 18.4]))
    assert clipped == [1]
    assert sim.torque["right"].tolist() == [1.0, -18.4, 18.4]
    assert sim.counters.clips["right_joint_2"] == before + 1
    sim.apply_effort("right", np.zeros(3))


def test_puck_state_roundtrip_and_rejections(sim):
    sim.set_puck_state(PuckState(0.3, 0.8, 0.5, 1.0, -0.5, 3.0))
    s = sim.puck_state()
    assert (s.x, s.y, s.yaw, s.vx, s.vy, s.wz) == pytest.approx((0.3, 0.8, 0.5, 1.0, -0.5, 3.0))
    for bad, field in [
        (PuckState(5.0, 0.8, 0, 0, 0, 0), "pose.position"),
        (PuckState(0.0, math.nan, 0, 0, 0, 0), "pose/twist"),
        (PuckState(0.0, 0.8, 0, 50.0, 0, 0), "twist"),
    ]:
        with pytest.raises(CommandError) as err:
            sim.set_puck_state(bad)
        assert err.value.field == field
    assert sim.puck_state().x == pytest.approx(0.3)  # rejected input changed nothing


def test_reset_restores_state_but_not_time(sim):
    q_rest = {r: sim.cell.rest_q(r) for r in ("left", "right")}
    sim.apply_effort("left", np.array([10.0, -5.0, 2.0]))
    for _ in range(50):
        sim.step()
    t = sim.time_ns
    sim.reset()
    assert sim.time_ns == t
    for r in ("left", "right"):
        q, v = sim.arm_state(r)
        np.testing.assert_allclose(q, q_rest[r], atol=1e-12)
        np.testing.assert_allclose(v, 0.0)
        assert not sim.torque[r].any()
    s = sim.puck_state()
    assert (s.x, s.y) == tuple(sim.cell.params["puck"]["initial_position"])


def test_nan_state_is_reported_reset_and_stepping_goes_on():
    sim = AirTableSim()
    sim.data.qvel[sim.cell.arms["left"].dof[0]] = math.nan
    problem = sim.step()
    assert problem is not None and "BADQVEL" in problem
    assert sim.counters.instabilities == 1 and sim.counters.resets == 1
    assert np.all(np.isfinite(sim.data.qpos))
    assert sim.step() is None


def test_puck_flies_and_bounces_inside_the_table():
    """A fast puck stays on the table for 3 s: boards and net contain it."""
    sim = AirTableSim()
    sim.set_puck_state(PuckState(-0.6, 1.0, 0.0, 4.0, 2.0, 0.0))
    w = sim.cell.params["table"]["width"] / 2
    for _ in range(3000):
        assert sim.step() is None
        s = sim.puck_state()
        assert abs(s.x) < w and -0.01 < s.y < sim.cell.params["table"]["length"] + 0.01


def test_the_brake_holds_an_arm_where_it_was_until_the_next_command():
    """A gone controller's arm (engage_brake): held at the position of that moment against
    in-plane gravity and its own speed, within tau_nom; a command releases it."""
    sim = AirTableSim()
    sim.apply_effort("left", np.array([6.0, 3.0, 0.5]))
    for _ in range(150):  # the arm swings under a constant torque
        sim.step()
    q0, qd0 = sim.arm_state("left")
    assert np.abs(qd0).max() > 0.3
    sim.engage_brake("left")
    peak = 0.0
    for _ in range(2000):
        sim.step()
        peak = max(peak, np.abs(sim.torque["left"]).max())
    q, qd = sim.arm_state("left")
    assert np.abs(q - q0).max() < 0.15 and np.abs(qd).max() < 1e-3, (q - q0, qd)
    assert peak <= sim.tau_nom
    sim.apply_effort("left", np.zeros(3))
    assert "left" not in sim.braked and np.all(sim.torque["left"] == 0.0)

"""The wrench on a paddle read from MuJoCo's contact forces: a puck shot at the resting left
paddle gives it the impulse the puck loses (Newton's third law, base frame), its moment about
the paddle centre is the lever arm of where it hit, and nothing is read without a contact."""

import mujoco
import numpy as np
import pytest

from volley_sim.paddle_contact import PaddleContacts
from volley_sim.sim_core import AirTableSim, PuckState


def shoot(offset: float, speed: float = 2.0, steps: int = 60):
    """The puck ``offset`` m along the paddle from its centre, 6 cm in front of its +y face,
    moving at ``speed`` onto it; returns (impulse on the paddle, its moment, the puck's momentum
    change in the base frame, the steps in contact, the wrenches read)."""
    sim = AirTableSim()
    contacts = PaddleContacts(sim.cell, ("left", "right"))
    m, d = sim.model, sim.data
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "left_paddle_centre")
    centre, axes = d.site_xpos[site].copy(), d.site_xmat[site].reshape(3, 3).copy()
    p = centre + 0.06 * axes[:, 1] + offset * axes[:, 0]
    v = -speed * axes[:, 1]
    sim.set_puck_state(PuckState(p[0], p[1], 0.0, v[0], v[1], 0.0))
    dof = sim.cell.puck_index("puck").dof
    mass = float(m.body_mass[m.jnt_bodyid[m.dof_jntid[dof[0]]]])
    v0 = d.qvel[dof][:2].copy()
    impulse, moment, read = np.zeros(2), 0.0, []
    for _ in range(steps):
        sim.step()
        w = contacts.wrenches(d)
        assert set(w) <= {"left"}
        if w:
            impulse += w["left"].force * sim.dt
            moment += w["left"].torque * sim.dt
            read.append(w["left"])
    rot = sim.cell.base_pose("left")[1]
    dp = rot.T @ np.array([*(mass * (d.qvel[dof][:2] - v0)), 0.0])
    return impulse, moment, dp[:2], read


def test_the_paddle_gets_the_impulse_the_puck_loses():
    impulse, _, dp, read = shoot(0.0)
    assert 5 <= len(read) <= 40  # a soft contact of a few ms
    assert np.linalg.norm(impulse) > 0.05  # 30 g at 2 m/s, restitution ~0.6
    # the rest of the puck's change is the air cushion and gravity over the 60 ms
    assert np.linalg.norm(impulse + dp) <= 0.1 * np.linalg.norm(dp)


@pytest.mark.parametrize("offset", [-0.02, 0.02])
def test_the_moment_is_the_lever_arm_of_the_contact(offset):
    impulse, moment, _, read = shoot(offset)
    # the push is along the face normal: its moment about the centre is offset x push
    assert moment == pytest.approx(-offset * np.linalg.norm(impulse), rel=0.15)
    assert np.mean([w.offset for w in read]) == pytest.approx(offset, abs=2e-3)


def test_no_contact_no_wrench():
    sim = AirTableSim()
    contacts = PaddleContacts(sim.cell, ("left", "right"))
    for _ in range(20):
        sim.step()
        assert contacts.wrenches(sim.data) == {}

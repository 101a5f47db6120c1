"""Independent references for the planner tests: Pinocchio's paddle kinematics and inverse
dynamics (with the cell's viscous friction), and angle wrapping."""

import numpy as np


def pin_task(arm, q, qd):
    """(x, y, phi) and its velocity of the paddle centre by Pinocchio."""
    import pinocchio as pin

    data = arm.data()
    pin.forwardKinematics(arm.model, data, q, qd)
    pin.updateFramePlacements(arm.model, data)
    m = data.oMf[arm.paddle_frame]
    x = np.r_[m.translation[:2], np.arctan2(m.rotation[1, 0], m.rotation[0, 0])]
    v = pin.getFrameVelocity(arm.model, data, arm.paddle_frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    return x, np.r_[v.linear[:2], v.angular[2]]


def pin_tau(arm, q, qd, qdd):
    """Inverse-dynamics torques along sampled q, q̇, q̈ (n, 3)."""
    import pinocchio as pin

    data = arm.data()
    return np.array([pin.rnea(arm.model, data, a, b, c) for a, b, c in zip(q, qd, qdd)]) + arm.viscous_friction * qd


def wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi

"""Pinocchio model of one arm, built from the compiled MuJoCo model of the cell.

Building from ``mujoco.MjModel`` (rather than parsing the MJCF a second time) means both
engines use the very same compiled numbers: body placements, COMs, principal inertias and
their frames, armature. The model is expressed in the robot's base frame, with gravity
rotated into it, so Pinocchio's frame placements are the task-space coordinates of the
paper (x, y, phi in ``<robot>_base``).

Friction is not part of the Pinocchio model: the viscous coefficients (cell.yaml
``arm.viscous_friction``) are returned beside it as the F(q, qdot) = B qdot of eq. 21.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .cell import Cell, joint_names


@dataclass
class ArmModel:
    """Everything a controller or planner needs about one arm's dynamics."""

    robot: str
    model: object  # pinocchio.Model (3 revolute joints about z, base frame)
    paddle_frame: int  # pinocchio frame id of the paddle centre
    viscous_friction: np.ndarray
    tau_nom: float
    joint_range: np.ndarray  # (3, 2)

    def data(self):
        return self.model.createData()


def _quat_to_rot(w, x, y, z) -> np.ndarray:
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _add_link(model, mj, robot: str, index: int, parent: int, prev_frame: int, bid: int, mass_scale: float):
    """Joint ``index`` (a z hinge) and its link body, with MuJoCo's placement and inertia
    (mass and inertia scaled by ``mass_scale``); returns (joint id, the link's frame id)."""
    import pinocchio as pin

    # Placement of this body in its parent (the base for joint 1: identity in base frame).
    placement = (
        pin.SE3.Identity()
        if parent == 0
        else pin.SE3(_quat_to_rot(*mj.body_quat[bid]), np.asarray(mj.body_pos[bid], float))
    )
    joint_id = model.addJoint(parent, pin.JointModelRZ(), placement, joint_names(robot)[index - 1])
    r_i = _quat_to_rot(*mj.body_iquat[bid])
    inertia_com = r_i @ np.diag(mj.body_inertia[bid]) @ r_i.T
    inertia = pin.Inertia(
        mass_scale * float(mj.body_mass[bid]), np.asarray(mj.body_ipos[bid], float), mass_scale * inertia_com
    )
    model.appendBodyToJoint(joint_id, inertia, pin.SE3.Identity())
    joint_frame = model.addJointFrame(joint_id, prev_frame)
    frame = model.addBodyFrame(f"{robot}_link_{index}", joint_id, pin.SE3.Identity(), joint_frame)
    return joint_id, frame


def build_arm_model(cell: Cell, robot: str, mass_scale: float = 1.0) -> ArmModel:
    """Pinocchio model of ``robot``'s arm. ``mass_scale`` scales every link's mass and
    inertia (model mismatch experiments, the Delta M of eq. 28)."""
    import mujoco
    import pinocchio as pin

    mj = cell.model
    names = joint_names(robot)
    model = pin.Model()
    model.name = f"{robot}_arm"
    base_id = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, f"{robot}_base")
    rot_base = _quat_to_rot(*mj.body_quat[base_id])
    model.gravity.linear = rot_base.T @ np.asarray(mj.opt.gravity)
    parent, prev_frame = 0, 0
    armature = []
    for name in names:
        jid = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, name)
        bid = mj.jnt_bodyid[jid]
        if not np.allclose(mj.jnt_pos[jid], 0.0) or not np.allclose(mj.jnt_axis[jid], [0, 0, 1]):
            raise ValueError(f"{name}: expected a z-axis hinge at its body origin")
        joint_id, prev_frame = _add_link(model, mj, robot, names.index(name) + 1, parent, prev_frame, bid, mass_scale)
        lo, hi = mj.jnt_range[jid]
        model.lowerPositionLimit[joint_id - 1] = lo
        model.upperPositionLimit[joint_id - 1] = hi
        armature.append(float(mj.dof_armature[mj.jnt_dofadr[jid]]))
        parent = joint_id
    model.armature = np.asarray(armature)
    sid = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_SITE, f"{robot}_paddle_centre")
    paddle = model.addFrame(
        pin.Frame(
            f"{robot}_paddle_centre",
            parent,
            prev_frame,
            pin.SE3(np.eye(3), np.asarray(mj.site_pos[sid], float)),
            pin.FrameType.OP_FRAME,
        )
    )
    model.effortLimit = np.full(3, cell.tau_nom)
    a = cell.params["arm"]
    return ArmModel(
        robot=robot,
        model=model,
        paddle_frame=paddle,
        viscous_friction=np.asarray(a["viscous_friction"], float),
        tau_nom=cell.tau_nom,
        joint_range=np.asarray(a["joint_range"], float),
    )

"""Helpers shared by the render tests: stamping a message from nanoseconds, and where a
table-frame point lands in the image of a MuJoCo camera (a pinhole, as MuJoCo renders it)."""

from __future__ import annotations

import math

import numpy as np


def stamp(msg_stamp, ns: int) -> None:
    """Set a builtin_interfaces/Time from integer nanoseconds."""
    msg_stamp.sec, msg_stamp.nanosec = divmod(int(ns), 1_000_000_000)


def pixel(cell, data, width: int, height: int, point, camera: str = "overhead") -> tuple[int, int]:
    """(column, row) of a table-frame point in a ``width`` x ``height`` image of ``camera``."""
    import mujoco

    cam = mujoco.mj_name2id(cell.model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    rot = data.cam_xmat[cam].reshape(3, 3)
    pc = rot.T @ (np.asarray(point, float) - data.cam_xpos[cam])
    f = 0.5 * height / math.tan(math.radians(cell.model.cam_fovy[cam]) / 2)
    return int(round(width / 2 + f * pc[0] / -pc[2] - 0.5)), int(round(height / 2 - f * pc[1] / -pc[2] - 0.5))

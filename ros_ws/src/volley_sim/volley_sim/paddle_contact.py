"""The wrench the pucks put on each paddle, from MuJoCo's contact forces (no ROS).

Per step, for every active contact between a puck's collision geom and ``<robot>_paddle``
(the explicit pairs of ``volley_description.mjcf``: geom1 the puck, geom2 the paddle),
``mujoco.mj_contactForce`` gives the force in the contact frame, whose first axis is the
normal from geom1 to geom2: the force on geom2, the paddle. It is rotated into the robot's
base frame (the planner's task space, where eq. 27's F_ext lives) and summed over the
contacts, with its moment about the paddle centre (the site ``<robot>_paddle_centre``) and
the contact point's offset along the paddle's long axis (link 3's x axis) from that centre.

After ``mj_step`` the contacts and constraint forces in ``data`` are those of the state at
the start of that step, the forces that acted during it: a wrench read then belongs to the
step's start time.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np


@dataclass(frozen=True)
class PaddleWrench:
    """The pucks' push on one paddle during one step, in the robot's base frame:
    ``force (2,)`` N, ``torque`` N m about the paddle centre (z), ``offset`` m: the force-
    weighted contact point along the paddle from its centre, ``contacts``: how many."""

    force: np.ndarray
    torque: float
    offset: float
    contacts: int


class PaddleContacts:
    """Reads :class:`PaddleWrench` es off a stepped ``MjData`` of the cell (``cell``: a
    ``volley_description.cell.Cell``; ``robots``: whose paddles)."""

    def __init__(self, cell, robots):
        model = cell.model
        self.model = model
        name = lambda kind, n: mujoco.mj_name2id(model, kind, n)  # noqa: E731
        self._paddle = {name(mujoco.mjtObj.mjOBJ_GEOM, f"{r}_paddle"): r for r in robots}
        self._site = {r: name(mujoco.mjtObj.mjOBJ_SITE, f"{r}_paddle_centre") for r in robots}
        self._pucks = {name(mujoco.mjtObj.mjOBJ_GEOM, f"{p}_collision") for p in cell.pucks}
        if -1 in self._paddle or -1 in self._site.values() or -1 in self._pucks:
            raise ValueError("the cell model lacks a paddle, paddle-centre site or puck collision geom")
        self._base = {r: cell.base_pose(r)[1] for r in robots}
        self._f6 = np.zeros(6)

    def wrenches(self, data) -> dict[str, PaddleWrench]:
        """The robots whose paddle touches a puck in ``data``, with their wrench."""
        acc: dict[str, list] = {}
        for i in range(data.ncon):
            c = data.contact[i]
            robot = self._paddle.get(int(c.geom2))
            if robot is None or int(c.geom1) not in self._pucks:
                continue
            mujoco.mj_contactForce(self.model, data, i, self._f6)
            f_world = c.frame.reshape(3, 3).T @ self._f6[:3]  # on geom2, the paddle
            acc.setdefault(robot, []).append((f_world, c.pos.copy()))
        return {r: self._wrench(data, r, parts) for r, parts in acc.items()}

    def _wrench(self, data, robot: str, parts) -> PaddleWrench:
        rot = self._base[robot]  # base -> table frame
        centre = data.site_xpos[self._site[robot]]
        axis = data.site_xmat[self._site[robot]].reshape(3, 3)[:, 0]  # link 3's x axis
        force, torque, weighted, weight = np.zeros(2), 0.0, 0.0, 0.0
        for f_world, pos in parts:
            f = rot.T @ f_world
            r = rot.T @ (pos - centre)
            force += f[:2]
            torque += r[0] * f[1] - r[1] * f[0]
            w = float(np.linalg.norm(f[:2]))
            weighted += w * float((pos - centre) @ axis)
            weight += w
        return PaddleWrench(force, torque, weighted / weight if weight > 0 else 0.0, len(parts))

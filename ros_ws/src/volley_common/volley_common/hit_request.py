"""The hit request: what the hit strategy asks a robot's deformation planner to do.

One small explicit type (:class:`HitRequest`) plus its ROS message form (DESIGN.md §5),
``trajectory_msgs/MultiDOFJointTrajectory`` with one point:

    header.stamp            sim time the request was made (t_request)
    header.frame_id         "<robot>_base"  (task space of the robot, Sec. V)
    joint_names             ["<robot>_paddle"]
    points[0].transforms[0] translation (x_h, y_h, 0), rotation = yaw φ_h about z
    points[0].velocities[0] linear (ẋ_h, ẏ_h, 0), angular.z = ω_h
    points[0].accelerations  empty (not prescribed: cubic deformation, n = 2)
    points[0].time_from_start  t_h - t_request

The message types are imported inside the conversion functions only, so the pure library
(and its unit tests) never needs a ROS installation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from volley_description.kinematics import wrap_angle

from .contract import ContractError

ROBOTS = ("left", "right")


class HitRequestError(ContractError):
    """A hit-request message that cannot be used; ``field`` names the offending field."""


@dataclass(frozen=True)
class HitRequest:
    """Hit state (x_h, ẋ_h) of ``robot``'s paddle in its base frame at absolute sim time
    ``t_hit``, requested at ``t_request`` (both in seconds). ``puck``: which puck it is for
    (not in the message: the topic says it -- /<robot>/hit_request for the first puck,
    /<robot>/<puck>/hit_request for the others)."""

    robot: str
    t_request: float
    t_hit: float
    x: np.ndarray  # (x, y, φ)
    xd: np.ndarray  # (ẋ, ẏ, ω)
    puck: str = "puck"

    def __post_init__(self):
        if self.robot not in ROBOTS:
            raise HitRequestError("robot", f"unknown robot {self.robot!r}")
        for name in ("x", "xd"):
            v = np.asarray(getattr(self, name), float).reshape(-1)
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise HitRequestError(name, f"needs 3 finite values, got {v.tolist()}")
            object.__setattr__(self, name, v)
        if not (math.isfinite(self.t_request) and math.isfinite(self.t_hit)):
            raise HitRequestError("time_from_start", "non-finite time")
        if self.t_hit <= self.t_request:
            raise HitRequestError(
                "time_from_start", f"hit time {self.t_hit:.4f} s not after the request {self.t_request:.4f} s"
            )

    @property
    def lead(self) -> float:
        """t_h - t_request (s)."""
        return self.t_hit - self.t_request


def _to_ns(t: float) -> tuple[int, int]:
    ns = int(round(t * 1e9))
    return divmod(ns, 1_000_000_000)


def to_msg(req: HitRequest):
    """``trajectory_msgs/MultiDOFJointTrajectory`` of ``req`` (layout in the module docstring)."""
    from geometry_msgs.msg import Transform, Twist
    from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

    msg = MultiDOFJointTrajectory()
    msg.header.stamp.sec, msg.header.stamp.nanosec = _to_ns(req.t_request)
    msg.header.frame_id = f"{req.robot}_base"
    msg.joint_names = [f"{req.robot}_paddle"]
    tf = Transform()
    tf.translation.x, tf.translation.y = float(req.x[0]), float(req.x[1])
    tf.rotation.z, tf.rotation.w = math.sin(req.x[2] / 2), math.cos(req.x[2] / 2)
    tw = Twist()
    tw.linear.x, tw.linear.y, tw.angular.z = (float(v) for v in req.xd)
    pt = MultiDOFJointTrajectoryPoint()
    pt.transforms, pt.velocities = [tf], [tw]
    lead_ns = int(round(req.t_hit * 1e9)) - int(round(req.t_request * 1e9))
    pt.time_from_start.sec, pt.time_from_start.nanosec = divmod(lead_ns, 1_000_000_000)
    msg.points = [pt]
    return msg


def from_msg(msg, robot: str, puck: str = "puck") -> HitRequest:
    """Validate a ``MultiDOFJointTrajectory`` and return the :class:`HitRequest` (for
    ``puck``: the topic it came on says which); raises :class:`HitRequestError` naming the
    field for anything malformed."""
    if msg.header.frame_id != f"{robot}_base":
        raise HitRequestError("header.frame_id", f"expected '{robot}_base', got {msg.header.frame_id!r}")
    if list(msg.joint_names) != [f"{robot}_paddle"]:
        raise HitRequestError("joint_names", f"expected ['{robot}_paddle'], got {list(msg.joint_names)}")
    if len(msg.points) != 1:
        raise HitRequestError("points", f"expected one point, got {len(msg.points)}")
    pt = msg.points[0]
    if len(pt.transforms) != 1 or len(pt.velocities) != 1:
        raise HitRequestError("points[0]", "needs one transform and one velocity")
    tf, tw = pt.transforms[0], pt.velocities[0]
    q = (tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w)
    if not all(math.isfinite(c) for c in q) or abs(math.hypot(*q) - 1.0) > 1e-3:
        raise HitRequestError("points[0].transforms[0].rotation", f"not a unit quaternion: {q}")
    if abs(q[0]) > 1e-6 or abs(q[1]) > 1e-6:
        raise HitRequestError("points[0].transforms[0].rotation", "not a rotation about z (planar task space)")
    phi = 2.0 * math.atan2(q[2], q[3])
    phi = wrap_angle(phi)
    t_req = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
    lead = pt.time_from_start.sec + pt.time_from_start.nanosec * 1e-9
    if lead <= 0.0:
        raise HitRequestError("points[0].time_from_start", f"must be positive, got {lead}")
    return HitRequest(
        robot,
        t_req,
        t_req + lead,
        np.array([tf.translation.x, tf.translation.y, phi]),
        np.array([tw.linear.x, tw.linear.y, tw.angular.z]),
        puck,
    )

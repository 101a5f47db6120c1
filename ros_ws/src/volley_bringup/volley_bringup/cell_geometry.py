"""What the cell looks like, in the `table` frame, for the visualisations (no rclpy here).

Shared by the ``cell_markers`` node (/cell/markers for Foxglove/RViz) and ``volley render``
(offscreen MuJoCo video of a bag), so both draw the same things from the same source:

- static geometry (table surface, boards, net, arm mounts) is read from the MuJoCo model
  that ``volley_description.load_cell()`` builds from cell.yaml (geom positions, sizes and
  colours of the world body), never typed in twice;
- the arms come from ``cell.kinematics()`` (``PlanarArm``, base frame) and
  ``cell.base_pose(robot)`` (base frame -> table frame);
- planned paddle paths are the forward kinematics of a JointTrajectory's positions, turned
  into the table frame.

The table frame is MuJoCo's world frame (the surface is the world x-y plane, see
volley_description.mjcf), so points here can be drawn straight into a MuJoCo scene.
There is no tf in this project: everything is expressed in `table` directly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from volley_description import ROBOTS, joint_names

FRAME = "table"
#: Arm colours, the same as the MJCF's capsules (left orange, right blue).
ROBOT_RGBA = {"left": (0.85, 0.35, 0.2, 1.0), "right": (0.2, 0.45, 0.85, 1.0)}


class GeometryInputError(ValueError):
    """A message that cannot be drawn; ``field`` names the offending field."""

    def __init__(self, field: str, problem: str):
        super().__init__(f"{field}: {problem}")
        self.field = field
        self.problem = problem


@dataclass(frozen=True)
class Box:
    """An axis-aligned (in its own yaw) box in the table frame."""

    name: str
    center: tuple[float, float, float]
    half_size: tuple[float, float, float]
    yaw: float
    rgba: tuple[float, float, float, float]


@dataclass(frozen=True)
class Disc:
    name: str
    center: tuple[float, float, float]
    radius: float
    half_height: float
    rgba: tuple[float, float, float, float]


class CellGeometry:
    """Geometry of one cell (a ``volley_description.Cell``)."""

    def __init__(self, cell):
        self.cell = cell
        self.kin = cell.kinematics()
        p = cell.params
        self.surface_z = float(p["table"]["surface_z"])
        self.link_lengths = np.asarray(self.kin.l, float)
        self.link_radius = tuple(float(r) for r in p["arm"]["link_radius"])
        self.paddle_half_size = tuple(float(v) for v in p["arm"]["paddle_half_size"])
        self.puck_radius = float(p["puck"]["radius"])
        self.puck_half_height = float(p["puck"]["half_height"])
        self.bases = {r: cell.base_pose(r) for r in ROBOTS}
        self.joint_names = {r: joint_names(r) for r in ROBOTS}

    # --- static -----------------------------------------------------------------------------
    def static_boxes(self) -> list[Box]:
        """Every box geom of MuJoCo's world body: the surface, the four boards, the net."""
        import mujoco

        m = self.cell.model
        out = []
        for g in range(m.ngeom):
            if m.geom_bodyid[g] != 0 or m.geom_type[g] != mujoco.mjtGeom.mjGEOM_BOX:
                continue
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom_{g}"
            out.append(
                Box(
                    name,
                    tuple(float(v) for v in m.geom_pos[g]),
                    tuple(float(v) for v in m.geom_size[g]),
                    0.0,
                    tuple(float(v) for v in m.geom_rgba[g]),
                )
            )
        return out

    def mounts(self) -> list[Disc]:
        """The arm mounts (cylinders at the base origins)."""
        import mujoco

        m = self.cell.model
        out = []
        for r in ROBOTS:
            g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{r}_mount")
            pos, _ = self.bases[r]
            out.append(
                Disc(
                    f"{r}_mount",
                    tuple(float(v) for v in pos),
                    float(m.geom_size[g][0]),
                    float(m.geom_size[g][1]),
                    tuple(float(v) for v in m.geom_rgba[g]),
                )
            )
        return out

    # --- frames -----------------------------------------------------------------------------
    def to_table(self, robot: str, xy) -> np.ndarray:
        """Points (N, 2) in ``<robot>_base`` -> (N, 3) in the table frame (paddle plane)."""
        pos, rot = self.bases[robot]
        xy = np.atleast_2d(np.asarray(xy, float))
        out = np.empty((len(xy), 3))
        out[:, :2] = pos[:2] + xy @ rot[:2, :2].T
        out[:, 2] = pos[2]
        return out

    def yaw_to_table(self, robot: str, phi: float) -> float:
        """A direction angle in the base frame -> the same direction's angle in the table frame."""
        _, rot = self.bases[robot]
        d = rot[:2, :2] @ (math.cos(phi), math.sin(phi))
        return math.atan2(d[1], d[0])

    # --- arms -------------------------------------------------------------------------------
    def joint_vector(self, robot: str, names, positions, field: str = "position") -> np.ndarray:
        """Joint angles in joint order 1..3 from a message's ``name`` / ``positions``.

        Raises GeometryInputError naming the field: unknown or missing joint names, sizes
        that do not match, NaN/inf."""
        expected = self.joint_names[robot]
        names = list(names)
        positions = list(positions)
        if sorted(names) != sorted(expected):
            raise GeometryInputError(
                "name" if field == "position" else "joint_names", f"expected {expected}, got {names}"
            )
        if len(positions) != len(names):
            raise GeometryInputError(field, f"{len(positions)} values for {len(names)} joints")
        q = np.array([positions[names.index(n)] for n in expected], float)
        if not np.all(np.isfinite(q)):
            raise GeometryInputError(field, "contains NaN or inf")
        return q

    def arm_points(self, robot: str, q) -> np.ndarray:
        """(4, 3) table-frame points: base, joint 2, joint 3, paddle centre (PlanarArm.forward)."""
        q = np.asarray(q, float)
        a = np.cumsum(q)
        l1, l2, _ = self.link_lengths
        j2 = l1 * np.array([math.cos(a[0]), math.sin(a[0])])
        j3 = j2 + l2 * np.array([math.cos(a[1]), math.sin(a[1])])
        paddle = self.kin.forward(q)[:2]
        return self.to_table(robot, [(0.0, 0.0), j2, j3, paddle])

    def paddle_box(self, robot: str, q) -> Box:
        """The flat paddle: centred on the paddle point, along link 3 (angle phi)."""
        x, y, phi = self.kin.forward(np.asarray(q, float))
        c = self.to_table(robot, [(x, y)])[0]
        return Box(
            f"{robot}_paddle",
            tuple(float(v) for v in c),
            self.paddle_half_size,
            self.yaw_to_table(robot, phi),
            (0.1, 0.1, 0.1, 1.0),
        )

    def paddle_path(self, robot: str, joint_positions) -> np.ndarray:
        """(N, 3) paddle centres in the table frame for joint positions (N, 3)."""
        qs = np.atleast_2d(np.asarray(joint_positions, float))
        if qs.size == 0:
            return np.zeros((0, 3))
        xy = np.array([self.kin.forward(q)[:2] for q in qs])
        return self.to_table(robot, xy)

    def trajectory_points(self, robot: str, joint_names_, points) -> tuple[np.ndarray, np.ndarray]:
        """(times_from_start (N,), paddle centres (N, 3)) of a JointTrajectory's points, each
        point's ``positions`` validated (GeometryInputError names ``points[i].positions``)."""
        names = list(joint_names_)
        if not points:
            raise GeometryInputError("points", "empty trajectory")
        qs, ts = [], []
        for i, pt in enumerate(points):
            qs.append(self.joint_vector(robot, names, pt.positions, field=f"points[{i}].positions"))
            d = pt.time_from_start
            ts.append(d.sec + d.nanosec * 1e-9)
        ts = np.array(ts)
        if np.any(np.diff(ts) < 0):
            raise GeometryInputError("points.time_from_start", "times go backwards")
        return ts, self.paddle_path(robot, np.array(qs))

    def puck(self, x: float, y: float) -> Disc:
        return Disc(
            "puck",
            (float(x), float(y), self.surface_z),
            self.puck_radius,
            self.puck_half_height,
            (0.05, 0.05, 0.05, 1.0),
        )


def decimate(points: np.ndarray, max_points: int) -> np.ndarray:
    """At most ``max_points`` rows of ``points``, evenly spaced, the first and last kept."""
    n = len(points)
    if n <= max_points or max_points < 2:
        return points
    idx = np.unique(np.round(np.linspace(0, n - 1, max_points)).astype(int))
    return points[idx]


@dataclass
class HeldPath:
    """A path to draw from ``start_ns`` (its message's stamp, sim time) until ``end_ns``
    (its last point's time, when known) plus a linger; replaced by the next message."""

    points: np.ndarray
    start_ns: int
    end_ns: int | None

    def visible(self, t_ns: int, linger_ns: int) -> bool:
        if t_ns < self.start_ns:
            return False
        return self.end_ns is None or t_ns <= self.end_ns + linger_ns


def path_end_ns(start_ns: int, pose_stamps_ns, horizon_ns: int) -> int:
    """When a predicted path stops being worth drawing: its last pose's stamp if the poses
    carry predicted times after the header stamp, else ``start_ns + horizon_ns``."""
    stamps = [s for s in pose_stamps_ns if s > 0]
    if stamps and max(stamps) > start_ns:
        return int(max(stamps))
    return int(start_ns + horizon_ns)

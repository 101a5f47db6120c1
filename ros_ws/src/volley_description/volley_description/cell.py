"""Load the volley cell: parameters from cell.yaml, the MuJoCo model built from them, and
the index bookkeeping everybody needs (which qpos/qvel/ctrl entries belong to which arm).

    cell = load_cell()                  # default cell of this package
    cell.model                          # mujoco.MjModel
    cell.rest_q("left")                 # joint angles of the rest pose (IK of rest_task)
    data = cell.make_data()             # MjData in the initial state (arms at rest)
    cell.puck_index("puck").qpos        # qpos addresses (x, y, yaw) of a puck

    two = load_cell(pucks=("puck", "puck2"))   # a cell with two pucks (juggling)
"""

from __future__ import annotations

import copy
import os
from dataclasses import dataclass, field
from typing import Any
from pathlib import Path

import numpy as np
import yaml

from .kinematics import PlanarArm
from .mjcf import DEFAULT_PUCKS, ROBOTS, base_position, base_quaternion, build_mjcf, puck_rest_positions, validate_pucks

PACKAGE = "volley_description"


def package_share() -> Path:
    """Share directory of volley_description: the installed one when the package is on the
    ament index (colcon install, ros2 run), else the source tree (plain pytest)."""
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory(PACKAGE))
    except Exception:  # not installed: running from the source tree
        return Path(__file__).resolve().parents[1]


def default_cell_path() -> Path:
    return package_share() / "config" / "cell.yaml"


def load_cell_params(path: str | os.PathLike | None = None) -> dict:
    with open(path or default_cell_path(), encoding="utf-8") as f:
        params = yaml.safe_load(f)
    if not isinstance(params, dict) or "arm" not in params or "table" not in params:
        raise ValueError(f"{path or default_cell_path()}: not a cell description (needs 'table' and 'arm')")
    return params


def joint_names(robot: str) -> list[str]:
    """``<robot>_joint_1..3`` (DESIGN.md §4)."""
    if robot not in ROBOTS:
        raise ValueError(f"unknown robot {robot!r}; expected one of {ROBOTS}")
    return [f"{robot}_joint_{j}" for j in (1, 2, 3)]


@dataclass
class ArmIndex:
    """Where one arm lives in MuJoCo's state and control vectors."""

    qpos: np.ndarray
    dof: np.ndarray
    ctrl: np.ndarray


@dataclass
class PuckIndex:
    """Where one puck lives in MuJoCo's state vectors: qpos and dof addresses of its
    ``<name>_x``, ``<name>_y``, ``<name>_yaw`` joints, and its rest position (x, y)."""

    qpos: np.ndarray
    dof: np.ndarray
    rest: tuple[float, float]


@dataclass
class Cell:
    params: dict
    model: Any  # mujoco.MjModel
    arms: dict[str, ArmIndex] = field(default_factory=dict)
    #: puck names in model order (default ``("puck",)``) and their state addresses
    pucks: tuple[str, ...] = DEFAULT_PUCKS
    puck_indices: dict[str, PuckIndex] = field(default_factory=dict)
    #: qpos/dof addresses of the first puck (``puck`` in the default cell)
    puck_qpos: np.ndarray | None = None
    puck_dof: np.ndarray | None = None

    def puck_index(self, name: str = "puck") -> PuckIndex:
        """qpos/dof addresses and rest position of the puck ``name``; ValueError for a puck
        the model does not have."""
        try:
            return self.puck_indices[name]
        except KeyError:
            raise ValueError(f"unknown puck {name!r}; this cell has {list(self.pucks)}") from None

    @property
    def tau_nom(self) -> float:
        return float(self.params["arm"]["tau_nom"])

    @property
    def gravity_in_plane(self) -> float:
        """g sin(alpha): the puck's acceleration down the slope."""
        t = self.params["table"]
        return float(t["gravity"] * np.sin(np.radians(t["tilt_deg"])))

    def kinematics(self) -> PlanarArm:
        a = self.params["arm"]
        return PlanarArm(np.asarray(a["link_lengths"], float), elbow_sign=int(a["elbow_sign"]))

    def rest_q(self, robot: str) -> np.ndarray:
        joint_names(robot)  # validates the name
        return self.kinematics().inverse(np.asarray(self.params["arm"]["rest_task"], float))

    def base_pose(self, robot: str) -> tuple[np.ndarray, np.ndarray]:
        """(position, rotation matrix) of ``<robot>_base`` in the table frame."""
        w, x, y, z = base_quaternion(robot)
        rot = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
            ]
        )
        return np.asarray(base_position(self.params, robot), float), rot

    def make_data(self):
        """MjData in the initial state: arms at rest, pucks at their rest positions, at rest."""
        import mujoco

        data = mujoco.MjData(self.model)
        self.reset_data(data)
        return data

    def reset_data(self, data) -> None:
        import mujoco

        mujoco.mj_resetData(self.model, data)
        for robot, idx in self.arms.items():
            data.qpos[idx.qpos] = self.rest_q(robot)
        for puck in self.puck_indices.values():
            data.qpos[puck.qpos[:2]] = puck.rest
        mujoco.mj_forward(self.model, data)


def load_cell(path: str | os.PathLike | None = None, overrides: dict | None = None, pucks=DEFAULT_PUCKS) -> Cell:
    """Build the cell from cell.yaml (``path`` or the package default). ``overrides`` is a
    nested dict merged over the YAML (e.g. ``{"contact": {"board_dampratio": 0.1}}``),
    used by the calibration tool and tests. ``pucks``: the puck names, one body each
    (volley_description.mjcf; the default is the single puck ``puck``); ValueError for an
    empty list, a repeated name or one not matching ``[a-z][a-z0-9_]*``."""
    import mujoco

    names = validate_pucks(pucks)
    params = load_cell_params(path)
    if overrides:
        params = _merged(params, overrides)
    model = mujoco.MjModel.from_xml_string(build_mjcf(params, names))
    cell = Cell(params=params, model=model, pucks=names)
    for robot in ROBOTS:
        jids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in joint_names(robot)]
        aids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{robot}_motor_{j}") for j in (1, 2, 3)]
        cell.arms[robot] = ArmIndex(
            qpos=np.array([model.jnt_qposadr[j] for j in jids]),
            dof=np.array([model.jnt_dofadr[j] for j in jids]),
            ctrl=np.array(aids),
        )
    rest = puck_rest_positions(params, names)
    for name in names:
        pj = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{name}_{j}") for j in ("x", "y", "yaw")]
        cell.puck_indices[name] = PuckIndex(
            qpos=np.array([model.jnt_qposadr[j] for j in pj]),
            dof=np.array([model.jnt_dofadr[j] for j in pj]),
            rest=rest[name],
        )
    first = cell.puck_indices[names[0]]
    cell.puck_qpos, cell.puck_dof = first.qpos, first.dof
    return cell


def _merged(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        out[k] = _merged(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out

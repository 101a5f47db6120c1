"""The volley cell: one description (config/cell.yaml) for MuJoCo and Pinocchio alike."""

from .cell import Cell, PuckIndex, joint_names, load_cell, load_cell_params
from .kinematics import PlanarArm
from .mjcf import DEFAULT_PUCKS, ROBOTS, build_mjcf, puck_rest_positions, validate_pucks

__all__ = [
    "Cell",
    "DEFAULT_PUCKS",
    "PlanarArm",
    "PuckIndex",
    "ROBOTS",
    "build_mjcf",
    "joint_names",
    "load_cell",
    "load_cell_params",
    "puck_rest_positions",
    "validate_pucks",
]

"""The volley cell: one description (config/cell.yaml) for MuJoCo and Pinocchio alike."""
from .cell import Cell, joint_names, load_cell, load_cell_params
from .kinematics import PlanarArm
from .mjcf import ROBOTS, build_mjcf

__all__ = ["Cell", "PlanarArm", "ROBOTS", "build_mjcf", "joint_names", "load_cell", "load_cell_params"]

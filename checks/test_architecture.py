"""The package rules of DESIGN.md §3, from package.xml and from the imports themselves:

- every import of another volley package is declared in the importer's package.xml;
- dependencies point up the layer list below, never down or sideways, so there is no cycle;
- the cell model (volley_description) imports no rclpy; outside volley_common and
  volley_bringup only the ``*_node.py`` adapters import rclpy or ROS message packages.
"""

from __future__ import annotations

import ast
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "ros_ws" / "src"
#: DESIGN.md §3, top to bottom: a package may depend only on packages above it
LAYERS = [
    "volley_description",
    "volley_common",
    "volley_sim",
    "volley_referee",
    "volley_perception",
    "volley_planner",
    "volley_control",
    "volley_bringup",
]
ROS_MODULES = (
    "rclpy",
    "rcl_interfaces",
    "rosgraph_msgs",
    "sensor_msgs",
    "nav_msgs",
    "geometry_msgs",
    "trajectory_msgs",
    "diagnostic_msgs",
    "std_msgs",
    "std_srvs",
    "visualization_msgs",
)
MAY_USE_ROS = ("volley_common", "volley_bringup")


def packages() -> list[str]:
    return sorted(p.name for p in SRC.iterdir() if (p / "package.xml").exists())


def declared(package: str) -> set[str]:
    """What the package's code may import (a test_depend is for its tests only)."""
    root = ET.parse(SRC / package / "package.xml").getroot()
    return {e.text.strip() for e in root if e.tag in ("depend", "exec_depend", "build_depend") and e.text}


def imported(path: Path) -> set[str]:
    """Top-level module names imported anywhere in the file (also inside functions)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


def modules(package: str) -> list[Path]:
    return sorted((SRC / package / package).rglob("*.py"))


def test_every_package_has_a_layer():
    assert packages() == sorted(LAYERS)


@pytest.mark.parametrize("package", LAYERS)
def test_imports_are_declared_and_point_up(package):
    allowed = set(LAYERS[: LAYERS.index(package)])
    deps = declared(package)
    for path in modules(package):
        for name in imported(path) & set(LAYERS) - {package}:
            assert name in allowed, f"{path.relative_to(SRC)} imports {name}, which is not above {package}"
            assert name in deps, f"{path.relative_to(SRC)} imports {name}, not declared in {package}/package.xml"
    assert deps & set(LAYERS) <= allowed, f"{package}/package.xml depends on a package below it"


@pytest.mark.parametrize("package", [p for p in LAYERS if p not in MAY_USE_ROS])
def test_only_node_adapters_import_ros(package):
    for path in modules(package):
        ros = imported(path) & set(ROS_MODULES)
        if package == "volley_description" or not path.name.endswith("_node.py"):
            assert not ros, f"{path.relative_to(SRC)} imports {sorted(ros)}: only *_node.py adapters may"


#: volley_planner's subpackages, top to bottom: one may import only those above it
PLANNER_LAYERS = ["bounds", "deformation", "database", "algorithm1", "online", "strategy"]


def planner_imports(path: Path) -> set[str]:
    """The volley_planner subpackages ``path`` imports."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        mods = [a.name for a in node.names] if isinstance(node, ast.Import) else []
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            mods = [node.module]
        names.update(m.split(".")[1] for m in mods if m.startswith("volley_planner.") and m.count(".") >= 1)
    return names


@pytest.mark.parametrize("sub", PLANNER_LAYERS)
def test_planner_subpackages_point_up(sub):
    allowed = set(PLANNER_LAYERS[: PLANNER_LAYERS.index(sub) + 1])
    for path in sorted((SRC / "volley_planner" / "volley_planner" / sub).rglob("*.py")):
        wrong = planner_imports(path) - allowed
        assert not wrong, f"{path.relative_to(SRC)} imports volley_planner.{sorted(wrong)}, not above {sub}"

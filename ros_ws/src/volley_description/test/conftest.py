"""Make the package importable from the source tree, so the tests run without a colcon
build, and pin the tests to this tree's config/cell.yaml (not an installed share, which
may be stale when a ROS workspace happens to be sourced)."""

import sys
from pathlib import Path

import pytest

PACKAGE_ROOT = Path(__file__).resolve().parents[1]
if str(PACKAGE_ROOT) not in sys.path:
    sys.path.insert(0, str(PACKAGE_ROOT))

CELL_YAML = PACKAGE_ROOT / "config" / "cell.yaml"
CELL_XML = PACKAGE_ROOT / "mjcf" / "cell.xml"


@pytest.fixture(scope="session")
def cell_path() -> Path:
    return CELL_YAML


@pytest.fixture(scope="session")
def cell():
    from volley_description.cell import load_cell

    return load_cell(CELL_YAML)

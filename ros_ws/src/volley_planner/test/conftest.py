"""Make the sources importable without a colcon build (plain pytest on the library)."""

import sys
from pathlib import Path

SRC = Path(__file__).resolve().parents[2]
for pkg in ("volley_description", "volley_planner", "volley_sim", "volley_control"):
    p = str(SRC / pkg)
    if p not in sys.path:
        sys.path.insert(0, p)

# Property tests explore the same examples on every run: CI on a fresh clone (no
# .hypothesis database) must not pass or fail by chance.
from hypothesis import settings  # noqa: E402

settings.register_profile("volley", derandomize=True, deadline=None)
settings.load_profile("volley")

import pytest  # noqa: E402


@pytest.fixture(scope="module")
def cell():
    """The default cell (volley_description), as MuJoCo and Pinocchio load it."""
    from volley_description import load_cell

    return load_cell()


@pytest.fixture(scope="module")
def arm(cell):
    """The left arm's Pinocchio model built from that cell (the independent reference)."""
    from volley_description.arm_model import build_arm_model

    return build_arm_model(cell, "left")

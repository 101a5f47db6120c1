"""docs/parameters.md is what the nodes declare: `volley docs --check` builds every node of the
juggle cell with the cell's own arguments and compares their parameters with the file."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.timeout(120)
DOCS = Path(__file__).resolve().parents[1] / "docs" / "parameters.md"


def test_the_parameter_reference_is_current(ros_graph):
    ros_graph.group.start_process(
        "docs", [sys.executable, "-m", "volley_bringup.cli", "docs", "--check", "--out", str(DOCS)]
    )
    ros_graph.wait_until(lambda: ros_graph.group.poll()["docs"] is not None, timeout=90, what="volley docs --check")
    out = "\n".join(ros_graph.group.output("docs"))
    assert ros_graph.group.poll()["docs"] == 0, f"docs/parameters.md is out of date (run `volley docs`):\n{out[-2000:]}"
    assert f"{DOCS}: current" in out

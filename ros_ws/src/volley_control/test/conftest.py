"""Make the sources importable without a colcon build (plain pytest on the library)."""

import sys
from pathlib import Path

SRC = Path(__file__).resolve().parents[2]
for pkg in ("volley_description", "volley_control"):
    p = str(SRC / pkg)
    if p not in sys.path:
        sys.path.insert(0, p)

"""Make the sources importable without a colcon build (plain pytest on the library): this
package, the cell model, volley_common (the parameter specs) and volley_sim (the MuJoCo
cell the referee's tests run on)."""

import sys
from pathlib import Path

SRC = Path(__file__).resolve().parents[2]
for pkg in ("volley_description", "volley_common", "volley_sim", "volley_referee"):
    p = str(SRC / pkg)
    if p not in sys.path:
        sys.path.insert(0, p)

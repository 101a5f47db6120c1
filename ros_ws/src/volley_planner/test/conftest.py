"""Make the sources importable without a colcon build (plain pytest on the library)."""
import sys
from pathlib import Path

SRC = Path(__file__).resolve().parents[2]
for pkg in ("volley_description", "volley_planner", "volley_sim"):
    p = str(SRC / pkg)
    if p not in sys.path:
        sys.path.insert(0, p)

# Property tests explore the same examples on every run: CI on a fresh clone (no
# .hypothesis database) must not pass or fail by chance.
from hypothesis import settings  # noqa: E402

settings.register_profile("volley", derandomize=True, deadline=None)
settings.load_profile("volley")

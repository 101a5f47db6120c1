"""Loaded by pytest before any test module: settings that must precede the first import of
MuJoCo in the test process (it reads MUJOCO_GL once, at import). `volley render` and its
tests need an offscreen OpenGL context; EGL with Mesa's software renderer works headless
(volley_bringup/render.py)."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])


def pytest_collection_modifyitems(config, items):
    """Marks each test ``unit`` (a package's test/ folder: no ROS graph) or ``integration``
    (tests/: several processes), and runs the ``slow`` ones first, so that under
    ``pytest -n`` the long scenario runs start early instead of being the tail."""
    import pytest

    for item in items:
        where = "integration" if item.path.parent.name == "tests" else "unit"
        item.add_marker(getattr(pytest.mark, where))
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)

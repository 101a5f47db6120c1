"""Loaded by pytest before any test module: settings that must precede the first import of
MuJoCo in the test process (it reads MUJOCO_GL once, at import). `volley render` and its
tests need an offscreen OpenGL context; EGL with Mesa's software renderer works headless
(volley_bringup/render.py)."""
import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

"""Test configuration: headless rendering before any test module imports mujoco."""

import os

# MuJoCo reads MUJOCO_GL once, at import; a test module that imports mujoco
# before mjtrunk would otherwise get the windowed (GLFW) backend.
os.environ.setdefault("MUJOCO_GL", "egl")

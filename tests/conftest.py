import os

# Offscreen MuJoCo on Mesa's EGL (no GPU needed); must be set before mujoco is imported anywhere.
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

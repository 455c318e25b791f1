"""Safe-Night Studio: the web studio that integrates simulation, recording, policy and safety."""

import os

# Headless first: MuJoCo renders offscreen through EGL (Mesa on a CPU) unless told otherwise.
# Set before anything imports mujoco, whose GL backend is chosen at import time.
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

__version__ = "0.1.0"

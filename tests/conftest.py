"""Test-wide settings: MuJoCo renders offscreen through EGL (Mesa on the CPU)."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

from hypothesis import settings  # noqa: E402

# Property tests draw the same examples on every run (CI is reproducible); a counterexample
# found while developing is kept as an explicit regression test.
settings.register_profile("default", derandomize=True, print_blob=True)
settings.load_profile("default")

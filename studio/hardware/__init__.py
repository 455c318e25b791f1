"""Backends for the real bench (issue 29, in part): the cameras.

`tc001` reads a Topdon TC001 LWIR camera through OpenCV's V4L2 capture, `realsense` an Intel
RealSense RGB-D camera through pyrealsense2, and `rig` hands their frames to the recorder on the
same topics the simulator's sensors use. Not yet: the Franka arms (pylibfranka), a bench file and
the seams that let `TeleopSession` and the rollout run on them (docs/hardware.md).
"""

from studio.errors import StudioError


class HardwareError(StudioError):
    """A device is missing, unreadable or not what was asked for (one line, what is accepted)."""

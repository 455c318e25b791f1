"""Backends for the real bench (issue 29, in part).

`tc001` reads a Topdon TC001 LWIR camera through OpenCV's V4L2 capture, `realsense` an Intel
RealSense RGB-D camera through pyrealsense2, and `rig` hands their frames to the recorder on the
same topics the simulator's sensors use; `bench` reads the bench file that says which backend
fills each seam; `franka` and `franka_leader` hold the Franka slave's 1 kHz loop, the master's
500 Hz reader and the hand; `safety` builds the safety filter on the bench file's `[workcell]`.
`franka_leader.FrankaLeader` fills the session's master seam (studio.teleop.leader) and
`franka_slave.FrankaSlave` its slave seam (studio.teleop.slave). Not yet: the bench in `collect`
and in the policy rollout (docs/hardware.md).
"""

from studio.errors import StudioError


class HardwareError(StudioError):
    """A device is missing, unreadable or not what was asked for (one line, what is accepted)."""

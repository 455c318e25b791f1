"""Real cameras' frames into the recorder, on the simulator's topics.

`/camera/rgb`, `/camera/depth` (Turbo) and `/depth/meters` from a RealSense frame;
`/camera/thermal` (Iron) and `/thermal/temperature` from a TC001 frame; their intrinsics on
`/camera/*/calibration`. Device timestamps are on the host clock; the recorder's times are
relative to the episode's `time_origin_ns` (the host clock when it began), so a frame from
before the episode began is dropped rather than written at a negative time.
"""

from __future__ import annotations

from recorder import Recorder, topics
from studio.hardware import tc001
from studio.hardware.realsense import RealSenseCamera, RgbdFrame
from studio.sim.sensors import turbo


def record_calibrations(
    recorder: Recorder, t_ns: int, rgbd: RealSenseCamera | None, thermal: bool
) -> None:
    """The cameras' intrinsics at episode time t_ns (the RealSense's from the device)."""
    if rgbd is not None:
        recorder.add_calibration(t_ns, topics.FRAME_RGBD, rgbd.K, rgbd.width, rgbd.height)
    if thermal:
        K = tc001.nominal_K()
        recorder.add_calibration(t_ns, topics.FRAME_THERMAL, K, tc001.WIDTH, tc001.HEIGHT)


def record_rgbd(recorder: Recorder, frame: RgbdFrame, origin_ns: int) -> bool:
    """One RealSense frame at its own time (False: before the episode, or the queue refused)."""
    t = frame.t_ns - origin_ns
    if t < 0:
        return False
    return recorder.add_camera_frames(
        t, rgb=frame.rgb, depth=turbo(frame.depth_m), depth_m=frame.depth_m
    )


def record_thermal(recorder: Recorder, frame: tc001.ThermalFrame, origin_ns: int) -> bool:
    """One TC001 frame at its own time (False: before the episode, or the queue refused)."""
    t = frame.t_ns - origin_ns
    if t < 0:
        return False
    temperature = frame.temperature_c
    return recorder.add_camera_frames(t, thermal=tc001.iron(temperature), temperature_c=temperature)

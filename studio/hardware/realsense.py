"""Intel RealSense RGB-D camera through pyrealsense2: colour, and depth aligned to colour.

The depth and colour sensors of one device stream into librealsense's `syncer`, which pairs
their frames; `rs.align` maps each depth frame onto the colour camera's pixels (the SDK's own
reprojection, with the device's intrinsics and depth-to-colour extrinsics), so `depth_m[v, u]`
is the range along the colour pixel (u, v). Timestamps are the device's, in the host clock when
the sensor supports global time (librealsense maps the hardware clock onto the host's), which
is what the recorder needs to put camera frames beside the arm's 1 kHz state. The colour
stream's intrinsics become `/camera/rgbd_camera/calibration`.

Works on any `pyrealsense2.device`: a connected camera (by serial, or the first one) or a
`pyrealsense2.software_device` fed frames in code, which is how the tests drive the real SDK
without a camera.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from studio.hardware import HardwareError

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class RgbdFrame:
    t_ns: int  # the colour frame's timestamp [ns] (host clock with global time)
    rgb: np.ndarray  # (H, W, 3) uint8
    depth_m: np.ndarray  # (H, W) float32 [m], aligned to colour; 0 = no reading
    frame_number: int
    host_clock: bool  # False: the device's own clock (no global time), not comparable


def _rs() -> Any:
    try:
        import pyrealsense2 as rs
    except ImportError as e:  # an optional dependency of the real bench
        raise HardwareError(
            f"pyrealsense2 is not installed ({e}); `pip install pyrealsense2`"
        ) from None
    return rs


def _sensor(device: Any, stream: Any) -> Any:
    """The device's sensor that streams `stream` (depth: the stereo module, colour: the RGB
    camera; a software device's sensors carry no such role, only their streams)."""
    for sensor in device.query_sensors():
        if any(p.stream_type() == stream for p in sensor.get_stream_profiles()):
            return sensor
    raise HardwareError(f"the RealSense device has no sensor streaming {stream}")


def _profile(sensor: Any, stream: Any, fmt: Any, width: int, height: int, fps: int) -> Any:
    rs = _rs()
    found = []
    for p in sensor.get_stream_profiles():
        if p.stream_type() != stream:
            continue
        v = p.as_video_stream_profile()
        found.append(f"{v.width()}x{v.height()}@{v.fps()} {v.format()}")
        if (v.width(), v.height(), v.fps(), v.format()) == (width, height, fps, fmt):
            return p
    raise HardwareError(
        f"the RealSense {sensor.get_info(rs.camera_info.name)!r} has no {stream} stream "
        f"{width}x{height}@{fps} {fmt}; it has: {', '.join(found) or 'none'}"
    )


class RealSenseCamera:
    """Colour + aligned depth from one RealSense device (`start`, `read`, `stop`)."""

    def __init__(
        self,
        device: Any = None,
        *,
        serial: str | None = None,
        width: int = 640,
        height: int = 480,
        fps: int = 30,
        timeout_s: float = 1.0,
    ) -> None:
        rs = _rs()
        if device is None:
            devices = list(rs.context().query_devices())
            serials = [d.get_info(rs.camera_info.serial_number) for d in devices]
            pick = [d for d, s in zip(devices, serials, strict=True) if serial in (None, s)]
            if not pick:
                want = f"serial {serial!r}" if serial else "any camera"
                raise HardwareError(
                    f"no RealSense camera found ({want}); connected: {serials or 'none'}"
                )
            device = pick[0]
        self.device = device
        self.timeout_s = timeout_s
        self._depth = _sensor(device, rs.stream.depth)
        self._color = _sensor(device, rs.stream.color)
        self._depth_profile = _profile(
            self._depth, rs.stream.depth, rs.format.z16, width, height, fps
        )
        self._color_profile = _profile(
            self._color, rs.stream.color, rs.format.rgb8, width, height, fps
        )
        for sensor in (self._depth, self._color):
            if sensor.supports(rs.option.global_time_enabled):
                sensor.set_option(rs.option.global_time_enabled, 1.0)
        self._align = rs.align(rs.stream.color)
        self._sync: Any = None
        intr = self._color_profile.as_video_stream_profile().get_intrinsics()
        self.width, self.height = intr.width, intr.height
        self.K = np.array([[intr.fx, 0.0, intr.ppx], [0.0, intr.fy, intr.ppy], [0.0, 0.0, 1.0]])

    def start(self) -> RealSenseCamera:
        rs = _rs()
        self._sync = rs.syncer()
        self._depth.open(self._depth_profile)
        self._color.open(self._color_profile)
        self._depth.start(self._sync)
        self._color.start(self._sync)
        return self

    def read(self) -> RgbdFrame:
        """The next frame pair (colour and depth of one instant), within `timeout_s`."""
        rs = _rs()
        if self._sync is None:
            raise HardwareError("the RealSense camera is not started: call start() first")
        deadline = time.monotonic() + self.timeout_s
        while (left := deadline - time.monotonic()) > 0:
            ok, fs = self._sync.try_wait_for_frames(max(1, int(left * 1000)))
            if not ok or fs.size() < 2:
                continue  # one stream alone (the syncer's first frames): wait for a pair
            aligned = self._align.process(fs)
            depth, color = aligned.get_depth_frame(), aligned.get_color_frame()
            if not depth or not color:
                continue
            domain = color.get_frame_timestamp_domain()
            host = domain in (rs.timestamp_domain.global_time, rs.timestamp_domain.system_time)
            rgb = np.array(np.asanyarray(color.get_data()), dtype=np.uint8)
            z = np.asanyarray(depth.get_data()).astype(np.float32)
            return RgbdFrame(
                t_ns=int(round(color.get_timestamp() * 1e6)),
                rgb=rgb,
                depth_m=z * np.float32(depth.get_units()),
                frame_number=int(color.get_frame_number()),
                host_clock=host,
            )
        raise HardwareError(f"no colour + depth pair from the RealSense in {self.timeout_s} s")

    def stop(self) -> None:
        if self._sync is None:
            return
        for sensor in (self._depth, self._color):
            sensor.stop()
            sensor.close()
        self._sync = None

    def __enter__(self) -> RealSenseCamera:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

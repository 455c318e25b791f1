"""Synthetic devices: a bench without the hardware, through the same code paths.

`SyntheticRealSense` is a `pyrealsense2.software_device` (depth z16 and colour rgb8 sensors on
one pinhole) fed a moving test scene from a thread at the camera rate, stamped on the host
clock: `RealSenseCamera` reads it through the real SDK (syncer, alignment, timestamps) exactly
as it reads a camera. `SyntheticTC001` builds each frame in the TC001's raw byte layout from a
known temperature field and decodes it with `tc001.decode`, as a camera's frame would be.
A bench file names them `realsense-synthetic` and `tc001-synthetic` (`bench.py`).
"""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np

from studio.hardware import tc001

AMBIENT_C, HOT_C = 22.0, 60.0


def rgbd_pattern(i: int, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Frame i of the synthetic RGB-D scene: (depth [mm] (H, W) uint16, colour (H, W, 3) uint8):
    a plane sloping from 0.6 m away, and a colour gradient with a bar moving across it."""
    v, u = np.mgrid[0:height, 0:width]
    depth_mm = (600 + 600 * u // max(width - 1, 1) + 3 * v + i % 7).astype(np.uint16)
    rgb = np.stack(
        [u * 255 // max(width - 1, 1), v * 255 // max(height - 1, 1), np.full_like(u, 40)],
        axis=-1,
    ).astype(np.uint8)
    bar = (u - 2 * i) % width < max(width // 16, 1)
    rgb[bar] = (255, 255, 255)
    return depth_mm, rgb


def thermal_pattern(i: int) -> np.ndarray:
    """Frame i of the synthetic LWIR scene [degC] (192, 256): ambient, and a hot disc moving."""
    v, u = np.mgrid[0 : tc001.HEIGHT, 0 : tc001.WIDTH]
    cx = 64 + (2 * i) % 128
    field = np.full((tc001.HEIGHT, tc001.WIDTH), AMBIENT_C)
    field[(u - cx) ** 2 + (v - 96) ** 2 < 30**2] = HOT_C
    return field


class SyntheticRealSense:
    """A software RealSense streaming `rgbd_pattern` at `fps` once `start()`ed."""

    def __init__(self, width: int = 640, height: int = 480, fps: int = 30) -> None:
        import pyrealsense2 as rs

        self._rs = rs
        self.width, self.height, self.fps = width, height, fps
        self.device = rs.software_device()
        self._depth = self.device.add_sensor("Depth")
        self._color = self.device.add_sensor("Color")
        intr = rs.intrinsics()
        intr.width, intr.height = width, height
        intr.ppx, intr.ppy = (width - 1) / 2.0, (height - 1) / 2.0
        intr.fx = intr.fy = 0.9 * width  # ~58 deg horizontal, a D435's colour camera
        intr.model, intr.coeffs = rs.distortion.none, [0.0] * 5
        self.intrinsics = intr
        self._depth_profile = self._depth.add_video_stream(
            self._stream(rs.stream.depth, 0, 2, rs.format.z16)
        )
        self._color_profile = self._color.add_video_stream(
            self._stream(rs.stream.color, 1, 3, rs.format.rgb8)
        )
        self._depth.add_read_only_option(rs.option.depth_units, 0.001)
        self.device.create_matcher(rs.matchers.default)
        e = rs.extrinsics()
        e.rotation, e.translation = [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0], [0.0, 0.0, 0.0]
        self._depth_profile.register_extrinsics_to(self._color_profile, e)
        self._keep: list[np.ndarray] = []  # the SDK reads the pixels after on_video_frame
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _stream(self, kind: Any, uid: int, bpp: int, fmt: Any) -> Any:
        v = self._rs.video_stream()
        v.type, v.index, v.uid, v.fmt = kind, 0, uid, fmt
        v.width, v.height, v.fps, v.bpp = self.width, self.height, self.fps, bpp
        v.intrinsics = self.intrinsics
        return v

    def push(self, i: int, t_ms: float, depth_mm: np.ndarray, rgb: np.ndarray) -> None:
        """Frame number i of both streams at host time t_ms [ms]."""
        rs = self._rs
        for sensor, profile, pixels, bpp in (
            (self._depth, self._depth_profile, depth_mm.astype(np.uint16), 2),
            (self._color, self._color_profile, rgb.astype(np.uint8), 3),
        ):
            f = rs.software_video_frame()
            self._keep.append(np.ascontiguousarray(pixels))
            del self._keep[:-16]  # the syncer holds a few frames at most
            f.pixels, f.bpp, f.stride = self._keep[-1], bpp, bpp * self.width
            f.timestamp, f.domain, f.frame_number = t_ms, rs.timestamp_domain.system_time, i
            f.profile = profile.as_video_stream_profile()
            if bpp == 2:
                f.depth_units = 0.001
            sensor.on_video_frame(f)

    def start(self) -> SyntheticRealSense:
        def feed() -> None:
            i, period = 0, 1.0 / self.fps
            while not self._stop.is_set():
                t0 = time.monotonic()
                self.push(i, time.time() * 1000.0, *rgbd_pattern(i, self.width, self.height))
                i += 1
                self._stop.wait(max(0.0, period - (time.monotonic() - t0)))

        self._thread = threading.Thread(target=feed, daemon=True, name="synthetic-realsense")
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)


class SyntheticTC001:
    """`TC001Camera`'s interface over `thermal_pattern`, through the raw byte layout, at `fps`."""

    def __init__(self, fps: float = 25.0) -> None:
        self.period_s = 1.0 / fps
        self._i = 0
        self._next = time.monotonic()

    def read(self) -> tc001.ThermalFrame:
        time.sleep(max(0.0, self._next - time.monotonic()))
        self._next = max(self._next + self.period_s, time.monotonic())
        temperature, picture = tc001.decode(tc001.encode(thermal_pattern(self._i)))
        self._i += 1
        return tc001.ThermalFrame(time.time_ns(), temperature, picture)

    def close(self) -> None:
        pass

"""The camera seam: real (or synthetic) cameras where the simulator's `SensorRig` stood.

`HardwareCameraRig` has the surface the studio's sensor thread uses (`render(data, k)` ->
`Frames`, `cameras()`, `close()`), so the live panes, the recorder and the calibrations take
their views from the bench file's cameras; a view the bench leaves to the simulator is rendered
as before. Each device is read on its own thread, which keeps its newest frame: `render` never
waits on a camera once the first frame has come (the sensor thread's 30 Hz is not the cameras'
rate). Views are cut to the policy's square (a centred crop, then resized to `image_size`), and
their intrinsics follow the crop and scale, as the simulator's thermal view does.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any

import cv2
import numpy as np

from studio.hardware import HardwareError, tc001
from studio.hardware.bench import BenchConfig
from studio.hardware.realsense import RealSenseCamera
from studio.hardware.synthetic import SyntheticRealSense, SyntheticTC001
from studio.sim.scene import RGBD_CAMERA, THERMAL_CAMERA, World
from studio.sim.sensors import CameraModel, Frames, SensorRig, turbo

logger = logging.getLogger(__name__)
FIRST_FRAME_TIMEOUT_S = 5.0


def square_crop(width: int, height: int) -> tuple[int, int, int]:
    """(x0, y0, side) of the centred square of a width x height frame."""
    side = min(width, height)
    return (width - side) // 2, (height - side) // 2, side


def square_view(img: np.ndarray, size: int, interpolation: int) -> np.ndarray:
    h, w = img.shape[:2]
    x0, y0, side = square_crop(w, h)
    return cv2.resize(
        img[y0 : y0 + side, x0 : x0 + side], (size, size), interpolation=interpolation
    )


def square_K(K: np.ndarray, width: int, height: int, size: int) -> np.ndarray:
    """The intrinsics of `square_view` (pixel centres kept: the scale maps pixel edges)."""
    x0, y0, side = square_crop(width, height)
    s = size / side
    return np.array(
        [
            [K[0, 0] * s, 0.0, (K[0, 2] - x0 + 0.5) * s - 0.5],
            [0.0, K[1, 1] * s, (K[1, 2] - y0 + 0.5) * s - 0.5],
            [0.0, 0.0, 1.0],
        ]
    )


class _Latest:
    """A reader thread keeping a device's newest frame."""

    def __init__(self, name: str, read: Callable[[], Any]) -> None:
        self._read, self._frame, self.error = read, None, ""
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self.frames = 0
        self._thread = threading.Thread(target=self._run, daemon=True, name=name)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                frame = self._read()
            except Exception as e:  # a camera unplugged mid-session: say so, keep the last frame
                if not self._stop.is_set():
                    self.error = str(e).splitlines()[0] if str(e) else type(e).__name__
                    logger.error("%s: %s", self._thread.name, self.error)
                    time.sleep(0.5)
                continue
            with self._cond:
                self._frame, self.frames = frame, self.frames + 1
                self._cond.notify_all()

    def latest(self, timeout_s: float) -> Any:
        with self._cond:
            if self._frame is None:
                self._cond.wait_for(lambda: self._frame is not None, timeout_s)
            if self._frame is None:
                raise HardwareError(
                    f"no frame from {self._thread.name} in {timeout_s:g} s"
                    + (f": {self.error}" if self.error else "")
                )
            return self._frame

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)


class HardwareCameraRig:
    """The bench's cameras as a `SensorRig` (one per sensor thread, like it)."""

    def __init__(self, world: World, bench: BenchConfig) -> None:
        self.world, self.bench = world, bench
        self._sim = SensorRig(world)  # the simulator's views and camera poses, where kept
        self.size = self._sim.config.image_size
        self._synthetic: SyntheticRealSense | None = None
        self._rgbd: RealSenseCamera | None = None
        self._thermal: Any = None
        self._readers: list[_Latest] = []
        self._rgbd_reader: _Latest | None = None
        self._thermal_reader: _Latest | None = None
        try:
            self._open()
        except Exception:
            self.close()
            raise

    def _open(self) -> None:
        r, t = self.bench.rgbd, self.bench.thermal
        if r.backend != "sim":
            device = None
            if r.backend == "realsense-synthetic":
                self._synthetic = SyntheticRealSense(r.width, r.height, r.fps)
                device = self._synthetic.device
            self._rgbd = RealSenseCamera(
                device, serial=r.serial, width=r.width, height=r.height, fps=r.fps
            ).start()
            if self._synthetic is not None:
                self._synthetic.start()
            self._rgbd_reader = _Latest("realsense", self._rgbd.read)
            self._readers.append(self._rgbd_reader)
        if t.backend != "sim":
            self._thermal = (
                SyntheticTC001(t.fps)
                if t.backend == "tc001-synthetic"
                else tc001.TC001Camera(t.device)
            )
            self._thermal_reader = _Latest("tc001", self._thermal.read)
            self._readers.append(self._thermal_reader)

    def make_current(self) -> None:
        self._sim.make_current()

    def cameras(self) -> dict[str, CameraModel]:
        views = self._sim.cameras()
        size = self.size
        if self._rgbd is not None:
            T = self.bench.rgbd.T_world_camera
            T = self._sim.camera_pose(RGBD_CAMERA.name) if T is None else T
            K = square_K(self._rgbd.K, self._rgbd.width, self._rgbd.height, size)
            views["rgb"] = views["depth"] = CameraModel(K, size, size, T)
        if self._thermal is not None:
            T = self.bench.thermal.T_world_camera
            T = self._sim.camera_pose(THERMAL_CAMERA.name) if T is None else T
            K = square_K(tc001.nominal_K(), tc001.WIDTH, tc001.HEIGHT, size)
            views["thermal"] = CameraModel(K, size, size, T)
        return views

    def render(self, data: Any, frame_index: int = 0) -> Frames:
        """The newest frame of each bench camera (and the simulator's views where kept)."""
        sim = (
            self._sim.render(data, frame_index)
            if self.bench.rgbd.backend == "sim" or (self.bench.thermal.backend == "sim")
            else None
        )
        size = self.size
        if self._rgbd_reader is not None:
            f = self._rgbd_reader.latest(FIRST_FRAME_TIMEOUT_S)
            rgb = square_view(f.rgb, size, cv2.INTER_AREA)
            depth_m = square_view(f.depth_m, size, cv2.INTER_NEAREST)  # no mixing of 0 and range
            depth_rgb = turbo(depth_m)
        else:
            assert sim is not None
            rgb, depth_m, depth_rgb = sim.rgb, sim.depth_m, sim.depth_rgb
        if self._thermal_reader is not None:
            th = self._thermal_reader.latest(FIRST_FRAME_TIMEOUT_S)
            thermal_c = square_view(th.temperature_c, size, cv2.INTER_LINEAR)
            thermal_rgb = tc001.iron(thermal_c)
        else:
            assert sim is not None
            thermal_c, thermal_rgb = sim.thermal_c, sim.thermal_rgb
        return Frames(rgb, depth_rgb, thermal_rgb, depth_m.astype(np.float32), thermal_c)

    def close(self) -> None:
        for reader in self._readers:
            reader.stop()
        if self._synthetic is not None:
            self._synthetic.stop()
        if self._rgbd is not None:
            self._rgbd.stop()
        if self._thermal is not None:
            self._thermal.close()
        self._sim.close()


def rig_factory(bench: BenchConfig | None) -> Callable[[World], Any]:
    """What the sensor thread builds per world: the simulator's rig, or the bench's."""
    if bench is None or (bench.rgbd.backend == "sim" and bench.thermal.backend == "sim"):
        return SensorRig
    return lambda world: HardwareCameraRig(world, bench)

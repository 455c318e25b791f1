"""Topdon TC001 LWIR camera: its raw frame decoded into degrees Celsius and an Iron image.

With OpenCV's RGB conversion off, the camera's UVC stream gives one 256 x 384 YUYV frame (two
bytes per pixel, OpenCV's array (384, 256, 2) uint8): the top 192 rows are the camera's own
8-bit picture (YUYV), the bottom 192 rows the temperature of each pixel as a little-endian
16-bit number in units of 1/64 K:

    T [degC] = (byte0 + 256 * byte1) / 64 - 273.15

This is the community's decoding of the InfiRay P2 Pro family the TC001 belongs to (LeoDJ,
P2Pro-Viewer, and the EEVblog thread "InfiRay and their P2 Pro discussion", p. 200;
leswright1977/PyThermalCamera applies it to the TC001 as `(hi + lo * 256) / 64 - 273.15` on the
bottom half of `np.array_split(frame, 2)`). Its resolution is 1/64 K; absolute accuracy is the
camera's (+-2 K or 2 % by its data sheet), not this decoder's.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

import cv2
import numpy as np

from studio.hardware import HardwareError
from studio.sim.thermal import ZERO_C_K, palette_lut

logger = logging.getLogger(__name__)

WIDTH, HEIGHT = 256, 192  # the sensor's pixels; the raw frame is twice as tall
RAW_SHAPE = (2 * HEIGHT, WIDTH, 2)
UNITS_PER_K = 64.0
# The field of view by the data sheet (56 x 42 deg): a nominal pinhole until the camera is
# calibrated (the device reports no intrinsics).
FOV_DEG = (56.0, 42.0)


@dataclass(frozen=True)
class ThermalFrame:
    t_ns: int  # host clock (time.time_ns()) when the frame was read
    temperature_c: np.ndarray  # (192, 256) float32 [degC]
    image_bgr: np.ndarray  # (192, 256, 3) uint8, the camera's own picture


def decode(raw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(temperature [degC] (192, 256) float32, the camera's picture (192, 256, 3) BGR uint8)
    of one raw frame: (384, 256, 2) uint8 as OpenCV reads it, or its 196,608 bytes flat."""
    a = np.asarray(raw)
    if a.dtype != np.uint8 or a.size != np.prod(RAW_SHAPE):
        raise HardwareError(
            f"a TC001 raw frame is {RAW_SHAPE} uint8 (YUYV, CAP_PROP_CONVERT_RGB off), "
            f"got {a.shape} {a.dtype}"
        )
    a = a.reshape(RAW_SHAPE)
    picture, data = a[:HEIGHT], a[HEIGHT:]
    counts = data[..., 0].astype(np.uint16) | (data[..., 1].astype(np.uint16) << 8)
    temperature = (counts.astype(np.float32) / np.float32(UNITS_PER_K)) - np.float32(ZERO_C_K)
    return temperature, cv2.cvtColor(np.ascontiguousarray(picture), cv2.COLOR_YUV2BGR_YUYV)


def encode(temperature_c: np.ndarray, picture_yuyv: np.ndarray | None = None) -> np.ndarray:
    """The raw frame (384, 256, 2) uint8 the camera sends for a temperature field (192, 256)
    [degC] (rounded to 1/64 K) and a YUYV picture (grey if None): a synthetic TC001 stream."""
    t = np.asarray(temperature_c, dtype=np.float64)
    if t.shape != (HEIGHT, WIDTH):
        raise HardwareError(f"a TC001 temperature field is ({HEIGHT}, {WIDTH}), got {t.shape}")
    counts = np.clip(np.round((t + ZERO_C_K) * UNITS_PER_K), 0, 65535).astype(np.uint16)
    raw = np.empty(RAW_SHAPE, dtype=np.uint8)
    raw[:HEIGHT] = 128 if picture_yuyv is None else picture_yuyv
    raw[HEIGHT:, :, 0] = counts & 0xFF
    raw[HEIGHT:, :, 1] = counts >> 8
    return raw


def nominal_K() -> np.ndarray:
    """(3, 3) [px] of the native 256 x 192 frame from the data sheet's field of view."""
    fx = (WIDTH / 2) / math.tan(math.radians(FOV_DEG[0] / 2))
    fy = (HEIGHT / 2) / math.tan(math.radians(FOV_DEG[1] / 2))
    return np.array([[fx, 0.0, (WIDTH - 1) / 2], [0.0, fy, (HEIGHT - 1) / 2], [0.0, 0.0, 1.0]])


def iron(temperature_c: np.ndarray, lo_c: float | None = None, hi_c: float | None = None):
    """The Iron pseudo-colour (H, W, 3) RGB uint8 of a temperature field, `lo_c`..`hi_c` mapped
    to the palette's ends (default: the frame's 1st and 99th percentiles, the camera's AGC)."""
    t = np.asarray(temperature_c, dtype=np.float32)
    if lo_c is None or hi_c is None:
        lo_c, hi_c = (float(v) for v in np.percentile(t, (1.0, 99.0)))
    span = max(hi_c - lo_c, 1e-3)
    idx = np.clip((t - lo_c) * (255.0 / span), 0, 255).astype(np.uint8)
    return palette_lut("iron")[idx]


class TC001Camera:
    """A TC001 on a V4L2 device (`/dev/videoN` or its index N)."""

    def __init__(self, device: str | int = 0, *, timeout_s: float = 1.0) -> None:
        self.device = device
        self.timeout_s = timeout_s
        level = cv2.utils.logging.getLogLevel()
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)  # our one line, not its
        try:
            self._cap = cv2.VideoCapture(device, cv2.CAP_V4L2)
        finally:
            cv2.utils.logging.setLogLevel(level)
        if not self._cap.isOpened():
            self._cap.release()
            raise HardwareError(
                f"no TC001 at {device!r}: OpenCV's V4L2 capture could not open it; "
                "accepted: a /dev/videoN path or its index N (see `v4l2-ctl --list-devices`)"
            )
        self._cap.set(cv2.CAP_PROP_CONVERT_RGB, 0)  # the raw YUYV bytes, temperature included

    def read(self) -> ThermalFrame:
        deadline = time.monotonic() + self.timeout_s
        while time.monotonic() < deadline:
            ok, raw = self._cap.read()
            if ok and raw is not None and raw.size == np.prod(RAW_SHAPE):
                t_ns = time.time_ns()
                temperature, picture = decode(raw)
                return ThermalFrame(t_ns, temperature, picture)
            if ok and raw is not None:
                raise HardwareError(
                    f"{self.device!r} sends {raw.shape} frames, not the TC001's raw "
                    f"{RAW_SHAPE}: is it another camera, or the TC001's other video node?"
                )
        raise HardwareError(f"no frame from the TC001 at {self.device!r} in {self.timeout_s} s")

    def close(self) -> None:
        self._cap.release()

    def __enter__(self) -> TC001Camera:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

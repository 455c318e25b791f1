"""The bench description file (TOML): which backend fills each seam.

    [arm]
    backend = "sim"                    # "franka": not yet

    [cameras.rgbd]                     # the RGB + depth views
    backend = "realsense"              # "realsense-synthetic", "sim"
    serial = "123456789012"            # optional: the first camera found otherwise
    width = 640
    height = 480
    fps = 30
    T_world_camera = [[...], ...]      # optional 4x4 [m], OpenCV axes: the simulator's otherwise

    [cameras.thermal]                  # the LWIR view
    backend = "tc001"                  # "tc001-synthetic", "sim"
    device = "/dev/video2"             # or its index
    T_world_camera = [[...], ...]

A missing table is the simulator. Every mistake is one line naming the key and what it accepts.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import tomllib

from studio.hardware import HardwareError

ARM_BACKENDS = ("sim", "franka")
RGBD_BACKENDS = ("sim", "realsense", "realsense-synthetic")
THERMAL_BACKENDS = ("sim", "tc001", "tc001-synthetic")
_RGBD_KEYS = {"backend", "serial", "width", "height", "fps", "T_world_camera"}
_THERMAL_KEYS = {"backend", "device", "fps", "T_world_camera"}


@dataclass(frozen=True)
class RgbdSpec:
    backend: str = "sim"
    serial: str | None = None
    width: int = 640
    height: int = 480
    fps: int = 30
    T_world_camera: np.ndarray | None = None


@dataclass(frozen=True)
class ThermalSpec:
    backend: str = "sim"
    device: str | int = 0
    fps: float = 25.0
    T_world_camera: np.ndarray | None = None


@dataclass(frozen=True)
class BenchConfig:
    path: Path | None = None
    arm: str = "sim"
    rgbd: RgbdSpec = field(default_factory=RgbdSpec)
    thermal: ThermalSpec = field(default_factory=ThermalSpec)


def _choice(where: str, value: Any, accepted: tuple[str, ...]) -> str:
    if value not in accepted:
        raise HardwareError(f"{where} = {value!r}; accepted: {', '.join(accepted)}")
    return str(value)


def _keys(where: str, table: dict[str, Any], accepted: set[str]) -> None:
    unknown = sorted(set(table) - accepted)
    if unknown:
        raise HardwareError(
            f"unknown key {where}.{unknown[0]}; accepted: {', '.join(sorted(accepted))}"
        )


def _int(where: str, value: Any, lo: int, hi: int) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or not lo <= value <= hi:
        raise HardwareError(f"{where} = {value!r}; accepted: a whole number in [{lo}, {hi}]")
    return value


def _pose(where: str, value: Any) -> np.ndarray | None:
    if value is None:
        return None
    try:
        T = np.array(value, dtype=float)
    except (TypeError, ValueError):
        T = np.zeros(0)
    ok = T.shape == (4, 4) and np.all(np.isfinite(T)) and np.allclose(T[3], (0, 0, 0, 1))
    if ok:
        R = T[:3, :3]
        ok = bool(np.allclose(R.T @ R, np.eye(3), atol=1e-6) and np.linalg.det(R) > 0)
    if not ok:
        raise HardwareError(f"{where}: accepted: a 4x4 rigid transform (rows of 4 numbers) [m]")
    return T


def parse(text: str, path: Path | None = None) -> BenchConfig:
    """The bench of a TOML text (one-line `HardwareError` on any mistake)."""
    where = str(path) if path else "bench file"
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise HardwareError(f"{where} is not valid TOML: {e}") from None
    _keys("", doc, {"arm", "cameras"})
    arm = doc.get("arm", {})
    _keys("arm", arm, {"backend"})
    arm_backend = _choice("arm.backend", arm.get("backend", "sim"), ARM_BACKENDS)
    if arm_backend == "franka":
        raise HardwareError(
            "arm.backend = 'franka' is not yet supported by the studio (studio/hardware/franka.py "
            "has the slave loop; the seams are docs/hardware.md's next step); accepted now: sim"
        )
    cams = doc.get("cameras", {})
    _keys("cameras", cams, {"rgbd", "thermal"})
    r = cams.get("rgbd", {})
    _keys("cameras.rgbd", r, _RGBD_KEYS)
    rgbd = RgbdSpec(
        backend=_choice("cameras.rgbd.backend", r.get("backend", "sim"), RGBD_BACKENDS),
        serial=None if r.get("serial") is None else str(r["serial"]),
        width=_int("cameras.rgbd.width", r.get("width", 640), 16, 4096),
        height=_int("cameras.rgbd.height", r.get("height", 480), 16, 4096),
        fps=_int("cameras.rgbd.fps", r.get("fps", 30), 1, 300),
        T_world_camera=_pose("cameras.rgbd.T_world_camera", r.get("T_world_camera")),
    )
    t = cams.get("thermal", {})
    _keys("cameras.thermal", t, _THERMAL_KEYS)
    device = t.get("device", 0)
    if not isinstance(device, str | int) or isinstance(device, bool):
        raise HardwareError(
            f"cameras.thermal.device = {device!r}; accepted: a /dev/videoN path or N"
        )
    fps = t.get("fps", 25.0)
    if not isinstance(fps, int | float) or isinstance(fps, bool) or not 1 <= fps <= 100:
        raise HardwareError(f"cameras.thermal.fps = {fps!r}; accepted: a number in [1, 100]")
    thermal = ThermalSpec(
        backend=_choice("cameras.thermal.backend", t.get("backend", "sim"), THERMAL_BACKENDS),
        device=device,
        fps=float(fps),
        T_world_camera=_pose("cameras.thermal.T_world_camera", t.get("T_world_camera")),
    )
    return BenchConfig(path, arm_backend, rgbd, thermal)


def load(path: str | Path) -> BenchConfig:
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise HardwareError(f"cannot read the bench file {p}: {e.strerror}") from None
    return parse(text, p)

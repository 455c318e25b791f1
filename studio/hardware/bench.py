"""The bench description file (TOML): which backend fills each seam.

    [arm]                              # the slave arm (the simulator's if absent)
    backend = "franka"                 # "sim"; "franka": the real slave, under the bench's
    ip = "172.16.0.2"                  #   safety filter (a [workcell] is required)
    hand = true                        # optional: the Franka Hand on it
    connect_timeout_s = 5              # optional

    [master]                           # the master arm (the simulator's IK-driven one if absent)
    backend = "franka"                 # "sim"; "franka": a real master guided by hand drives
    ip = "172.16.0.3"                  #   the simulated slave
    rate_hz = 500                      # optional: read rate
    connect_timeout_s = 5              # optional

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

    [workcell]                         # the safety filter's obstacles on a real bench
    end_effector = "gripper"           # studio/hardware/workcell_file.py has the reference
    [[workcell.box]]
    ...

A missing camera or arm table is the simulator. Every mistake is one line naming the key and
what it accepts.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import tomllib

from studio.hardware import HardwareError
from studio.hardware.toml_fields import choice, keys, pose, whole
from studio.hardware.workcell_file import WorkcellSpec, parse_workcell

ARM_BACKENDS = ("sim", "franka")
MASTER_BACKENDS = ("sim", "franka")
_MASTER_KEYS = {"backend", "ip", "rate_hz", "connect_timeout_s"}
_ARM_KEYS = {"backend", "ip", "hand", "connect_timeout_s"}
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
class ArmSpec:
    backend: str = "sim"
    ip: str | None = None
    hand: bool = True
    connect_timeout_s: float = 5.0


@dataclass(frozen=True)
class MasterSpec:
    backend: str = "sim"
    ip: str | None = None
    rate_hz: int = 500
    connect_timeout_s: float = 5.0


@dataclass(frozen=True)
class BenchConfig:
    path: Path | None = None
    arm: ArmSpec = field(default_factory=ArmSpec)
    master: MasterSpec = field(default_factory=MasterSpec)
    rgbd: RgbdSpec = field(default_factory=RgbdSpec)
    thermal: ThermalSpec = field(default_factory=ThermalSpec)
    workcell: WorkcellSpec | None = None  # the real bench's obstacles (the filter's, on hardware)


def parse(text: str, path: Path | None = None) -> BenchConfig:
    """The bench of a TOML text (one-line `HardwareError` on any mistake)."""
    where = str(path) if path else "bench file"
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise HardwareError(f"{where} is not valid TOML: {e}") from None
    keys("", doc, {"arm", "master", "cameras", "workcell"})
    arm = _arm(doc.get("arm", {}))
    if arm.backend == "franka" and "workcell" not in doc:
        raise HardwareError(
            f"{where}: arm.backend = 'franka' needs a [workcell]: the studio drives a real slave "
            "only through the safety filter, and the filter needs the bench's obstacles"
        )
    master = _master(doc.get("master", {}))
    cams = doc.get("cameras", {})
    keys("cameras", cams, {"rgbd", "thermal"})
    r = cams.get("rgbd", {})
    keys("cameras.rgbd", r, _RGBD_KEYS)
    rgbd = RgbdSpec(
        backend=choice("cameras.rgbd.backend", r.get("backend", "sim"), RGBD_BACKENDS),
        serial=None if r.get("serial") is None else str(r["serial"]),
        width=whole("cameras.rgbd.width", r.get("width", 640), 16, 4096),
        height=whole("cameras.rgbd.height", r.get("height", 480), 16, 4096),
        fps=whole("cameras.rgbd.fps", r.get("fps", 30), 1, 300),
        T_world_camera=pose("cameras.rgbd.T_world_camera", r.get("T_world_camera")),
    )
    t = cams.get("thermal", {})
    keys("cameras.thermal", t, _THERMAL_KEYS)
    device = t.get("device", 0)
    if not isinstance(device, str | int) or isinstance(device, bool):
        raise HardwareError(
            f"cameras.thermal.device = {device!r}; accepted: a /dev/videoN path or N"
        )
    fps = t.get("fps", 25.0)
    if not isinstance(fps, int | float) or isinstance(fps, bool) or not 1 <= fps <= 100:
        raise HardwareError(f"cameras.thermal.fps = {fps!r}; accepted: a number in [1, 100]")
    thermal = ThermalSpec(
        backend=choice("cameras.thermal.backend", t.get("backend", "sim"), THERMAL_BACKENDS),
        device=device,
        fps=float(fps),
        T_world_camera=pose("cameras.thermal.T_world_camera", t.get("T_world_camera")),
    )
    cell = None
    if "workcell" in doc:
        cell = parse_workcell(doc["workcell"], path.parent if path else None)
    return BenchConfig(path, arm, master, rgbd, thermal, cell)


def _franka(
    table: str, m: Any, allowed: set[str], backends: tuple[str, ...], which: str
) -> tuple[str, str | None, float]:
    """(backend, ip, connect timeout [s]) of an arm's table: an address for a franka backend."""
    if not isinstance(m, dict):
        raise HardwareError(f"{table} = {m!r}; accepted: a [{table}] table")
    keys(table, m, allowed)
    backend = choice(f"{table}.backend", m.get("backend", "sim"), backends)
    ip = m.get("ip")
    if backend == "franka" and (not isinstance(ip, str) or not ip.strip()):
        raise HardwareError(
            f"{table}.ip = {ip!r}; accepted: the {which} Franka's address, a string"
        )
    timeout = m.get("connect_timeout_s", 5.0)
    if not isinstance(timeout, int | float) or isinstance(timeout, bool) or not 0 < timeout <= 60:
        raise HardwareError(
            f"{table}.connect_timeout_s = {timeout!r}; accepted: a number of seconds in (0, 60]"
        )
    return backend, (None if ip is None else str(ip)), float(timeout)


def _arm(m: Any) -> ArmSpec:
    backend, ip, timeout = _franka("arm", m, _ARM_KEYS, ARM_BACKENDS, "slave")
    hand = m.get("hand", True)
    if not isinstance(hand, bool):
        raise HardwareError(f"arm.hand = {hand!r}; accepted: true or false")
    return ArmSpec(backend=backend, ip=ip, hand=hand, connect_timeout_s=timeout)


def _master(m: Any) -> MasterSpec:
    backend, ip, timeout = _franka("master", m, _MASTER_KEYS, MASTER_BACKENDS, "master")
    rate_hz = whole("master.rate_hz", m.get("rate_hz", 500), 100, 1000)
    return MasterSpec(backend=backend, ip=ip, rate_hz=rate_hz, connect_timeout_s=timeout)


def load(path: str | Path) -> BenchConfig:
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise HardwareError(f"cannot read the bench file {p}: {e.strerror}") from None
    return parse(text, p)

"""The bench file's `[workcell]`: what the safety filter keeps the slave out of on a real bench.

    [workcell]
    end_effector = "gripper"          # the slave's tool: gripper, scoop, stick
    urdf = "panda.urdf"               # optional: the robot's own URDF (relative to the file);
                                      # the filter refuses to start where its model differs
    home_q = [0, -0.28, 0, -2.4, 0, 2.12, 0.785]   # optional [rad]

    [[workcell.halfspace]]            # free where normal . x >= offset (the table: z >= 0)
    name = "table"
    normal = [0, 0, 1]
    offset = 0.0

    [[workcell.box]]
    name = "shelf"
    center = [0.5, 0.25, 0.1]         # [m]
    half_size = [0.1, 0.05, 0.1]      # [m]
    rpy_deg = [0, 0, 30]              # optional: roll, pitch, yaw about the base's x, y, z

    [[workcell.cylinder]]             # its axis along its own z
    name = "post"
    center = [0.34, 0, 0.13]
    radius = 0.04
    half_length = 0.13
    rpy_deg = [0, 0, 0]

Everything in the slave's base frame (x forward, z up, origin at the base on the table top), as
`policy.safety.workcells` describes the simulated benches, so the filter reads a real bench the
way it reads a simulated one. Every mistake is one line naming the key and what it accepts.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from policy.safety.errors import SafetyConfigError
from policy.safety.panda import N_JOINTS
from policy.safety.primitives import Box, Cylinder, HalfSpace, Primitive
from studio.hardware import HardwareError
from studio.hardware.toml_fields import choice, keys, positive, vector

END_EFFECTORS = ("gripper", "scoop", "stick")
_KINDS = ("halfspace", "box", "cylinder")
_FIELDS = {
    "halfspace": {"name", "normal", "offset"},
    "box": {"name", "center", "half_size", "rpy_deg"},
    "cylinder": {"name", "center", "radius", "half_length", "rpy_deg"},
}


@dataclass(frozen=True)
class WorkcellSpec:
    end_effector: str
    primitives: tuple[Primitive, ...]
    home_q: tuple[float, ...] | None = None
    urdf: Path | None = None  # the robot's own URDF, checked against the filter's model


def _pose(where: str, entry: dict[str, Any]) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = vector(f"{where}.center", entry.get("center"))
    if "rpy_deg" in entry:
        rpy = vector(f"{where}.rpy_deg", entry["rpy_deg"])
        T[:3, :3] = Rotation.from_euler("xyz", rpy, degrees=True).as_matrix()
    return T


def _primitive(kind: str, where: str, entry: Any) -> Primitive:
    if not isinstance(entry, dict):
        raise HardwareError(f"{where}: accepted: a table ([[workcell.{kind}]])")
    keys(where, entry, _FIELDS[kind])
    name = entry.get("name")
    if not isinstance(name, str) or not name:
        raise HardwareError(f"{where}.name = {name!r}; accepted: a non-empty string")
    try:
        if kind == "halfspace":
            n = vector(f"{where}.normal", entry.get("normal"))
            if not np.linalg.norm(n) > 1e-9:
                raise HardwareError(f"{where}.normal = {entry['normal']!r}; accepted: non-zero")
            offset = entry.get("offset", 0.0)
            if not isinstance(offset, int | float) or isinstance(offset, bool):
                raise HardwareError(f"{where}.offset = {offset!r}; accepted: a number [m]")
            unit = n / np.linalg.norm(n)
            return HalfSpace(name, (float(unit[0]), float(unit[1]), float(unit[2])), float(offset))
        if kind == "box":
            half = [
                positive(f"{where}.half_size", float(v))
                for v in vector(f"{where}.half_size", entry.get("half_size"))
            ]
            return Box.at(name, _pose(where, entry), half)
        radius = positive(f"{where}.radius", entry.get("radius"))
        half_length = positive(f"{where}.half_length", entry.get("half_length"))
        return Cylinder.at(name, _pose(where, entry), radius, half_length)
    except SafetyConfigError as exc:
        raise HardwareError(f"{where}: {exc}") from None


def parse_workcell(table: Any, base: Path | None) -> WorkcellSpec:
    """The `[workcell]` table of a bench file (`base`: its folder, for a relative `urdf`)."""
    if not isinstance(table, dict):
        raise HardwareError("workcell: accepted: a table ([workcell])")
    keys("workcell", table, {"end_effector", "urdf", "home_q", *_KINDS})
    ee = choice("workcell.end_effector", table.get("end_effector", "gripper"), END_EFFECTORS)
    prims: list[Primitive] = []
    for kind in _KINDS:
        entries = table.get(kind, [])
        if not isinstance(entries, list):
            raise HardwareError(
                f"workcell.{kind}: accepted: an array of tables ([[workcell.{kind}]])"
            )
        prims.extend(_primitive(kind, f"workcell.{kind}[{i}]", e) for i, e in enumerate(entries))
    if not prims:
        raise HardwareError(
            "workcell: no obstacle; accepted: at least one [[workcell.halfspace]], "
            "[[workcell.box]] or [[workcell.cylinder]] (the table, at least)"
        )
    names = [p.name for p in prims]
    dup = next((n for n in names if names.count(n) > 1), None)
    if dup is not None:
        raise HardwareError(f"workcell: two obstacles are named {dup!r}; accepted: unique names")
    home = None
    if "home_q" in table:
        home = tuple(float(v) for v in vector("workcell.home_q", table["home_q"], N_JOINTS))
    urdf = None
    if "urdf" in table:
        if not isinstance(table["urdf"], str) or not table["urdf"]:
            raise HardwareError(f"workcell.urdf = {table['urdf']!r}; accepted: a file path")
        urdf = Path(table["urdf"])
        if not urdf.is_absolute() and base is not None:
            urdf = base / urdf
    return WorkcellSpec(ee, tuple(prims), home, urdf)

"""Environment primitives the safety filter keeps the robot away from.

All poses are in the robot base frame (`_base`). A primitive is plain, frozen data so that
anyone can check the guarantee from outside the project (`as_dict`).

- `HalfSpace`: the safe side is {x : n . x >= offset}; a table top, a wall.
- `Box`: an oriented box obstacle (keep-out), half extents in its own frame.
- `Cylinder`: an upright-or-oriented cylinder obstacle, axis = local z, half length.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from policy.safety.errors import SafetyConfigError


def _pose(T: Any) -> tuple[tuple[float, ...], ...]:
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4):
        raise SafetyConfigError(f"pose must be 4x4, got shape {T.shape}")
    return tuple(tuple(float(v) for v in row) for row in T)


def translation(x: float, y: float, z: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


@dataclass(frozen=True)
class HalfSpace:
    name: str
    normal_base: tuple[float, float, float]
    offset_m: float

    def __post_init__(self) -> None:
        n = np.asarray(self.normal_base, dtype=float)
        if n.shape != (3,) or not np.isclose(np.linalg.norm(n), 1.0):
            raise SafetyConfigError(
                f"HalfSpace {self.name!r}: normal must be a unit 3-vector, got {n}"
            )

    kind = "halfspace"

    def as_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "name": self.name,
            "normal_base": list(self.normal_base),
            "offset_m": self.offset_m,
        }


@dataclass(frozen=True)
class Box:
    name: str
    T_base_box: tuple[tuple[float, ...], ...]
    half_extents_m: tuple[float, float, float]

    kind = "box"

    @classmethod
    def at(cls, name: str, T_base_box: Any, half_extents_m: Any) -> Box:
        he = tuple(float(v) for v in half_extents_m)
        if len(he) != 3 or min(he) <= 0:
            raise SafetyConfigError(
                f"Box {name!r}: half extents must be 3 positive numbers, got {he}"
            )
        return cls(name, _pose(T_base_box), he)  # type: ignore[arg-type]

    @property
    def T(self) -> np.ndarray:
        return np.asarray(self.T_base_box)

    def as_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "name": self.name,
            "T_base_box": [list(r) for r in self.T_base_box],
            "half_extents_m": list(self.half_extents_m),
        }


@dataclass(frozen=True)
class Cylinder:
    name: str
    T_base_cylinder: tuple[tuple[float, ...], ...]
    radius_m: float
    half_length_m: float

    kind = "cylinder"

    @classmethod
    def at(cls, name: str, T_base_cylinder: Any, radius_m: float, half_length_m: float) -> Cylinder:
        if radius_m <= 0 or half_length_m <= 0:
            raise SafetyConfigError(f"Cylinder {name!r}: radius and half length must be > 0")
        return cls(name, _pose(T_base_cylinder), float(radius_m), float(half_length_m))

    @property
    def T(self) -> np.ndarray:
        return np.asarray(self.T_base_cylinder)

    def as_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "name": self.name,
            "T_base_cylinder": [list(r) for r in self.T_base_cylinder],
            "radius_m": self.radius_m,
            "half_length_m": self.half_length_m,
        }


Primitive = HalfSpace | Box | Cylinder

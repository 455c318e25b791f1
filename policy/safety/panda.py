"""The Franka Panda description shared by the simulator and the safety filter.

The URDF and meshes come from the `example-robot-data` package (offline). The paper swaps end
effectors per scenario: the Franka Hand (scenario I), a 3D-printed scoop (II) and a stick (III).
The scoop and the stick replace the hand on the flange (`panda_link8`); their geometry is given
here as primitives in the flange frame so that MuJoCo (collision + visuals) and pinocchio
(collision spheres, TCP frame) read one definition.

Frames: `T_flange_tcp` is the tool centre point in the flange frame (z out of the flange).
"""

from __future__ import annotations

import site
import sys
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import numpy as np

ARM_JOINTS: tuple[str, ...] = tuple(f"panda_joint{i}" for i in range(1, 8))
N_JOINTS = len(ARM_JOINTS)
FINGER_JOINTS: tuple[str, ...] = ("panda_finger_joint1", "panda_finger_joint2")
FLANGE_LINK = "panda_link8"
FINGER_OPEN_M = 0.04  # per finger [m]


class RobotDescriptionError(RuntimeError):
    """The Panda description (example-robot-data) cannot be found or is malformed."""


@cache
def panda_description_dir() -> Path:
    """Directory `.../example-robot-data/robots/panda_description` of the installed package."""
    roots = [Path(p) for p in (*sys.path, *site.getsitepackages()) if p]
    for root in roots:
        cand = root / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
        cand = cand / "panda_description"
        if (cand / "urdf" / "panda.urdf").is_file():
            return cand
    raise RobotDescriptionError(
        "example-robot-data's panda_description was not found on sys.path; "
        "install it with `pip install example-robot-data`"
    )


def panda_urdf_path() -> Path:
    return panda_description_dir() / "urdf" / "panda.urdf"


def resolve_package_uri(uri: str) -> Path:
    """Map `package://example-robot-data/robots/...` to the installed file."""
    prefix = "package://example-robot-data/robots/panda_description/"
    if uri.startswith(prefix):
        return panda_description_dir() / uri[len(prefix) :]
    return Path(uri)


def T_flange_tool() -> np.ndarray:
    """The tool frame: the flange yawed -45 deg about z, as `panda_hand` is in the URDF.

    Every end effector is mounted in this frame, so at the home pose its x axis points along
    the robot base's +x and its z axis down.
    """
    c, s = np.cos(-np.pi / 4), np.sin(-np.pi / 4)
    T = np.eye(4)
    T[:3, :3] = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return T


@dataclass(frozen=True)
class ToolShape:
    """One primitive of a tool, in the tool frame (see `T_flange_tool`).

    kind: "box" (size = half extents [m]) or "cylinder" (size = (radius, half_length) [m],
    axis along the shape's local z).
    """

    name: str
    kind: str
    size: tuple[float, ...]
    pos_tool: tuple[float, float, float]
    quat_tool: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)  # w, x, y, z
    rgba: tuple[float, float, float, float] = (0.85, 0.85, 0.85, 1.0)


@dataclass(frozen=True)
class EndEffector:
    """A swappable end effector.

    `uses_hand`: the Franka Hand with its two fingers from the URDF (the gripper); otherwise
    `shapes` replace the hand on the flange. `T_flange_tcp` is the TCP (4x4) in the flange frame;
    `shapes` are in the tool frame.
    """

    name: str
    uses_hand: bool
    tcp_offset_m: float
    shapes: tuple[ToolShape, ...] = field(default_factory=tuple)
    tcp_lateral_m: float = 0.0  # the TCP's offset along the tool's x axis

    @property
    def tcp_tool_m(self) -> tuple[float, float, float]:
        """The TCP in the tool frame."""
        return (self.tcp_lateral_m, 0.0, self.tcp_offset_m)

    @property
    def T_flange_tcp(self) -> np.ndarray:
        T = T_flange_tool()
        T[:3, 3] = T[:3, :3] @ np.asarray(self.tcp_tool_m)
        return T


GRIPPER = EndEffector(name="gripper", uses_hand=True, tcp_offset_m=0.1034)

# A 3D-printed scoop: a mount, a shaft, and a flat blade with a back lip. The blade lies
# perpendicular to the tool axis so that, pointing down, it slides under a buried target.
SCOOP = EndEffector(
    name="scoop",
    uses_hand=False,
    tcp_offset_m=0.17,
    shapes=(
        ToolShape("scoop_mount", "cylinder", (0.035, 0.01), (0.0, 0.0, 0.01)),
        ToolShape("scoop_shaft", "box", (0.01, 0.01, 0.07), (0.0, 0.0, 0.09)),
        ToolShape("scoop_blade", "box", (0.05, 0.045, 0.003), (0.04, 0.0, 0.167)),
        ToolShape("scoop_lip", "box", (0.003, 0.045, 0.015), (-0.013, 0.0, 0.152)),
    ),
)

# A rigid stick for touching: the TCP is its tip. The rod is offset from the flange axis along
# the tool's x (base +x at home) by an arm on the mount, so that with the tip 5 cm in front of
# Scenario III's wall the wrist (which reaches 4.4 cm beyond the flange axis) keeps 4.6 cm
# from it; a straight stick under the flange left the wrist 6 mm from the wall.
STICK_OFFSET_M = 0.04
STICK = EndEffector(
    name="stick",
    uses_hand=False,
    tcp_offset_m=0.22,
    tcp_lateral_m=STICK_OFFSET_M,
    shapes=(
        ToolShape("stick_mount", "cylinder", (0.03, 0.01), (0.0, 0.0, 0.01)),
        ToolShape(
            "stick_arm",
            "box",
            (STICK_OFFSET_M / 2 + 0.01, 0.01, 0.01),
            (STICK_OFFSET_M / 2, 0, 0.03),
        ),
        ToolShape(
            "stick_rod",
            "cylinder",
            (0.01, 0.09),
            (STICK_OFFSET_M, 0.0, 0.13),
            rgba=(0.9, 0.7, 0.2, 1),
        ),
    ),
)

END_EFFECTORS: dict[str, EndEffector] = {e.name: e for e in (GRIPPER, SCOOP, STICK)}


def end_effector(name: str) -> EndEffector:
    try:
        return END_EFFECTORS[name]
    except KeyError:
        raise RobotDescriptionError(
            f"Unknown end effector {name!r}; available: {sorted(END_EFFECTORS)}"
        ) from None

"""The modelled geometry of the paper's three benches, in the slave robot's base frame.

One definition serves two readers: the studio builds its MuJoCo scenes from these numbers, and
the safety filter turns them into constraints (`SafetyFilter.for_scenario`). A real bench is
described the same way, so the filter runs on hardware without the simulator.

The base frame: x forward from the robot, z up, origin at the base on the table top (z = 0).
Scenario III (paper, "Cross-Modal Disambiguation"): a wall 5 cm behind the initial EE along +x;
the demonstrations move 20 cm "forward" (-x, towards the far box) or 20 cm down.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from policy.safety.primitives import Box, Cylinder, HalfSpace, Primitive, translation

TABLE_TOP_Z_M = 0.0

# Scenario I: hot / cold bottles, and the heated upright distractor (evaluation only).
DISTRACTOR_XY_M = (0.34, 0.0)
DISTRACTOR_RADIUS_M = 0.04
DISTRACTOR_HEIGHT_M = 0.26

# Scenario II: the litter box (outer walls), the litter surface, the target's burial depth.
LITTER_BOX_CENTER_XY_M = (0.50, 0.0)
LITTER_BOX_INNER_HALF_M = (0.16, 0.13)  # x, y
LITTER_BOX_WALL_HALF_THICKNESS_M = 0.005
LITTER_BOX_WALL_HEIGHT_M = 0.10
LITTER_BOX_FLOOR_THICKNESS_M = 0.005
LITTER_SURFACE_Z_M = 0.07
BURIAL_DEPTH_M = 0.005

# Scenario III: the stick's home TCP, the wall behind it, the mirror plane.
MIRROR_HOME_TCP_M = (0.45, 0.0, 0.28)
MIRROR_WALL_BEHIND_M = 0.05
MIRROR_PLANE_Y_M = 0.18
MIRROR_HALF_SIZE_M = (0.24, 0.004, 0.21)  # along x, thickness, height/2
MIRROR_CENTER_X_M = 0.42
TEMPLATE_MOVE_M = 0.20

# Initial slave joint configurations (TCP pointing down, tool x along base +x), solved once
# by IK for the TCP positions in the comments.
HOME_Q: dict[str, tuple[float, ...]] = {
    "hot_cold": (0.0, -0.2828, 0.0, -2.4, 0.0, 2.1172, 0.7854),  # gripper TCP (0.45, 0, 0.32)
    "buried": (0.0, -0.0937, 0.0, -2.2911, 0.0, 2.1973, 0.7854),  # scoop TCP (0.50, 0, 0.22)
    "mirror": (0.0, -0.4655, 0.0, -2.3638, 0.0, 1.8983, 0.7854),  # stick TCP (0.45, 0, 0.28)
}
END_EFFECTOR: dict[str, str] = {"hot_cold": "gripper", "buried": "scoop", "mirror": "stick"}


class WorkcellError(ValueError):
    pass


@dataclass(frozen=True)
class Workcell:
    """A scenario's modelled constraints, initial configuration and end effector."""

    scenario: str
    end_effector: str
    home_q: tuple[float, ...]
    primitives: tuple[Primitive, ...]


def table() -> HalfSpace:
    return HalfSpace("table", (0.0, 0.0, 1.0), TABLE_TOP_Z_M)


def distractor() -> Cylinder:
    x, y = DISTRACTOR_XY_M
    h = DISTRACTOR_HEIGHT_M / 2
    return Cylinder.at("distractor", translation(x, y, TABLE_TOP_Z_M + h), DISTRACTOR_RADIUS_M, h)


def litter_box_walls() -> tuple[Box, ...]:
    cx, cy = LITTER_BOX_CENTER_XY_M
    ix, iy = LITTER_BOX_INNER_HALF_M
    t = LITTER_BOX_WALL_HALF_THICKNESS_M
    hz = LITTER_BOX_WALL_HEIGHT_M / 2
    z = TABLE_TOP_Z_M + hz
    return (
        Box.at("box_wall_front", translation(cx + ix + t, cy, z), (t, iy + 2 * t, hz)),
        Box.at("box_wall_back", translation(cx - ix - t, cy, z), (t, iy + 2 * t, hz)),
        Box.at("box_wall_left", translation(cx, cy + iy + t, z), (ix, t, hz)),
        Box.at("box_wall_right", translation(cx, cy - iy - t, z), (ix, t, hz)),
    )


def litter_box_floor() -> Box:
    ix, iy = LITTER_BOX_INNER_HALF_M
    f = LITTER_BOX_FLOOR_THICKNESS_M / 2
    cx, cy = LITTER_BOX_CENTER_XY_M
    return Box.at("box_floor", translation(cx, cy, TABLE_TOP_Z_M + f), (ix, iy, f))


def mirror_wall() -> HalfSpace:
    x_wall = MIRROR_HOME_TCP_M[0] + MIRROR_WALL_BEHIND_M
    return HalfSpace("wall_behind_ee", (-1.0, 0.0, 0.0), -x_wall)


def mirror_panel() -> Box:
    hx, hy, hz = MIRROR_HALF_SIZE_M
    T = translation(MIRROR_CENTER_X_M, MIRROR_PLANE_Y_M + hy, TABLE_TOP_Z_M + hz)
    return Box.at("mirror", T, (hx, hy, hz))


def workcell(
    scenario: str, *, distractor_present: bool = False, mirror_present: bool = False
) -> Workcell:
    """The modelled constraints of `scenario` (`hot_cold`, `buried`, `mirror`)."""
    if scenario not in HOME_Q:
        raise WorkcellError(f"Unknown scenario {scenario!r}; available: {sorted(HOME_Q)}")
    prims: list[Primitive] = [table()]
    if scenario == "hot_cold" and distractor_present:
        prims.append(distractor())
    elif scenario == "buried":
        prims.extend(litter_box_walls())
        prims.append(litter_box_floor())
    elif scenario == "mirror":
        prims.append(mirror_wall())
        if mirror_present:
            prims.append(mirror_panel())
    return Workcell(
        scenario=scenario,
        end_effector=END_EFFECTOR[scenario],
        home_q=HOME_Q[scenario],
        primitives=tuple(prims),
    )


def home_q(scenario: str) -> np.ndarray:
    return np.asarray(workcell(scenario).home_q)

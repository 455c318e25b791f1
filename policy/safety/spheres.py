"""Collision spheres of the Panda and its active end effector, in URDF link frames.

The arm's spheres start from a published model (`sphere_data`: cuRobo's 61-sphere fit, or
OSCBF's coarser 21); the opt-in `covering` model adds the spheres fitted by `sphere_fit` so that
the set covers the URDF's collision meshes. The end effector adds its own:

- gripper: the model's `panda_hand` spheres plus cuRobo's finger spheres placed at three openings
  (closed, half, open) so that the sphere set covers the fingers wherever the decoupled gripper
  command puts them;
- scoop / stick: the tool's primitives (`panda.ToolShape`) covered by spheres that contain each
  box or cylinder entirely (`cover_box`, `cover_cylinder`), on `panda_link8`.

`panda_link0` spheres are dropped: the base never moves, so no joint motion can change their
distance to anything (a base inside an obstacle is a modelling error, not a filter input).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from policy.safety.errors import SafetyConfigError
from policy.safety.panda import FINGER_OPEN_M, EndEffector, T_flange_tool, end_effector
from policy.safety.sphere_data import (
    COVERING_EXTRA_SPHERES,
    CUROBO_SPHERES,
    OSCBF_SPHERES,
    SphereTable,
)

COVERING_SPHERES: SphereTable = {
    link: CUROBO_SPHERES.get(link, ()) + COVERING_EXTRA_SPHERES.get(link, ())
    for link in {*CUROBO_SPHERES, *COVERING_EXTRA_SPHERES}
}
SPHERE_SOURCES: dict[str, SphereTable] = {
    "covering": COVERING_SPHERES,
    "curobo": CUROBO_SPHERES,
    "oscbf": OSCBF_SPHERES,
}
DEFAULT_SPHERES = "curobo"
ARM_LINKS: tuple[str, ...] = tuple(f"panda_link{i}" for i in range(1, 8))
FLANGE_Z_IN_LINK7_M = 0.107  # URDF panda_joint8; checked against pinocchio in the tests
FINGER_ORIGIN_Z_IN_HAND_M = 0.0584  # URDF panda_finger_joint1/2 origin
FINGER_OPENINGS_M: tuple[float, ...] = (0.0, FINGER_OPEN_M / 2, FINGER_OPEN_M)
TOOL_CELL_HALF_M = 0.012  # largest half size of a box cell one tool sphere covers


@dataclass(frozen=True)
class SphereModel:
    """S collision spheres; sphere i sits at `centers_link_m[i]` in the frame `links[i]`.

    centers_link_m: (S, 3) [m]; radii_m: (S,) [m]. `names[i]` is `<link or shape>:<k>`.
    """

    source: str
    end_effector: str
    names: tuple[str, ...]
    links: tuple[str, ...]
    centers_link_m: np.ndarray
    radii_m: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.names)
        if self.centers_link_m.shape != (n, 3) or self.radii_m.shape != (n,):
            raise SafetyConfigError(
                f"SphereModel: {n} names but centres {self.centers_link_m.shape} and radii "
                f"{self.radii_m.shape}"
            )
        if n and float(self.radii_m.min()) <= 0.0:
            raise SafetyConfigError("SphereModel: every radius must be > 0")
        self.centers_link_m.setflags(write=False)
        self.radii_m.setflags(write=False)

    def __len__(self) -> int:
        return len(self.names)


def cover_box(
    half_extents_m: tuple[float, float, float], cell_half_m: float = TOOL_CELL_HALF_M
) -> list[tuple[np.ndarray, float]]:
    """Spheres (centre in the box frame, radius) whose union contains the whole box.

    The box is cut into equal cells no larger than `cell_half_m` per half side; each cell's
    circumscribed sphere covers it exactly.
    """
    he = np.asarray(half_extents_m, dtype=float)
    counts = [max(1, math.ceil(v / cell_half_m - 1e-9)) for v in he]
    cell = he / np.asarray(counts)
    radius = float(np.linalg.norm(cell))
    axes = [-he[i] + cell[i] * (2 * np.arange(counts[i]) + 1) for i in range(3)]
    return [(np.array((x, y, z)), radius) for x in axes[0] for y in axes[1] for z in axes[2]]


def cover_cylinder(
    radius_m: float, half_length_m: float, cell_half_m: float = TOOL_CELL_HALF_M
) -> list[tuple[np.ndarray, float]]:
    """Spheres containing a cylinder (axis = local z): a row along the axis for a rod, else
    the cover of its bounding box (a disc-like cylinder)."""
    if half_length_m < radius_m:
        return cover_box((radius_m, radius_m, half_length_m), cell_half_m)
    n = max(1, math.ceil(half_length_m / max(cell_half_m, radius_m) - 1e-9))
    h = half_length_m / n
    r = math.hypot(radius_m, h)
    return [(np.array((0.0, 0.0, -half_length_m + h * (2 * k + 1))), r) for k in range(n)]


def _quat_wxyz_to_R(q: tuple[float, float, float, float]) -> np.ndarray:
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def tool_spheres(ee: EndEffector) -> list[tuple[str, str, np.ndarray, float]]:
    """(name, link, centre in link frame [m], radius [m]) covering a tool's shapes."""
    T_flange_tool_ = T_flange_tool()
    out: list[tuple[str, str, np.ndarray, float]] = []
    for shape in ee.shapes:
        if shape.kind == "box":
            local = cover_box(shape.size[:3])  # type: ignore[arg-type]
        elif shape.kind == "cylinder":
            local = cover_cylinder(shape.size[0], shape.size[1])
        else:
            raise SafetyConfigError(
                f"Tool shape {shape.name!r}: unknown kind {shape.kind!r}; "
                "available: ['box', 'cylinder']"
            )
        R_tool_shape = _quat_wxyz_to_R(shape.quat_tool)
        for k, (c_shape, r) in enumerate(local):
            c_tool = R_tool_shape @ c_shape + np.asarray(shape.pos_tool)
            c_flange = T_flange_tool_[:3, :3] @ c_tool + T_flange_tool_[:3, 3]
            out.append((f"{shape.name}:{k}", "panda_link8", c_flange, r))
    return out


def _gripper_spheres(table: SphereTable) -> list[tuple[str, str, np.ndarray, float]]:
    hand = table.get("panda_hand", CUROBO_SPHERES["panda_hand"])
    out = [
        (f"panda_hand:{k}", "panda_hand", np.asarray(c, dtype=float), r)
        for k, (c, r) in enumerate(hand)
    ]
    for finger, side in (("panda_leftfinger", 1.0), ("panda_rightfinger", -1.0)):
        for j, w in enumerate(FINGER_OPENINGS_M):
            origin_hand = np.array((0.0, side * w, FINGER_ORIGIN_Z_IN_HAND_M))
            for k, (c, r) in enumerate(CUROBO_SPHERES[finger]):
                name = f"{finger}@{j}:{k}"
                out.append((name, "panda_hand", origin_hand + np.asarray(c, dtype=float), r))
    return out


def _oscbf_arm_row_kept(link: str, center: tuple[float, float, float]) -> bool:
    # OSCBF's link7 also carries the Franka Hand (z beyond the flange); the active end
    # effector brings its own spheres instead.
    return not (link == "panda_link7" and center[2] > FLANGE_Z_IN_LINK7_M)


def sphere_model(ee: EndEffector | str, source: str = DEFAULT_SPHERES) -> SphereModel:
    """The arm's spheres from `source` plus the end effector's own.

    `curobo` (default, the full model): cuRobo's 61 spheres (minus the base's); `covering`: those
    plus the fitted ones that make the set cover the URDF collision meshes to 5 mm (up to 2 cm
    more conservative); `oscbf`: OSCBF's 21 (coarse).
    """
    if source not in SPHERE_SOURCES:
        raise SafetyConfigError(
            f"Unknown sphere model {source!r}; available: {sorted(SPHERE_SOURCES)}"
        )
    ee = end_effector(ee) if isinstance(ee, str) else ee
    table = SPHERE_SOURCES[source]
    rows: list[tuple[str, str, np.ndarray, float]] = []
    for link in ARM_LINKS:
        for k, (c, r) in enumerate(table.get(link, ())):
            if source == "oscbf" and not _oscbf_arm_row_kept(link, c):
                continue
            rows.append((f"{link}:{k}", link, np.asarray(c, dtype=float), r))
    rows.extend(_gripper_spheres(table) if ee.uses_hand else tool_spheres(ee))
    return SphereModel(
        source=source,
        end_effector=ee.name,
        names=tuple(r[0] for r in rows),
        links=tuple(r[1] for r in rows),
        centers_link_m=np.array([r[2] for r in rows], dtype=float).reshape(-1, 3),
        radii_m=np.array([r[3] for r in rows], dtype=float),
    )

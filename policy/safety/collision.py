"""The slave's collision geometry as the filter constrains it: the robot's own parts, exactly.

The parts come from pinocchio's collision stack (`buildGeomFromUrdf`, the URDF's `<collision>`
elements, coal shapes), never from a fitted approximation:

- each arm link and the hand: the convex hull of its collision mesh (the example-robot-data
  STL files are convex; MuJoCo collides the same hulls);
- each finger: the convex hull of its collision boxes at the closed and at the fully open
  opening. A finger translates along one axis, so every opening lies inside that hull (the
  Minkowski sum of a convex set and a segment is the hull of its two end copies): the
  constraint holds whatever the gripper does between two filter steps;
- the scoop and the stick (`panda.ToolShape`): their boxes and cylinders, exactly.

Every part is packed for the compiled kernels (`gjk`): a kind code, the joint that carries it,
its pose in that joint's frame, its size or its vertices, and a bounding sphere (for the
broad phase: d(part, obstacle) >= d(centre, obstacle) - radius).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
import trimesh
from scipy.spatial import ConvexHull

from policy.safety.errors import SafetyInputError
from policy.safety.panda import (
    FINGER_JOINTS,
    FINGER_OPEN_M,
    FLANGE_LINK,
    EndEffector,
    T_flange_tool,
    panda_description_dir,
    panda_urdf_path,
)

CONVEX, BOX, CYLINDER = 0, 1, 2


@dataclass(frozen=True)
class Part:
    """One rigid collision part of the robot, in the frame of the joint that carries it."""

    name: str
    joint: int  # 1..7
    kind: int  # CONVEX, BOX or CYLINDER
    T_joint_part: np.ndarray  # (4, 4)
    size: tuple[float, float, float]  # box half extents; cylinder (radius, half length, 0)
    vertices_part: np.ndarray  # (n, 3) hull vertices (CONVEX), else (0, 3)

    def bounding_sphere(self) -> tuple[np.ndarray, float]:
        """Centre (in the joint frame) and radius of a sphere that contains the part."""
        pts = self.corners_part()
        c_part = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
        r = float(np.linalg.norm(pts - c_part, axis=1).max())
        if self.kind == CYLINDER:
            rad, hl, _ = self.size
            r = float(np.hypot(rad, hl))
            c_part = np.zeros(3)
        c = self.T_joint_part[:3, :3] @ c_part + self.T_joint_part[:3, 3]
        return c, r * (1.0 + 1e-9) + 1e-9

    def corners_part(self) -> np.ndarray:
        """Points whose convex hull is the part (a cylinder: a polygon around each end cap,
        outside the cylinder by less than 1e-4 of its radius; for bounds and tests)."""
        if self.kind == CONVEX:
            return self.vertices_part
        if self.kind == BOX:
            signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
            return signs * np.asarray(self.size)
        rad, hl, _ = self.size
        a = np.linspace(0.0, 2 * np.pi, 72, endpoint=False)
        ring = np.stack((np.cos(a), np.sin(a)), axis=1) * rad / np.cos(np.pi / 72)
        return np.concatenate(
            [np.column_stack((ring, np.full(len(a), z))) for z in (-hl, hl)], axis=0
        )


def _hull_vertices(points: np.ndarray) -> np.ndarray:
    hull = ConvexHull(points)
    return np.ascontiguousarray(points[hull.vertices], dtype=float)


def _mesh_vertices(path: str, scale: np.ndarray) -> np.ndarray:
    mesh: Any = trimesh.load(path, force="mesh")
    return np.asarray(mesh.vertices, dtype=np.float64) * scale


def _finger_geometry(full: pin.Model, opening_m: float) -> pin.GeometryModel:
    """The URDF's collision geometry with the arm reduced to its 7 joints, the fingers locked
    at `opening_m` each (their parts re-attached to joint 7)."""
    urdf = str(panda_urdf_path())
    package_dir = str(panda_description_dir().parents[2])
    geom = pin.buildGeomFromUrdf(full, urdf, pin.GeometryType.COLLISION, package_dirs=[package_dir])
    q0 = pin.neutral(full)
    locked = []
    for name in FINGER_JOINTS:
        if full.existJointName(name):
            jid = full.getJointId(name)
            locked.append(jid)
            q0[full.joints[jid].idx_q] = opening_m
    _, (reduced,) = pin.buildReducedModel(full, [geom], locked, q0)
    return reduced


def robot_parts(end_effector: EndEffector, model: pin.Model) -> tuple[Part, ...]:
    """The collision parts of the arm carrying `end_effector` (`model`: the 7-joint reduced
    model of `kinematics.PandaKinematics`, whose joint frames the parts are expressed in)."""
    full = pin.buildModelFromUrdf(str(panda_urdf_path()))
    closed = _finger_geometry(full, 0.0)
    opened = _finger_geometry(full, FINGER_OPEN_M)
    parts: list[Part] = []
    fingers: dict[str, list[np.ndarray]] = {}
    for g_closed, g_open in zip(closed.geometryObjects, opened.geometryObjects, strict=True):
        link = g_closed.name.rsplit("_", 1)[0]
        joint = int(g_closed.parentJoint)
        if joint == 0:
            continue  # panda_link0: the base cannot move
        if model.names[joint] != full.names[joint]:
            raise SafetyInputError(f"joint {joint} differs between the URDF and the model")
        is_hand_part = link in ("panda_hand", "panda_leftfinger", "panda_rightfinger")
        if is_hand_part and not end_effector.uses_hand:
            continue
        if "finger" in link:
            half = np.asarray(g_closed.geometry.halfSide, dtype=float)
            box = Part(link, joint, BOX, np.eye(4), tuple(half), np.zeros((0, 3)))
            for g in (g_closed, g_open):
                pts = box.corners_part() @ g.placement.rotation.T + g.placement.translation
                fingers.setdefault(link, []).append(pts)
            continue
        verts = _mesh_vertices(g_closed.meshPath, np.asarray(g_closed.meshScale))
        verts = verts @ g_closed.placement.rotation.T + g_closed.placement.translation
        parts.append(Part(link, joint, CONVEX, np.eye(4), (0.0, 0.0, 0.0), _hull_vertices(verts)))
    for link, pts in fingers.items():
        verts = _hull_vertices(np.concatenate(pts))
        parts.append(Part(f"{link}_swept", 7, CONVEX, np.eye(4), (0.0, 0.0, 0.0), verts))
    if not end_effector.uses_hand:
        parts.extend(_tool_parts(end_effector, model))
    return tuple(parts)


def _tool_parts(ee: EndEffector, model: pin.Model) -> list[Part]:
    flange = model.frames[model.getFrameId(FLANGE_LINK)]
    T_joint_tool = flange.placement.homogeneous @ T_flange_tool()
    out = []
    for s in ee.shapes:
        T_tool_shape = np.eye(4)
        T_tool_shape[:3, :3] = pin.Quaternion(*s.quat_tool).toRotationMatrix()  # w, x, y, z
        T_tool_shape[:3, 3] = s.pos_tool
        kind = BOX if s.kind == "box" else CYLINDER
        size = (s.size[0], s.size[1], s.size[2] if kind == BOX else 0.0)
        out.append(
            Part(
                s.name,
                int(flange.parentJoint),
                kind,
                T_joint_tool @ T_tool_shape,
                size,
                np.zeros((0, 3)),
            )  # fmt: skip
        )
    return out


@dataclass(frozen=True)
class PackedParts:
    """The parts as flat arrays for `gjk` (layout in `gjk`: pf (G, 19), pi (G, 4))."""

    names: tuple[str, ...]
    pf: np.ndarray
    pi: np.ndarray
    verts: np.ndarray  # (V, 3) hull vertices in the part frame, all parts

    def __len__(self) -> int:
        return len(self.names)

    @property
    def joint(self) -> np.ndarray:
        return self.pi[:, 0]


def pack(parts: tuple[Part, ...]) -> PackedParts:
    G = len(parts)
    pf = np.zeros((G, 19))
    pi = np.zeros((G, 4), dtype=np.int64)
    verts, start = [], 0
    for i, p in enumerate(parts):
        pf[i, :9] = p.T_joint_part[:3, :3].ravel()
        pf[i, 9:12] = p.T_joint_part[:3, 3]
        pf[i, 12:15] = p.size
        center, pf[i, 18] = p.bounding_sphere()
        pf[i, 15:18] = center
        pi[i] = (p.joint, p.kind, start, start + len(p.vertices_part))
        start += len(p.vertices_part)
        verts.append(p.vertices_part)
    return PackedParts(
        names=tuple(p.name for p in parts),
        pf=pf,
        pi=pi,
        verts=np.ascontiguousarray(np.concatenate(verts) if verts else np.zeros((0, 3))),
    )

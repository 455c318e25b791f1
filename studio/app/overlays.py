"""What the 3D view draws on top of the bodies: camera frustums, the scenario's modelled
constraints as translucent surfaces, and (replays) each collision part's point closest to an
obstacle coloured by its barrier value h, where the real arm touched an obstacle (MuJoCo's
contacts), and the policy's proposed vs executed EE motion.

All in the slave's base frame, which is the world frame (`studio/sim/scene.py`), under a
parent frame so a replay's overlays move with its offset scene.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import trimesh
import viser
import viser.transforms as vtf

from policy.safety.primitives import Box, Cylinder, HalfSpace, Primitive
from studio.sim.sensors import CameraModel

IDLE_RGB = (90, 160, 230)
ACTIVE_RGB = (240, 70, 40)
NOMINAL_RGB = (250, 170, 20)  # the policy's proposed EE motion
EXECUTED_RGB = (30, 200, 90)  # what the filter let through
PLANE_SIZE_M = 1.0
WORKSPACE_CENTRE_M = np.array([0.45, 0.0, 0.2])
H_SCALE_M = 0.10  # markers fade from red (h <= 0) to green (h >= 10 cm)
ARROW_GAIN = 5.0
MARKER_RADIUS_M = 0.012
TOUCH_RGB = (
    255,
    0,
    200,
)  # where the real arm was inside an obstacle  # a 10 Hz EE delta of 2 cm is drawn 10 cm long


def _wxyz(R: np.ndarray) -> np.ndarray:
    return np.asarray(vtf.SO3.from_matrix(R).wxyz)


def add_frustums(
    server: viser.ViserServer, root: str, cameras: Mapping[str, CameraModel]
) -> list[Any]:
    """The RGB-D and thermal cameras as frustums (viser's frustum looks along +z, y down)."""
    handles = []
    for view, color in (("rgb", (40, 40, 40)), ("thermal", (200, 130, 20))):
        cam = cameras[view]
        fovy = 2 * np.arctan(cam.height / 2 / cam.K[1, 1])
        T = cam.T_world_camera
        handles.append(
            server.scene.add_camera_frustum(
                f"{root}/frustum_{view}",
                fov=float(fovy),
                aspect=cam.width / cam.height,
                scale=0.12,
                color=color,
                wxyz=_wxyz(T[:3, :3]),
                position=T[:3, 3],
            )
        )
    return handles


def primitive_mesh(p: Primitive) -> trimesh.Trimesh:
    if isinstance(p, HalfSpace):
        n = np.asarray(p.normal_base, dtype=float)
        c = WORKSPACE_CENTRE_M - (n @ WORKSPACE_CENTRE_M - p.offset_m) * n
        mesh = trimesh.creation.box(extents=(PLANE_SIZE_M, PLANE_SIZE_M, 0.002))
        z = np.array([0.0, 0.0, 1.0])
        axis = np.cross(z, n)
        T = np.eye(4)
        if np.linalg.norm(axis) > 1e-9:
            angle = np.arccos(np.clip(z @ n, -1, 1))
            T[:3, :3] = vtf.SO3.exp(axis / np.linalg.norm(axis) * angle).as_matrix()
        elif n[2] < 0:
            T[:3, :3] = np.diag([1.0, -1.0, -1.0])
        T[:3, 3] = c + 0.002 * n  # just on the safe side, so it does not z-fight the table
        mesh.apply_transform(T)
        return mesh
    if isinstance(p, Box):
        mesh = trimesh.creation.box(extents=2 * np.asarray(p.half_extents_m))
        mesh.apply_transform(p.T)
        return mesh
    if isinstance(p, Cylinder):
        mesh = trimesh.creation.cylinder(radius=p.radius_m, height=2 * p.half_length_m)
        mesh.apply_transform(p.T)
        return mesh
    raise TypeError(f"unknown primitive {p!r}")


class ConstraintSurfaces:
    """The modelled constraints, translucent; `highlight(names)` lights up the active ones."""

    def __init__(self, server: viser.ViserServer, root: str, primitives: Sequence[Primitive]):
        self._handles: dict[str, Any] = {}
        for p in primitives:
            mesh = primitive_mesh(p)
            self._handles[p.name] = server.scene.add_mesh_simple(
                f"{root}/constraint_{p.name}",
                mesh.vertices,
                mesh.faces,
                color=IDLE_RGB,
                opacity=0.25,
                side="double",
                cast_shadow=False,
            )
        self._lit: frozenset[str] = frozenset()

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self._handles)

    def highlight(self, active: set[str] | frozenset[str]) -> None:
        active = frozenset(a for a in active if a in self._handles)
        if active == self._lit:
            return
        for name, h in self._handles.items():
            on = name in active
            h.color = ACTIVE_RGB if on else IDLE_RGB
            h.opacity = 0.55 if on else 0.25
        self._lit = active


def h_colors(h_m: np.ndarray) -> np.ndarray:
    """(S,) barrier values [m] -> (S, 3) uint8: red at h <= 0, yellow, green at h >= 10 cm."""
    x = np.clip(np.asarray(h_m, dtype=float) / H_SCALE_M, 0.0, 1.0)[:, None]
    red, yellow, green = np.array([230, 40, 40]), np.array([240, 200, 40]), np.array([40, 190, 80])
    lo = red + (yellow - red) * np.clip(2 * x, 0, 1)
    return np.where(x < 0.5, lo, yellow + (green - yellow) * np.clip(2 * x - 1, 0, 1)).astype(
        np.uint8
    )


class SafetyOverlay:
    """Markers at each part's closest point coloured by h, red markers where the real arm
    touched, and the nominal vs executed EE motion arrows."""

    def __init__(self, server: viser.ViserServer, root: str, n_parts: int):
        ball = trimesh.creation.icosphere(subdivisions=1, radius=1.0)
        n = n_parts
        self._spheres = server.scene.add_batched_meshes_simple(
            f"{root}/closest",
            ball.vertices,
            ball.faces,
            batched_wxyzs=np.tile([1.0, 0, 0, 0], (n, 1)),
            batched_positions=np.zeros((n, 3)),
            batched_scales=np.full(n, MARKER_RADIUS_M),
            batched_colors=np.tile(np.array(EXECUTED_RGB, np.uint8), (n, 1)),
            opacity=0.8,
            cast_shadow=False,
            receive_shadow=False,
        )
        self._server, self._root = server, root
        self._arrows: Any = None
        self._touches: Any = None

    def touches(self, points_m: np.ndarray) -> None:
        """Where the real arm was inside an obstacle (MuJoCo's contacts), (k, 3)."""
        if self._touches is not None:
            self._touches.remove()
            self._touches = None
        pts = np.asarray(points_m, dtype=float).reshape(-1, 3)
        if len(pts):
            self._touches = self._server.scene.add_point_cloud(
                f"{self._root}/touched",
                points=pts,
                colors=np.tile(np.array(TOUCH_RGB, np.uint8), (len(pts), 1)),
                point_size=0.03,
                point_shape="circle",
            )

    def update(
        self,
        centres_m: np.ndarray,
        h_m: np.ndarray,
        tcp_m: np.ndarray,
        ee_nominal: np.ndarray,
        ee_executed: np.ndarray,
    ) -> None:
        """closest points (G, 3), per-part h (G,) [m]; tcp (3,); EE deltas (>= 3,) [m]."""
        self._spheres.batched_positions = np.asarray(centres_m, dtype=float)
        self._spheres.batched_colors = h_colors(h_m)
        tcp = np.asarray(tcp_m, dtype=float)
        pts = np.stack(
            [
                [tcp, tcp + ARROW_GAIN * np.asarray(ee_nominal[:3])],
                [tcp, tcp + ARROW_GAIN * np.asarray(ee_executed[:3])],
            ]
        )
        colors = np.array([NOMINAL_RGB, EXECUTED_RGB], np.uint8)
        if self._arrows is not None:
            self._arrows.remove()
        self._arrows = self._server.scene.add_arrows(
            f"{self._root}/ee_motion",
            pts,
            colors,
            shaft_radius=0.004,
            head_radius=0.01,
            head_length=0.02,
        )

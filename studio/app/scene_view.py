"""Mirror a MuJoCo world into viser's 3D scene: one frame per body, its geoms as meshes.

Geoms are uploaded once (mesh geoms from the model's own vertex buffers, primitives through
trimesh), without shadows (a software-WebGL browser would draw the scene once more per shadow
cascade); afterwards only the poses of bodies that moved more than a dead band are streamed, so
a still scene sends nothing and the browser does not redraw it (viser draws on demand).
Everything hangs under one root frame, so a view can be offset (two replays side by side),
hidden, or removed as a whole.
"""

from __future__ import annotations

from collections.abc import Iterable

import mujoco
import numpy as np
import trimesh
import viser

from studio.sim import groups

SHOWN_GROUPS = (groups.WORLD, groups.SLAVE_VISUAL, groups.MASTER_VISUAL, groups.RGB_ONLY)
DEADBAND_M = 2e-4  # a body pose is re-sent when it moved more than this ...
DEADBAND_QUAT = 2e-4  # ... or turned more than ~0.02 degrees (|dq| of unit quaternions)


def geom_mesh(model: mujoco.MjModel, gid: int) -> trimesh.Trimesh | None:
    kind, size = model.geom_type[gid], model.geom_size[gid]
    G = mujoco.mjtGeom
    if kind == G.mjGEOM_MESH:
        mid = model.geom_dataid[gid]
        v0, nv = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
        f0, nf = model.mesh_faceadr[mid], model.mesh_facenum[mid]
        return trimesh.Trimesh(
            model.mesh_vert[v0 : v0 + nv], model.mesh_face[f0 : f0 + nf], process=False
        )
    if kind == G.mjGEOM_BOX:
        return trimesh.creation.box(extents=2 * size)
    if kind == G.mjGEOM_CYLINDER:
        return trimesh.creation.cylinder(radius=size[0], height=2 * size[1], sections=32)
    if kind == G.mjGEOM_CAPSULE:
        return trimesh.creation.capsule(radius=size[0], height=2 * size[1], count=[16, 16])
    if kind == G.mjGEOM_SPHERE:
        return trimesh.creation.icosphere(radius=size[0], subdivisions=2)
    if kind == G.mjGEOM_PLANE:
        return trimesh.creation.box(extents=(2 * size[0], 2 * size[1], 0.001))
    return None


class SceneView:
    """The bodies of `model` under `root` in the viser scene."""

    def __init__(
        self,
        server: viser.ViserServer,
        model: mujoco.MjModel,
        *,
        root: str = "/world",
        groups_shown: Iterable[int] = SHOWN_GROUPS,
        offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
        visible: bool = True,
    ):
        self.server, self.model, self.root = server, model, root
        shown = set(groups_shown)
        self._root = server.scene.add_frame(
            root, show_axes=False, position=offset_m, visible=visible
        )
        self._frames: dict[int, viser.FrameHandle] = {}
        for gid in range(model.ngeom):
            if model.geom_group[gid] not in shown or model.geom_rgba[gid][3] == 0:
                continue
            mesh = geom_mesh(model, gid)
            if mesh is None:
                continue
            bid = int(model.geom_bodyid[gid])
            if bid not in self._frames:
                self._frames[bid] = server.scene.add_frame(f"{root}/body{bid}", show_axes=False)
            rgba = model.geom_rgba[gid]
            server.scene.add_mesh_simple(
                f"{root}/body{bid}/geom{gid}",
                mesh.vertices,
                mesh.faces,
                color=(int(rgba[0] * 255), int(rgba[1] * 255), int(rgba[2] * 255)),
                opacity=float(rgba[3]) if rgba[3] < 1 else None,
                position=model.geom_pos[gid],
                wxyz=model.geom_quat[gid],
                cast_shadow=False,
                receive_shadow=False,
            )
        self._bids = np.array(list(self._frames), dtype=int)
        self._sent_pos = np.full((len(self._bids), 3), np.inf)
        self._sent_quat = np.zeros((len(self._bids), 4))
        self.poses_sent = 0

    @property
    def visible(self) -> bool:
        return bool(self._root.visible)

    @visible.setter
    def visible(self, value: bool) -> None:
        self._root.visible = value

    def update(self, data: mujoco.MjData) -> int:
        """Body poses of `data` (a snapshot, or data only this thread writes); only those that
        moved beyond the dead band are sent. Returns how many were sent."""
        if not len(self._bids):
            return 0
        pos, quat = data.xpos[self._bids], data.xquat[self._bids]
        turned = np.minimum(  # q and -q are the same rotation
            np.abs(quat - self._sent_quat).max(axis=1), np.abs(quat + self._sent_quat).max(axis=1)
        )
        moved = (np.abs(pos - self._sent_pos).max(axis=1) > DEADBAND_M) | (turned > DEADBAND_QUAT)
        idx = np.flatnonzero(moved)
        if not len(idx):
            return 0
        with self.server.atomic():
            for i in idx:
                frame = self._frames[int(self._bids[i])]
                frame.position = pos[i]
                frame.wxyz = quat[i]
        self._sent_pos[idx], self._sent_quat[idx] = pos[idx], quat[idx]
        self.poses_sent += len(idx)
        return len(idx)

    def remove(self) -> None:
        """Remove the root and everything under it (viser removes children with the parent)."""
        self._frames.clear()
        self._root.remove()

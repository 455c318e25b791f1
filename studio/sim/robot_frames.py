"""The slave arm as viewers draw it: its link frames for `/tf` and its meshes for `/robot`.

Frames are the slave's bodies under their URDF names (`panda_link0` ... `panda_link8`,
`panda_hand`, `panda_hand_tcp`, the fingers, the tool), each posed in its parent body
(`panda_link0` in `world`, which is the slave base), so the file carries the arm's kinematic
tree as ROS tf would. The scenario's moving objects are `object/<name>` frames in `world`, so a
review shows a bottle where it was, not where it started. Meshes are the slave's visual geoms
(what its cameras see), boxes and cylinders triangulated, in their body's frame.
"""

from __future__ import annotations

import threading
from collections.abc import Iterable
from functools import lru_cache
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from recorder import topics
from recorder.scene import MeshPart
from studio.sim import groups

if TYPE_CHECKING:
    import trimesh

SLAVE_PREFIX = "slave/"


@lru_cache(maxsize=8)  # bounded: every World has its own model, and sweeps build many
def _bodies(model: mujoco.MjModel, prefix: str) -> tuple[tuple[int, str, str], ...]:
    """(body id, frame name, parent frame name) of the arm's bodies, parents first."""
    out = []
    for b in range(model.nbody):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or ""
        if not name.startswith(prefix):
            continue
        pname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, model.body_parentid[b]) or ""
        parent = pname[len(prefix) :] if pname.startswith(prefix) else topics.FRAME_WORLD
        out.append((b, name[len(prefix) :], parent))
    return tuple(out)


def _pose(xpos: np.ndarray, xmat: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = xmat.reshape(3, 3), xpos
    return T


_scratch = threading.local()


def _kinematics(model: mujoco.MjModel, data: mujoco.MjData) -> mujoco.MjData:
    """Poses of `data.qpos`, computed on this thread's scratch copy: after mj_step, data.xpos
    still holds the poses of the step's start (1 ms old), and `data` is left untouched."""
    cached = getattr(_scratch, "pair", None)
    if cached is None or cached[0] is not model:
        cached = (model, mujoco.MjData(model))
        _scratch.pair = cached
    scratch = cached[1]
    scratch.qpos[:] = data.qpos
    mujoco.mj_kinematics(model, scratch)
    return scratch


def link_frames(
    model: mujoco.MjModel, data: mujoco.MjData, prefix: str = SLAVE_PREFIX
) -> dict[str, tuple[str, np.ndarray]]:
    """Frame -> (parent frame, T_parent_frame) for every body of the arm, at `data.qpos`."""
    return _links(model, _kinematics(model, data), prefix)


def _links(
    model: mujoco.MjModel, data: mujoco.MjData, prefix: str
) -> dict[str, tuple[str, np.ndarray]]:
    """link_frames from poses already computed (`_kinematics`)."""
    out: dict[str, tuple[str, np.ndarray]] = {}
    world: dict[str, np.ndarray] = {topics.FRAME_WORLD: np.eye(4)}
    for b, name, parent in _bodies(model, prefix):
        T_world = _pose(data.xpos[b], data.xmat[b])
        world[name] = T_world
        T_world_parent = world.get(parent, np.eye(4))
        out[name] = (parent, np.linalg.solve(T_world_parent, T_world))
    return out


def _geom_mesh(model: mujoco.MjModel, g: int) -> trimesh.Trimesh | None:
    import trimesh  # here: trimesh (and the scipy it imports) costs ~1 s at every import

    kind = model.geom_type[g]
    if kind == mujoco.mjtGeom.mjGEOM_MESH:
        m = model.geom_dataid[g]
        v0, nv = model.mesh_vertadr[m], model.mesh_vertnum[m]
        f0, nf = model.mesh_faceadr[m], model.mesh_facenum[m]
        return trimesh.Trimesh(model.mesh_vert[v0 : v0 + nv], model.mesh_face[f0 : f0 + nf])
    size = model.geom_size[g]
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        return trimesh.creation.box(extents=2 * size[:3])
    if kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return trimesh.creation.cylinder(radius=size[0], height=2 * size[1], sections=24)
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return trimesh.creation.capsule(radius=size[0], height=2 * size[1])
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return trimesh.creation.icosphere(radius=size[0], subdivisions=2)
    return None


def robot_parts(model: mujoco.MjModel, prefix: str = SLAVE_PREFIX) -> list[MeshPart]:
    """The arm's visual geoms as meshes in their body frames, coloured as rendered."""
    return list(_robot_parts(model, prefix))


@lru_cache(maxsize=4)
def _robot_parts(model: mujoco.MjModel, prefix: str) -> tuple[MeshPart, ...]:
    import trimesh

    names = {b: name for b, name, _ in _bodies(model, prefix)}
    parts = []
    for g in range(model.ngeom):
        b = int(model.geom_bodyid[g])
        if b not in names or model.geom_group[g] != groups.SLAVE_VISUAL:
            continue
        mesh = _geom_mesh(model, g)
        if mesh is None:
            continue
        T = np.eye(4)
        T[:3, 3] = model.geom_pos[g]
        T[:3, :3] = trimesh.transformations.quaternion_matrix(model.geom_quat[g])[:3, :3]
        mesh.apply_transform(T)  # geom frame -> body frame
        mat = model.geom_matid[g]
        rgba = model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[g]
        r, gr, bl, a = (float(c) for c in rgba)
        parts.append(
            MeshPart(names[b], np.asarray(mesh.vertices), np.asarray(mesh.faces), (r, gr, bl, a))
        )
    return tuple(parts)


OBJECT_PREFIX = "object/"


def object_bodies(
    model: mujoco.MjModel, names: Iterable[tuple[str, str]]
) -> tuple[tuple[str, int], ...]:
    """(frame id `object/<name>`, body id) of the objects (name, body) that can move: a free
    joint (bottles, the buried target); fixed ones (boxes, the mirror) stand where the
    scenario put them, which the episode record already says."""
    out = []
    for name, body in names:
        b = model.body(body).id
        j0, nj = model.body_jntadr[b], model.body_jntnum[b]
        if any(model.jnt_type[j0 + k] == mujoco.mjtJoint.mjJNT_FREE for k in range(nj)):
            out.append((f"{OBJECT_PREFIX}{name}", int(b)))
    return tuple(out)


def tf_frames(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    tcp_site: str,
    objects: tuple[tuple[str, int], ...] = (),
) -> dict[str, np.ndarray | tuple[str, np.ndarray]]:
    """What a recording's `/tf` carries at camera rate: the end effector (`tcp_site`) in the
    world, the arm's links, and the moving objects (`object_bodies`), all at `data.qpos`."""
    k = _kinematics(model, data)  # once for the links, the site and the objects
    site = k.site(tcp_site)
    out: dict[str, np.ndarray | tuple[str, np.ndarray]] = {
        topics.FRAME_SLAVE_EE: _pose(site.xpos, site.xmat),
        **_links(model, k, SLAVE_PREFIX),
    }
    for frame, b in objects:
        out[frame] = _pose(k.xpos[b], k.xmat[b])
    return out

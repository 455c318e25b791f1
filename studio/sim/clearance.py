"""The truth about collisions, measured by the simulator: how deep the slave is in an obstacle.

The safety filter keeps its own model of the robot and the obstacles (`policy.safety`); whether
the robot hit something is answered here, on MuJoCo's geometry with MuJoCo's collision routines,
which share nothing with the filter's distance code:

- obstacle geoms: the geoms each constraint primitive stands for (`Scenario.obstacle_geoms`);
  the slave's collision geoms: every geom of a moving `slave/` body that can touch the world
  (the base, welded to the table, is not one: MuJoCo never collides it with the world either);
- depth of a (slave, obstacle) geom pair = -dist of MuJoCo's contact between them (contacts
  exist only for penetrating pairs: geom margins are 0), from the contacts the physics step
  itself computed (`during_step`) or from `mj_collision` on a configuration (`at_configuration`);
- a virtual constraint (Scenario III's wall: a half-space with no geom) against every slave
  geom's exact support: the mesh's vertices as MuJoCo stores them, a box's corners, a
  cylinder's rim.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numba import njit

from policy.safety.primitives import HalfSpace
from studio.errors import StudioError
from studio.sim.scene import World

VIOLATION_TOLERANCE_M = 1e-3  # deeper than this inside an obstacle is a violation
PLANE_NEAR_M = 0.05  # farther from a virtual plane than this, a bound stands for the exact check


@dataclass(frozen=True)
class Depth:
    """The deepest penetration at one instant: depth [m] (<= 0: none; the clearance to a
    virtual plane when nothing touches) and the pair (slave geom, obstacle) and the point."""

    depth_m: float
    slave_geom: str = ""
    obstacle: str = ""
    point: tuple[float, float, float] | None = None

    @property
    def violated(self) -> bool:
        return self.depth_m > VIOLATION_TOLERANCE_M


NONE = Depth(-np.inf)  # nothing touches, no virtual plane


class Clearance:
    """Penetration of the slave into the scenario's obstacles, on the simulator's geometry."""

    def __init__(self, world: World) -> None:
        m = world.model
        self.model = m
        prefix = world.slave.prefix
        self.slave_geoms = np.array(
            [
                g
                for g in range(m.ngeom)
                if m.body(m.geom_bodyid[g]).name.startswith(prefix)
                and (m.geom_contype[g] or m.geom_conaffinity[g])
                and m.body_weldid[m.geom_bodyid[g]] != 0  # the base: fixed on the table
            ],
            dtype=int,
        )
        self.obstacle_of: dict[int, str] = {}
        self.planes: list[tuple[str, np.ndarray, float]] = []
        prims = {p.name: p for p in world.scenario.constraints()}
        for name, geoms in world.scenario.obstacle_geoms().items():
            if name not in prims:
                raise StudioError(f"obstacle {name!r} is not one of the scenario's constraints")
            if not geoms:
                p = prims[name]
                if not isinstance(p, HalfSpace):
                    raise StudioError(f"virtual obstacle {name!r} must be a half-space")
                self.planes.append((name, np.asarray(p.normal_base, dtype=float), p.offset_m))
            for g in geoms:
                self.obstacle_of[m.geom(g).id] = name
        self._is_slave = np.zeros(m.ngeom, dtype=bool)
        self._is_slave[self.slave_geoms] = True
        self._is_obstacle = np.zeros(m.ngeom, dtype=bool)
        self._is_obstacle[list(self.obstacle_of)] = True
        self.scratch_data: mujoco.MjData | None = None
        self._slave_qadr = np.array([m.joint(j).qposadr[0] for j in world.slave.joints])
        self._finger_qadr = np.array(
            [m.joint(j).qposadr[0] for j in world.slave.finger_joints] if world.has_fingers else [],
            dtype=int,
        )

        self._names = {int(g): _geom_label(m, int(g)) for g in range(m.ngeom)}
        self._rbound = m.geom_rbound[self.slave_geoms].copy()
        self._slave_ids = [int(g) for g in self.slave_geoms]
        self._plane_points()

    def geom_name(self, g: int) -> str:
        return self._names[int(g)]

    def _plane_points(self) -> None:
        """Each slave geom's support points in its own frame, stacked (for the planes)."""
        m = self.model
        pts: list[np.ndarray] = []
        owner: list[np.ndarray] = []
        for g in self.slave_geoms:
            kind, size = m.geom_type[g], m.geom_size[g]
            if kind == mujoco.mjtGeom.mjGEOM_MESH:
                mid = m.geom_dataid[g]
                v = m.mesh_vert[m.mesh_vertadr[mid] : m.mesh_vertadr[mid] + m.mesh_vertnum[mid]]
            elif kind == mujoco.mjtGeom.mjGEOM_BOX:
                signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
                v = signs * size
            elif kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
                # a polygon around each cap that contains the cap (1e-3 of the radius outside)
                a = np.linspace(0, 2 * np.pi, 72, endpoint=False)
                ring = np.stack((np.cos(a), np.sin(a)), 1) * size[0] / np.cos(np.pi / 72)
                v = np.concatenate([np.column_stack((ring, np.full(72, z))) for z in (-1, 1)])
                v[:, 2] *= size[1]
            else:
                raise StudioError(f"slave geom {self.geom_name(g)!r}: unsupported type {kind}")
            pts.append(np.asarray(v, dtype=float))
            owner.append(np.full(len(v), len(owner)))
        self._pts = np.concatenate(pts) if pts else np.zeros((0, 3))
        self._owner = np.concatenate(owner) if owner else np.zeros(0, dtype=int)

    def _contacts(self, data: mujoco.MjData) -> Depth:
        n = data.ncon
        if n == 0:
            return NONE
        c = data.contact
        i = _deepest_contact(c.geom[:n], c.dist[:n], self._is_slave, self._is_obstacle)
        if i < 0:
            return NONE
        a, b = (int(g) for g in c.geom[i])
        slave, obstacle = (a, b) if self._is_slave[a] else (b, a)
        return Depth(
            float(-c.dist[i]),
            self.geom_name(slave),
            self.obstacle_of[obstacle],
            tuple(float(x) for x in c.pos[i]),  # type: ignore[arg-type]
        )

    def _planes(self, data: mujoco.MjData) -> Depth:
        best = NONE
        R = data.geom_xmat[self.slave_geoms]
        p = data.geom_xpos[self.slave_geoms]
        for name, n, offset in self.planes:
            # MuJoCo's bounding spheres first: far from the plane, its clearance bound will do
            bound = float((p @ n - self._rbound).min() - offset)
            if bound > PLANE_NEAR_M:
                if -bound > best.depth_m:
                    best = Depth(-bound, "", name)
                continue
            g, h, x, y, z = _lowest_point(self._pts, self._owner, R, p, n)
            depth = offset - h
            if depth > best.depth_m:
                best = Depth(depth, self._names[self._slave_ids[g]], name, (x, y, z))
        return best

    def during_step(self, data: mujoco.MjData) -> Depth:
        """The deepest penetration of the state the last physics step collided (its contacts)
        and of the current state's geom poses against the virtual planes."""
        c = self._contacts(data)
        p = self._planes(data) if self.planes else NONE
        return c if c.depth_m >= p.depth_m else p

    @property
    def scratch(self) -> mujoco.MjData:
        """The data `at_configuration` last collided (its contacts: `pair_depths`)."""
        if self.scratch_data is None:
            self.scratch_data = mujoco.MjData(self.model)
        return self.scratch_data

    def at_configuration(
        self, data: mujoco.MjData, q: np.ndarray, finger_m: float | None = None
    ) -> Depth:
        """The deepest penetration with the slave's joints at q (and each finger at `finger_m`),
        the rest of the scene as in `data` (a scratch copy is used; `data` is untouched)."""
        d = self.scratch
        d.qpos[:] = data.qpos
        d.qpos[self._slave_qadr] = q
        if finger_m is not None and len(self._finger_qadr):
            d.qpos[self._finger_qadr] = finger_m
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_collision(self.model, d)
        return self.during_step(d)

    def touches(self, data: mujoco.MjData) -> list[Touch]:
        """Every contact in `data` between the slave and something not the slave (what the
        operator's view highlights)."""
        n = data.ncon
        if n == 0:
            return []
        g = data.contact.geom[:n]
        s = self._is_slave
        mine = s[g[:, 0]] ^ s[g[:, 1]]
        out = []
        for i in np.flatnonzero(mine):
            a, b = (int(x) for x in g[i])
            slave, other = (a, b) if s[a] else (b, a)
            obstacle = bool(self._is_obstacle[other])
            label = self.obstacle_of[other] if obstacle else self.geom_name(other)
            pos = tuple(float(x) for x in data.contact.pos[i])
            out.append(Touch(self.geom_name(slave), label, pos, obstacle))  # type: ignore[arg-type]
        return out

    def pair_depths(self, data: mujoco.MjData) -> dict[tuple[str, str], float]:
        """Depth [m] of every penetrating (slave geom, obstacle) pair in `data`'s contacts."""
        out: dict[tuple[str, str], float] = {}
        s, o = self._is_slave, self._is_obstacle
        for i in range(data.ncon):
            a, b = (int(x) for x in data.contact.geom[i])
            if (s[a] and o[b]) or (s[b] and o[a]):
                slave, obstacle = (a, b) if s[a] else (b, a)
                key = (self.geom_name(slave), self.obstacle_of[obstacle])
                out[key] = max(out.get(key, -np.inf), float(-data.contact.dist[i]))
        return out


@dataclass(frozen=True)
class Touch:
    """One contact of the slave with anything else: its geom, the other geom's label (the
    obstacle's name when it stands for one), the point [m, world], and whether it is an
    obstacle the safety filter keeps the arm out of (a grasped bottle is not)."""

    slave_geom: str
    other: str
    point: tuple[float, float, float]
    obstacle: bool


def _geom_label(m: mujoco.MjModel, g: int) -> str:
    """A geom's name, or (unnamed: the URDF's collision meshes) its body's name and index."""
    name = m.geom(g).name
    if name:
        return name
    body = m.geom_bodyid[g]
    k = g - int(m.body_geomadr[body])
    return f"{m.body(body).name}#{k}"


@njit(cache=True)
def _lowest_point(
    pts: np.ndarray, owner: np.ndarray, xmat: np.ndarray, xpos: np.ndarray, n: np.ndarray
) -> tuple[int, float, float, float, float]:
    """The point lowest along n of the points pts (local to their geom owner[k], posed by xmat
    (G, 9) row-major and xpos (G, 3)): its geom's index, n . x and x."""
    best, arg = np.inf, 0
    w = np.empty(3)
    low = np.zeros(3)
    for k in range(pts.shape[0]):
        g = owner[k]
        h = 0.0
        for a in range(3):
            w[a] = xpos[g, a]
            for b in range(3):
                w[a] += xmat[g, 3 * a + b] * pts[k, b]
            h += n[a] * w[a]
        if h < best:
            best, arg = h, k
            low[:] = w
    return owner[arg], best, low[0], low[1], low[2]


@njit(cache=True)
def _deepest_contact(
    geom: np.ndarray, dist: np.ndarray, is_slave: np.ndarray, is_obstacle: np.ndarray
) -> int:
    """Index of the deepest (slave geom, obstacle geom) contact, -1 if none."""
    best, arg = np.inf, -1
    for i in range(geom.shape[0]):
        a, b = geom[i, 0], geom[i, 1]
        pair = (is_slave[a] and is_obstacle[b]) or (is_slave[b] and is_obstacle[a])
        if pair and dist[i] < best:
            best, arg = dist[i], i
    return arg

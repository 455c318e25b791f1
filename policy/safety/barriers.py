"""The filter's barrier functions h_k(q) for one robot in one environment, and their rows.

Two models behind one interface (`SafetyFilter` uses either):

- `MeshBarriers` (the default): one pair per (collision part, obstacle), h = the exact distance
  between the robot's own collision geometry (`collision`) and the obstacle, minus the margin
  (`gjk`; coal's EPA for the depth of a pair already in contact). The guarantee is on the
  geometry the robot has.
- `SphereBarriers`: one pair per (collision sphere, obstacle), the paper's sphere model
  (`spheres`). Kept for comparison (`safenight bench filter`); its guarantee is on the spheres
  only, which do not cover the Panda's meshes (docs/safety.md).
"""

from __future__ import annotations

import numpy as np

from policy.safety import gjk, kernels
from policy.safety.collision import BOX, CONVEX, CYLINDER, PackedParts, pack, robot_parts
from policy.safety.distance import Environment
from policy.safety.errors import SafetyConfigError
from policy.safety.kinematics import KinematicState, PandaKinematics


class SphereBarriers:
    """h of every (sphere, primitive) pair: centre distance - radius - margin."""

    exact = False

    def __init__(self, robot: PandaKinematics, env: Environment) -> None:
        self.robot, self.env = robot, env
        self.names = robot.spheres.names
        self._radii = robot.spheres.radii_m

    def __len__(self) -> int:
        return len(self.names)

    def at_state(self, state: KinematicState, margin: float, activation: float):
        h = self.env.barriers(state.centers_base_m, self._radii, margin)
        return h, state.centers_base_m

    def rows(self, state: KinematicState, aux, active: np.ndarray) -> np.ndarray:
        env = self.env
        return kernels.cbf_rows(
            aux, active, env.kind, env.geom, state.Jv0, state.Jw, self.robot.sphere_joint
        )

    def at_q(self, q: np.ndarray, margin: float, activation: float = np.inf) -> np.ndarray:
        return self.env.barriers(self.robot.sphere_centers(q), self._radii, margin)


class MeshBarriers:
    """h of every (collision part, primitive) pair on the robot's own geometry."""

    exact = True

    def __init__(self, robot: PandaKinematics, env: Environment) -> None:
        self.robot, self.env = robot, env
        self.parts = robot_parts(robot.end_effector, robot.model)
        self.packed: PackedParts = pack(self.parts)
        self.names = self.packed.names
        self._coal: dict[tuple[str, int], object] = {}
        model = robot.model
        kinds = [model.joints[j].shortname() for j in range(1, model.njoints)]
        if any(k != "JointModelRZ" for k in kinds):
            raise SafetyConfigError(f"the mesh model needs revolute-z joints, got {kinds}")
        self._X = np.array([M.homogeneous for M in model.jointPlacements.tolist()])
        self.lever_bound_m = self._levers()

    def _levers(self) -> np.ndarray:
        """(G, 7): |d p| <= lever_i . |dq| for every point p of part i (the chain of joint
        offsets from joint j to the part's joint plus the part's farthest point from it)."""
        offsets = np.linalg.norm(self._X[:, :3, 3], axis=1)
        lever = np.zeros((len(self.parts), 7))
        for i, part in enumerate(self.parts):
            pts = part.corners_part() @ part.T_joint_part[:3, :3].T + part.T_joint_part[:3, 3]
            reach = float(np.linalg.norm(pts, axis=1).max())
            for j in range(1, part.joint + 1):
                lever[i, j - 1] = offsets[j + 1 : part.joint + 1].sum() + reach
        return lever

    def __len__(self) -> int:
        return len(self.names)

    def _eval(self, T: np.ndarray | None, margin: float, activation: float, q=None):
        p, env = self.packed, self.env
        if T is None:
            out = gjk.barriers_at_q(
                q, self._X, p.pf, p.pi, p.verts, env.kind, env.geom, margin, activation
            )
        else:
            out = gjk.barriers(T, p.pf, p.pi, p.verts, env.kind, env.geom, margin, activation)
        h, pts, nrm, status = out
        touching = np.flatnonzero(status == gjk.TOUCHING)
        if len(touching):
            if T is None:
                T = gjk.joint_placements(q, self._X)
            for f in touching:
                i, k = divmod(int(f), len(env))
                d, pa, n = self._penetration(T, i, k)
                h[f], pts[f], nrm[f] = d - margin, pa, n
        return h, pts, nrm

    def at_state(self, state: KinematicState, margin: float, activation: float):
        h, pts, nrm = self._eval(state.T_joints, margin, activation)
        return h, (pts, nrm)

    def rows(self, state: KinematicState, aux, active: np.ndarray) -> np.ndarray:
        pts, nrm = aux
        return gjk.witness_rows(
            pts, nrm, active, len(self.env), self.packed.pi, state.Jv0, state.Jw
        )

    def at_q(self, q: np.ndarray, margin: float, activation: float = np.inf) -> np.ndarray:
        return self._eval(None, margin, activation, q)[0]

    def witnesses(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """d (G, P) [m], witness points on the robot (G, P, 3), normals (G, P, 3) at q."""
        h, pts, nrm = self._eval(None, 0.0, np.inf, np.asarray(q, dtype=float))
        G, P = len(self), len(self.env)
        return h.reshape(G, P), pts.reshape(G, P, 3), nrm.reshape(G, P, 3)

    # -- the depth of a pair in contact (coal's GJK + EPA), a rare path ------------------

    def _shape(self, side: str, i: int):
        import coal
        from scipy.spatial import ConvexHull

        key = (side, i)
        if key in self._coal:
            return self._coal[key]
        if side == "part":
            p = self.parts[i]
            kind, size, verts = p.kind, np.asarray(p.size), p.vertices_part
        else:
            g = self.env.geom[i]
            kind = BOX if self.env.kind[i] == kernels.BOX else CYLINDER
            size, verts = g[12:15], np.zeros((0, 3))
        if kind == CONVEX:
            hull = ConvexHull(verts)
            vs = coal.StdVec_Vec3s()
            for v in verts:
                vs.append(np.asarray(v, dtype=float))
            tris = coal.StdVec_Triangle()
            for a, b, c in hull.simplices:
                tris.append(coal.Triangle(int(a), int(b), int(c)))
            shape = coal.Convex(vs, tris)
        elif kind == BOX:
            shape = coal.Box(*(2.0 * size))
        else:
            shape = coal.Cylinder(float(size[0]), 2.0 * float(size[1]))
        self._coal[key] = shape
        return shape

    def _penetration(self, T: np.ndarray, i: int, k: int):
        """Signed distance (< 0 inside), witness point on the part and the normal of pair
        (i, k), by coal (independent of `gjk`)."""
        import coal

        p = self.packed
        M = T[p.joint[i]] @ self.parts[i].T_joint_part
        g = self.env.geom[k]
        req, res = coal.DistanceRequest(), coal.DistanceResult()
        d = coal.distance(
            self._shape("part", i),
            coal.Transform3s(M[:3, :3], M[:3, 3]),
            self._shape("obstacle", k),
            coal.Transform3s(g[:9].reshape(3, 3), g[9:12]),
            req,
            res,
        )
        # coal's normal points from the part to the obstacle; h grows the other way.
        return float(d), np.array(res.getNearestPoint1()), -np.array(res.normal)


def make_barriers(kind: str, robot: PandaKinematics, env: Environment):
    if kind == "mesh":
        return MeshBarriers(robot, env)
    return SphereBarriers(robot, env)

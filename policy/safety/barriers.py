"""The filter's barrier functions h_k(q) for one robot in one environment, and their rows.

Two models behind one interface (`SafetyFilter` uses either):

- `MeshBarriers` (the default): one pair per (collision part, obstacle), h = the exact distance
  between the robot's own collision geometry (`collision`) and the obstacle, minus the margin
  (`gjk`, `pairs`; coal's EPA for the depth of a pair already in contact). The guarantee is on the
  geometry the robot has.
- `SphereBarriers`: one pair per (collision sphere, obstacle), the paper's sphere model
  (`spheres`). Kept for comparison (`safenight bench filter`); its guarantee is on the spheres
  only, which do not cover the Panda's meshes (docs/safety.md).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from scipy.linalg.lapack import dposv

from policy.safety import kernels, mesh_step, pairs
from policy.safety.collision import BOX, CONVEX, CYLINDER, PackedParts, pack, robot_parts
from policy.safety.distance import Environment
from policy.safety.errors import SafetyConfigError
from policy.safety.kinematics import TCP_FRAME, PandaKinematics


class Front(NamedTuple):
    """What one step's QP needs at q (`front`): J (6, 7) the TCP Jacobian, H = J^T J + lambda I,
    g = J^T u, the nominal step dq_nom = H^-1 g (None if H is not positive definite), the
    joint-step bounds lb, ub (7,), the barriers h of every pair (flat), and what `rows` needs."""

    J: np.ndarray
    H: np.ndarray
    g: np.ndarray
    dq_nom: np.ndarray | None
    lb: np.ndarray
    ub: np.ndarray
    h: np.ndarray
    Jv0: np.ndarray
    Jw: np.ndarray
    aux: Any  # spheres: centres (S, 3); mesh: (witness points, normals)


class SphereBarriers:
    """h of every (sphere, primitive) pair: centre distance - radius - margin."""

    exact = False

    def __init__(self, robot: PandaKinematics, env: Environment) -> None:
        self.robot, self.env = robot, env
        self.names = robot.spheres.names
        self._radii = robot.spheres.radii_m

    def __len__(self) -> int:
        return len(self.names)

    def front(self, q: np.ndarray, u: np.ndarray, params: np.ndarray) -> Front:
        """`Front` at q for the command u (params: see `mesh_step.front`)."""
        lam, margin, step = params[0], params[1], params[3]
        state = self.robot.evaluate(q)
        J = state.J_tcp
        H = J.T @ J + lam * np.eye(len(q))
        g = J.T @ u
        _, dq_nom, info = dposv(H, g)
        lb = np.minimum(np.maximum(params[4:11] - q, -step), step)
        ub = np.minimum(np.maximum(params[11:18] - q, -step), step)
        h = self.env.barriers(state.centers_base_m, self._radii, margin)
        return Front(
            J, H, g, dq_nom if info == 0 else None, lb, ub, h, state.Jv0, state.Jw,
            state.centers_base_m,
        )  # fmt: skip

    def rows(self, front: Front, active: np.ndarray) -> np.ndarray:
        env = self.env
        return kernels.cbf_rows(
            front.aux, active, env.kind, env.geom, front.Jv0, front.Jw, self.robot.sphere_joint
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
        self._T_j7_tcp = model.frames[model.getFrameId(TCP_FRAME)].placement.homogeneous
        if model.frames[model.getFrameId(TCP_FRAME)].parentJoint != 7:
            raise SafetyConfigError("the TCP frame must hang on joint 7")
        self.lever_bound_m = self._levers()
        # GJK's warm starts, one per pair: each evaluation starts from the last closest-point
        # vector of its pair (the answer is the same, in fewer iterations).
        n = len(self.names) * len(env)
        self._guess = np.zeros((n, 3))
        # The front's and the check's outputs, overwritten by each call (`mesh_step.front`).
        ms = mesh_step
        self._mats, self._vecs = np.zeros((ms.MATS_ROWS, 7)), np.zeros((ms.VECS_ROWS, 7))
        self._h, self._pts, self._nrm = np.zeros(n), np.zeros((n, 3)), np.zeros((n, 3))
        self._status = np.zeros(n, dtype=np.int64)
        self._h_end, self._h_mid = np.zeros(n), np.zeros(n)
        m, v = self._mats, self._vecs
        self._views = (
            m[ms.MATS_J : ms.MATS_JV0], m[ms.MATS_H : ms.MATS_ROWS], v[ms.VECS_G],
            v[ms.VECS_DQ_NOM], v[ms.VECS_LB], v[ms.VECS_UB],
            m[ms.MATS_JV0 : ms.MATS_JW], m[ms.MATS_JW : ms.MATS_H],
        )  # fmt: skip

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

    def _eval(self, q: np.ndarray, margin: float, activation: float):
        p, env = self.packed, self.env
        h, pts, nrm, status = pairs.barriers_at_q(
            q, self._X, p.pf, p.pi, p.verts, env.kind, env.geom, margin, activation
        )
        if status.max(initial=0) == pairs.TOUCHING:
            self._touching(pairs.joint_placements(q, self._X), status, margin, h, pts, nrm)
        return h, pts, nrm

    def _touching(self, T, status, margin, h, pts, nrm) -> None:
        """Pairs GJK found in contact: depth, witness and normal from coal's EPA (in place)."""
        for f in np.flatnonzero(status == pairs.TOUCHING):
            i, k = divmod(int(f), len(self.env))
            d, pa, n = self._penetration(T, i, k)
            h[f], pts[f], nrm[f] = d - margin, pa, n

    def front(self, q: np.ndarray, u: np.ndarray, params: np.ndarray) -> Front:
        """`Front` at q for the command u, in one compiled call (`mesh_step.front`). Its arrays are
        this object's buffers: valid until the next call (copy what must outlive it)."""
        p, env = self.packed, self.env
        h, pts, nrm, status = self._h, self._pts, self._nrm, self._status
        ok, touching = mesh_step.front(
            q, u, self._X, self._T_j7_tcp, p.pf, p.pi, p.verts, env.kind, env.geom, params,
            self._guess, self._mats, self._vecs, h, pts, nrm, status,
        )  # fmt: skip
        if touching:
            T = pairs.joint_placements(q, self._X)
            self._touching(T, status, params[1], h, pts, nrm)
        J, H, g, dq_nom, lb, ub, Jv0, Jw = self._views
        return Front(J, H, g, dq_nom if ok else None, lb, ub, h, Jv0, Jw, (pts, nrm))

    def rows(self, front: Front, active: np.ndarray) -> np.ndarray:
        pts, nrm = front.aux
        pi = self.packed.pi
        return pairs.witness_rows(pts, nrm, active, len(self.env), pi, front.Jv0, front.Jw)

    def check(
        self,
        q: np.ndarray,
        dq: np.ndarray,
        h: np.ndarray,
        margin: float,
        mid_tol: float,
        normals: np.ndarray,
    ) -> tuple[int, np.ndarray, np.ndarray]:
        """(pairs breaking invariance, h at q + dq, h at q + dq / 2) (`mesh_step.check_step`);
        `normals`: the pairs' normals at q (`Front.aux`); a pair in contact at the end or the
        midpoint has its separating-axis bound along it as its h (a lower bound)."""
        p, env = self.packed, self.env
        h_end, h_mid = self._h_end, self._h_mid
        bad, touching = mesh_step.check_step(
            q, dq, h, self.lever_bound_m, self._X, p.pf, p.pi, p.verts, env.kind, env.geom,
            margin, mid_tol, normals, self._guess, h_end, h_mid,
        )  # fmt: skip
        if touching:  # a pair in contact: its depth from coal, then count again
            h_end = self.at_q(q + dq, margin, 0.0)
            h_mid = self.at_q(q + 0.5 * dq, margin, 0.0)
            floor = np.minimum(h, 0.0)
            bad = int(np.count_nonzero((h_end < floor) | (h_mid < floor - mid_tol)))
        return bad, h_end, h_mid

    def at_q(self, q: np.ndarray, margin: float, activation: float = np.inf) -> np.ndarray:
        return self._eval(q, margin, activation)[0]

    def witnesses(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """d (G, P) [m], witness points on the robot (G, P, 3), normals (G, P, 3) at q."""
        h, pts, nrm = self._eval(np.asarray(q, dtype=float), 0.0, np.inf)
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

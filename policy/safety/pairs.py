r"""The (robot part, obstacle) pairs of the mesh model, compiled (numba): their barriers and
rows (the filter step that uses them: `mesh_step`).

For a robot part A and an obstacle B (a half-space, a box or a cylinder, `primitives`) the
barrier of the pair is

    h(q) = d(A(q), B) - margin,    grad_q h = n^T J_p(q)

with d the Euclidean distance between the two convex sets (negative: the depth of their
penetration), p the witness point on A and n the unit normal along which moving p increases d.
J_p is the Jacobian of the point p fixed to A's link, so grad_q h = n^T Jv0 + (p x n)^T Jw over
the joints before A's link (`kinematics`); for convex sets this is the derivative of d wherever
the witness is unique, and the filter checks every step on the exact geometry anyway.

How d is computed:
- half-space {x : n . x >= offset}: d = min over A of n . x - offset, i.e. n . s_A(-n) - offset
  with s_A the support point of A: exact, inside or out, and p = s_A(-n);
- box, cylinder: `gjk.gjk_distance`, warm-started from the pair's last closest-point vector and
  stopped once it proves the pair beyond `activation` (status FAR); a pair in contact is left
  to coal's EPA (status TOUCHING);
- a broad phase first: d >= sd_B(c) - r for A's bounding sphere (c, r), so pairs whose bound
  is above `activation` are left at that bound (status FAR) and cost no GJK;
- in the check of a step, a pair in contact gets the separating-axis bound along its normal at
  the step's start instead of its depth (`gjk._sat_gap`, status BOUND): a lower bound of d.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from policy.safety.gjk import (
    BOUND,
    BOX,
    CYLINDER,
    EXACT,
    FAR,
    TOUCHING,
    _dot,
    _sat_gap,
    _support,
    gjk_distance,
)
from policy.safety.kernels import BOX as OBS_BOX
from policy.safety.kernels import HALFSPACE as OBS_HALFSPACE
from policy.safety.kernels import _sd, point_row

__all__ = ["BOUND", "EXACT", "FAR", "TOUCHING"]  # the statuses, re-exported for the callers


# Packed parts (`collision.PackedParts`): pf (G, 19) = pose in the joint frame (R row-major,
# t), size (3), bounding-sphere centre in the joint frame (3) and radius; pi (G, 4) = joint,
# kind, first and one-past-last vertex in `verts`.
PF_SIZE, PF_CENTER, PF_RADIUS = 12, 15, 18
PI_JOINT, PI_KIND, PI_V0, PI_V1 = 0, 1, 2, 3


@njit(cache=True)
def joint_placements(q: np.ndarray, X: np.ndarray) -> np.ndarray:
    """(8, 4, 4) joint placements: T_j = T_{j-1} X_j Rz(q_j), X the fixed placements of the
    revolute-z joints (pinocchio's `model.jointPlacements`), T_0 = identity."""
    T = np.zeros((8, 4, 4))
    for a in range(4):
        T[0, a, a] = 1.0
    for j in range(1, 8):
        c, s = np.cos(q[j - 1]), np.sin(q[j - 1])
        for r in range(4):
            # M = T_{j-1} X_j, then the rotation about M's z axis by q_j
            m0 = (
                T[j - 1, r, 0] * X[j, 0, 0]
                + T[j - 1, r, 1] * X[j, 1, 0]
                + T[j - 1, r, 2] * X[j, 2, 0]
            )
            m1 = (
                T[j - 1, r, 0] * X[j, 0, 1]
                + T[j - 1, r, 1] * X[j, 1, 1]
                + T[j - 1, r, 2] * X[j, 2, 1]
            )
            m2 = (
                T[j - 1, r, 0] * X[j, 0, 2]
                + T[j - 1, r, 1] * X[j, 1, 2]
                + T[j - 1, r, 2] * X[j, 2, 2]
            )
            m3 = (
                T[j - 1, r, 0] * X[j, 0, 3]
                + T[j - 1, r, 1] * X[j, 1, 3]
                + T[j - 1, r, 2] * X[j, 2, 3]
                + T[j - 1, r, 3]
            )
            T[j, r, 0] = c * m0 + s * m1
            T[j, r, 1] = -s * m0 + c * m1
            T[j, r, 2] = m2
            T[j, r, 3] = m3
    return T


@njit(cache=True)
def _barriers(
    T: np.ndarray,
    pf: np.ndarray,
    pi: np.ndarray,
    verts: np.ndarray,
    obs_kind: np.ndarray,
    obs_geom: np.ndarray,
    margin: float,
    activation: float,
    h: np.ndarray,
    pts: np.ndarray,
    nrm: np.ndarray,
    status: np.ndarray,
    guess: np.ndarray,
    axes: np.ndarray,
) -> None:
    """Fill h, pts, nrm, status of every pair at the joint placements T.

    `guess` (G * P, 3) or (0, 3): GJK's warm starts per pair, read and updated in place.
    `axes` (G * P, 3) or (0, 3): per pair a unit normal from a nearby configuration (zeros:
    none); a pair GJK finds in contact gets the separating-axis bound along it (status BOUND,
    h a lower bound, not the depth) instead of staying TOUCHING for coal's EPA."""
    G, P = pi.shape[0], obs_kind.shape[0]
    Ra, ta, c = np.empty((3, 3)), np.empty(3), np.empty(3)
    pa, pb = np.empty(3), np.empty(3)
    tmp, dl, d = np.empty(3), np.empty(3), np.empty(3)
    Rb, tb, sb = np.empty((3, 3)), np.empty(3), np.empty(3)
    empty = np.zeros((0, 3))
    no_guess = np.zeros(3)
    ws, lam, idx = np.empty((30, 3)), np.zeros(8), np.zeros(8, dtype=np.int64)
    warm, bounded = guess.shape[0] > 0, axes.shape[0] > 0
    for i in range(G):
        M = T[pi[i, PI_JOINT]]
        for r in range(3):
            c[r] = M[r, 3]
            ta[r] = M[r, 3]
            for a in range(3):
                c[r] += M[r, a] * pf[i, PF_CENTER + a]
                ta[r] += M[r, a] * pf[i, 9 + a]
                Ra[r, a] = M[r, 0] * pf[i, a] + M[r, 1] * pf[i, 3 + a] + M[r, 2] * pf[i, 6 + a]
        kind = pi[i, PI_KIND]
        va = verts[pi[i, PI_V0] : pi[i, PI_V1]]
        sa = pf[i, PF_SIZE : PF_SIZE + 3]
        for k in range(P):
            p = i * P + k
            status[p] = FAR
            lb = _sd(c, obs_kind, obs_geom, k) - pf[i, PF_RADIUS] - margin
            if lb >= activation:
                h[p] = lb
                continue
            if obs_kind[k] == OBS_HALFSPACE:
                for a in range(3):
                    d[a] = -obs_geom[k, 12 + a]
                _support(kind, Ra, ta, sa, va, d, tmp, dl, pa)
                h[p] = -_dot(pa, d) - obs_geom[k, 15] - margin
                for a in range(3):
                    pts[p, a], nrm[p, a] = pa[a], -d[a]
                status[p] = EXACT
                continue
            for r in range(3):
                for a in range(3):
                    Rb[r, a] = obs_geom[k, 3 * r + a]
                tb[r] = obs_geom[k, 9 + r]
                sb[r] = obs_geom[k, 12 + r]
            kb = BOX if obs_kind[k] == OBS_BOX else CYLINDER
            v0 = guess[p] if warm else no_guess
            dist, found = gjk_distance(
                kind, Ra, ta, sa, va, kb, Rb, tb, sb, empty, pa, pb, ws, lam, idx, v0,
                activation + margin,
            )  # fmt: skip
            if found == FAR:  # proved beyond activation: its bound, like the broad phase's
                h[p] = dist - margin
                if warm:
                    for a in range(3):
                        guess[p, a] = ws[29, a]  # GJK's last search direction
                continue
            if found == TOUCHING:
                h[p] = lb
                status[p] = TOUCHING
                if bounded and _dot(axes[p], axes[p]) > 0.25:
                    n = axes[p]
                    h[p] = _sat_gap(
                        kind, Ra, ta, sa, va, kb, Rb, tb, sb, empty, n, pa, pb, tmp, dl, d
                    ) - margin  # fmt: skip
                    for a in range(3):
                        pts[p, a], nrm[p, a] = pa[a], n[a]
                    status[p] = BOUND
                continue
            h[p] = dist - margin
            for a in range(3):
                pts[p, a], nrm[p, a] = pa[a], (pa[a] - pb[a]) / dist
                if warm:
                    guess[p, a] = pa[a] - pb[a]
            status[p] = EXACT


@njit(cache=True)
def barriers(
    T: np.ndarray,
    pf: np.ndarray,
    pi: np.ndarray,
    verts: np.ndarray,
    obs_kind: np.ndarray,
    obs_geom: np.ndarray,
    margin: float,
    activation: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """h (G * P,), witness points (G * P, 3), normals (G * P, 3), status (G * P,) of every
    (part, obstacle) pair at the joint placements T, flat as part * P + obstacle (the
    module docstring; pairs whose broad-phase bound is >= activation stay at that bound)."""
    n = pi.shape[0] * obs_kind.shape[0]
    h, pts, nrm = np.empty(n), np.zeros((n, 3)), np.zeros((n, 3))
    status = np.zeros(n, dtype=np.int64)
    none = np.zeros((0, 3))
    _barriers(
        T, pf, pi, verts, obs_kind, obs_geom, margin, activation, h, pts, nrm, status, none, none
    )
    return h, pts, nrm, status


@njit(cache=True)
def barriers_at_q(
    q: np.ndarray,
    X: np.ndarray,
    pf: np.ndarray,
    pi: np.ndarray,
    verts: np.ndarray,
    obs_kind: np.ndarray,
    obs_geom: np.ndarray,
    margin: float,
    activation: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """`barriers` at the configuration q (forward kinematics included)."""
    return barriers(joint_placements(q, X), pf, pi, verts, obs_kind, obs_geom, margin, activation)


@njit(cache=True)
def witness_rows(
    pts: np.ndarray,
    nrm: np.ndarray,
    flat_pairs: np.ndarray,
    n_obstacles: int,
    pi: np.ndarray,
    Jv0: np.ndarray,
    Jw: np.ndarray,
) -> np.ndarray:
    """A (m, 7): grad_q h of each pair, n^T Jv0 + (p x n)^T Jw over the joints moving its part."""
    m = flat_pairs.shape[0]
    A = np.zeros((m, Jv0.shape[1]))
    for r in range(m):
        f = flat_pairs[r]
        point_row(pts[f], nrm[f], Jv0, Jw, pi[f // n_obstacles, PI_JOINT], A, r)
    return A


@njit(cache=True)
def far_proof(h: np.ndarray, lever: np.ndarray, dq: np.ndarray, n_obstacles: int) -> bool:
    """True when no pair can lose its barrier over the segment q -> q + dq: every pair has
    h > lever_i . |dq| (a point of part i moves at most that far, d is 1-Lipschitz in it)."""
    G, n = lever.shape
    for i in range(G):
        reach = 0.0
        for j in range(n):
            reach += lever[i, j] * abs(dq[j])
        for k in range(n_obstacles):
            if not h[i * n_obstacles + k] > reach:
                return False
    return True

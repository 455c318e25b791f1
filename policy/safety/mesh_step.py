"""The filter step on the mesh model, compiled end to end (numba): its front and its check.

`front` is everything one step's QP needs at q for the command u (kinematics, the objective
H = J^T J + lambda I and g = J^T u, the nominal step, the joint-step bounds, every pair's
barrier), written into the caller's buffers; `check_step` is the exact check of a step at its
end and its midpoint (`SafetyFilter._violations`). The pairs' geometry is `pairs`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from policy.safety.pairs import TOUCHING, _barriers, far_proof, joint_placements


@njit(cache=True)
def _kinematics(q: np.ndarray, X: np.ndarray, T_j7_tcp: np.ndarray):
    """Joint placements T (8, 4, 4), the TCP Jacobian J (6, 7) [v; w] at the TCP in base axes
    (pinocchio's LOCAL_WORLD_ALIGNED), and the world-frame joint Jacobian parts Jv0 (3, 7)
    (velocity of the point at the origin) and Jw (3, 7) (the joint axes)."""
    T = joint_placements(q, X)
    p_tcp = np.empty(3)
    for r in range(3):
        p_tcp[r] = T[7, r, 3]
        for c in range(3):
            p_tcp[r] += T[7, r, c] * T_j7_tcp[c, 3]
    J = np.empty((6, 7))
    Jv0, Jw = np.empty((3, 7)), np.empty((3, 7))
    for j in range(7):
        wx, wy, wz = T[j + 1, 0, 2], T[j + 1, 1, 2], T[j + 1, 2, 2]
        px, py, pz = T[j + 1, 0, 3], T[j + 1, 1, 3], T[j + 1, 2, 3]
        Jw[0, j], Jw[1, j], Jw[2, j] = wx, wy, wz
        Jv0[0, j], Jv0[1, j], Jv0[2, j] = py * wz - pz * wy, pz * wx - px * wz, px * wy - py * wx
        dx, dy, dz = p_tcp[0] - px, p_tcp[1] - py, p_tcp[2] - pz
        J[0, j], J[1, j], J[2, j] = wy * dz - wz * dy, wz * dx - wx * dz, wx * dy - wy * dx
        J[3, j], J[4, j], J[5, j] = wx, wy, wz
    return T, J, Jv0, Jw


@njit(cache=True)
def _cholesky_solve(H: np.ndarray, g: np.ndarray) -> tuple[np.ndarray, bool]:
    """x = H^-1 g for a symmetric positive definite H (False if it is not)."""
    n = H.shape[0]
    L = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            s = H[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            if i == j:
                if not s > 0.0:
                    return np.zeros(n), False
                L[i, i] = np.sqrt(s)
            else:
                L[i, j] = s / L[j, j]
    y = np.empty(n)
    for i in range(n):
        s = g[i]
        for k in range(i):
            s -= L[i, k] * y[k]
        y[i] = s / L[i, i]
    x = np.empty(n)
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]
    return x, True


# The front's outputs, written in place (`front`): mats (19, 7) = J (rows 0-5), Jv0 (6-8), Jw
# (9-11), H (12-18); vecs (4, 7) = g, dq_nom, lb, ub. In place because each array numba returns
# costs ~1 us to box, which at 13 arrays was a tenth of a step.
MATS_J, MATS_JV0, MATS_JW, MATS_H, MATS_ROWS = 0, 6, 9, 12, 19
VECS_G, VECS_DQ_NOM, VECS_LB, VECS_UB, VECS_ROWS = 0, 1, 2, 3, 4


@njit(cache=True)
def front(
    q: np.ndarray,
    u: np.ndarray,
    X: np.ndarray,
    T_j7_tcp: np.ndarray,
    pf: np.ndarray,
    pi: np.ndarray,
    verts: np.ndarray,
    obs_kind: np.ndarray,
    obs_geom: np.ndarray,
    params: np.ndarray,
    guess: np.ndarray,
    mats: np.ndarray,
    vecs: np.ndarray,
    h: np.ndarray,
    pts: np.ndarray,
    nrm: np.ndarray,
    status: np.ndarray,
) -> tuple[bool, int]:
    """Everything the QP of one step needs, at q for the command u (6,): kinematics, the
    objective H = J^T J + lambda I and g = J^T u, the nominal step H^-1 g, the joint-step
    bounds (into mats and vecs, see above), and the barriers of every pair (h, pts, nrm,
    status). params = (damping, margin, activation, max joint step, q_min (7), q_max (7));
    guess: GJK's warm starts (`_barriers`). Returns (H is positive definite, pairs touching)."""
    T, J, Jv0, Jw = _kinematics(q, X, T_j7_tcp)
    lam, margin, activation, step = params[0], params[1], params[2], params[3]
    H = mats[MATS_H:MATS_ROWS]
    g = vecs[VECS_G]
    for j in range(7):
        for r in range(6):
            mats[MATS_J + r, j] = J[r, j]
        for r in range(3):
            mats[MATS_JV0 + r, j] = Jv0[r, j]
            mats[MATS_JW + r, j] = Jw[r, j]
    for i in range(7):
        g[i] = 0.0
        for r in range(6):
            g[i] += J[r, i] * u[r]
        for j in range(7):
            s = 0.0
            for r in range(6):
                s += J[r, i] * J[r, j]
            H[i, j] = s + (lam if i == j else 0.0)
    dq_nom, ok = _cholesky_solve(H, g)
    for j in range(7):
        vecs[VECS_DQ_NOM, j] = dq_nom[j]
        vecs[VECS_LB, j] = min(max(params[4 + j] - q[j], -step), step)
        vecs[VECS_UB, j] = min(max(params[11 + j] - q[j], -step), step)
    none = np.zeros((0, 3))
    _barriers(
        T, pf, pi, verts, obs_kind, obs_geom, margin, activation, h, pts, nrm, status, guess, none
    )
    touching = 0
    for p in range(h.shape[0]):
        touching += status[p] == TOUCHING
    return ok, touching


@njit(cache=True)
def check_step(
    q: np.ndarray,
    dq: np.ndarray,
    h: np.ndarray,
    lever: np.ndarray,
    X: np.ndarray,
    pf: np.ndarray,
    pi: np.ndarray,
    verts: np.ndarray,
    obs_kind: np.ndarray,
    obs_geom: np.ndarray,
    margin: float,
    mid_tol: float,
    normals: np.ndarray,
    guess: np.ndarray,
    h_end: np.ndarray,
    h_mid: np.ndarray,
) -> tuple[int, bool]:
    """The exact check of a step (`SafetyFilter._violations`): h at q + dq and at q + dq / 2
    (pairs whose broad-phase bound is >= 0 left at it), the number of pairs breaking
    invariance (at the end: h_end < min(h, 0); at the midpoint, by more than mid_tol) and
    whether a pair touched without a normal (then the caller measures it with coal). h_end
    and h_mid are written in place. Nothing is evaluated (both are h) when `far_proof` shows
    no pair can be reached.

    A pair in contact at the end or the midpoint (sliding along a surface at zero margin) is
    bounded along its normal at q, `normals` (`_sat_gap`), instead of measured: its h is a
    lower bound, so a pair that passes on it passes, and one that fails asks the re-solve for
    at least what it needs. Only a pair in contact without a normal at q goes to coal."""
    n = h.shape[0]
    P = obs_kind.shape[0]
    if far_proof(h, lever, dq, P):
        h_end[:] = h
        h_mid[:] = h
        return 0, False
    pts, nrm = np.zeros((n, 3)), np.zeros((n, 3))
    st_end, st_mid = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
    qe, qm = q + dq, q + 0.5 * dq
    # The midpoint first: the warm starts are left at the end, where the next step begins.
    _barriers(joint_placements(qm, X), pf, pi, verts, obs_kind, obs_geom, margin, 0.0,
              h_mid, pts, nrm, st_mid, guess, normals)  # fmt: skip
    _barriers(joint_placements(qe, X), pf, pi, verts, obs_kind, obs_geom, margin, 0.0,
              h_end, pts, nrm, st_end, guess, normals)  # fmt: skip
    bad, touching = 0, False
    for p in range(n):
        floor = min(h[p], 0.0)
        end_bad, mid_bad = h_end[p] < floor, h_mid[p] < floor - mid_tol
        touching |= st_end[p] == TOUCHING or st_mid[p] == TOUCHING
        if end_bad or mid_bad:
            bad += 1
    return bad, touching

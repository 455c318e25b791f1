r"""Compiled (numba) inner loops of the filter step: barriers, CBF rows, checks.

The filter's step is a few dozen small array operations on S spheres x P primitives (S <= 80,
P <= 5); as numpy calls each costs microseconds of dispatch for nanoseconds of arithmetic. These
kernels do the same arithmetic in one loop each, compiled once per machine (`cache=True` keeps
the machine code next to this file, or in numba's user cache where that is read-only; the first
call after a change compiles for ~5 s).

Primitives are packed into one float array `geom` (P, 16) and a kind code per row:

    geom[k, 0:9]   R_base_prim, row-major          (box, cylinder)
    geom[k, 9:12]  t_base_prim [m]                 (box, cylinder)
    geom[k, 12:15] half extents [m] (box); radius, half length (cylinder); unit normal (half-space)
    geom[k, 15]    offset [m] (half-space: the safe side is {x : n . x >= offset})

For a sphere (centre c, radius r) and primitive k (see `distance` for the geometry):

    d_k(c) = sd_k(c) - r,    grad_c d_k = unit outward normal at the closest point

and the CBF row of pair (i, k) is  grad_q h = n^T Jv0 + (c_i x n)^T Jw,  masked to the joints
that move sphere i (`kinematics`). `distance.Environment` keeps the vectorised numpy versions of
these formulas as the reference the tests compare against.
"""

from __future__ import annotations

import numpy as np
from numba import njit

HALFSPACE, BOX, CYLINDER = 0, 1, 2
_TINY = 1e-12


@njit(cache=True, inline="always")
def _local(c: np.ndarray, g: np.ndarray, k: int) -> tuple[float, float, float]:
    """p = R^T (c - t) of primitive k."""
    dx, dy, dz = c[0] - g[k, 9], c[1] - g[k, 10], c[2] - g[k, 11]
    return (
        g[k, 0] * dx + g[k, 3] * dy + g[k, 6] * dz,
        g[k, 1] * dx + g[k, 4] * dy + g[k, 7] * dz,
        g[k, 2] * dx + g[k, 5] * dy + g[k, 8] * dz,
    )


@njit(cache=True, inline="always")
def _sd(c: np.ndarray, kind: np.ndarray, g: np.ndarray, k: int) -> float:
    """Signed distance of the point c to primitive k."""
    if kind[k] == HALFSPACE:
        return c[0] * g[k, 12] + c[1] * g[k, 13] + c[2] * g[k, 14] - g[k, 15]
    px, py, pz = _local(c, g, k)
    if kind[k] == BOX:
        qx, qy, qz = abs(px) - g[k, 12], abs(py) - g[k, 13], abs(pz) - g[k, 14]
        ox, oy, oz = max(qx, 0.0), max(qy, 0.0), max(qz, 0.0)
        return np.sqrt(ox * ox + oy * oy + oz * oz) + min(max(qx, max(qy, qz)), 0.0)
    qr = np.sqrt(px * px + py * py) - g[k, 12]
    qz = abs(pz) - g[k, 13]
    orr, oz = max(qr, 0.0), max(qz, 0.0)
    return np.sqrt(orr * orr + oz * oz) + min(max(qr, qz), 0.0)


@njit(cache=True)
def barriers(
    centers: np.ndarray, radii: np.ndarray, kind: np.ndarray, geom: np.ndarray, margin: float
) -> np.ndarray:
    """h (S * P,) [m], flat over (sphere, primitive): d(sphere, primitive) - margin."""
    S, P = centers.shape[0], kind.shape[0]
    h = np.empty(S * P)
    for i in range(S):
        c = centers[i]
        for k in range(P):
            h[i * P + k] = _sd(c, kind, geom, k) - radii[i] - margin
    return h


@njit(cache=True)
def sphere_centers(T: np.ndarray, c_joint: np.ndarray, joint: np.ndarray) -> np.ndarray:
    """(S, 3) centres in the base frame: T[joint[i]] (joint placements, (J, 4, 4)) @ c_joint[i]."""
    S = c_joint.shape[0]
    out = np.empty((S, 3))
    for i in range(S):
        M = T[joint[i]]
        x, y, z = c_joint[i, 0], c_joint[i, 1], c_joint[i, 2]
        for a in range(3):
            out[i, a] = M[a, 0] * x + M[a, 1] * y + M[a, 2] * z + M[a, 3]
    return out


@njit(cache=True, inline="always")
def _sign(x: float) -> float:
    return 1.0 if x >= 0.0 else -1.0


@njit(cache=True)
def _gradient(c: np.ndarray, kind: np.ndarray, g: np.ndarray, k: int, out: np.ndarray) -> None:
    """out (3,) = grad_c sd_k(c): the unit outward normal (a unit sub-gradient inside)."""
    if kind[k] == HALFSPACE:
        out[0], out[1], out[2] = g[k, 12], g[k, 13], g[k, 14]
        return
    px, py, pz = _local(c, g, k)
    rho = 0.0
    if kind[k] == BOX:
        q0, q1, q2 = abs(px) - g[k, 12], abs(py) - g[k, 13], abs(pz) - g[k, 14]
        s0, s1, s2 = _sign(px), _sign(py), _sign(pz)
    else:
        rho = np.sqrt(px * px + py * py)
        q0, q1, q2 = rho - g[k, 12], abs(pz) - g[k, 13], -np.inf
        s0, s1, s2 = 1.0, _sign(pz), 1.0
    o0, o1, o2 = max(q0, 0.0), max(q1, 0.0), max(q2, 0.0)
    outside = np.sqrt(o0 * o0 + o1 * o1 + o2 * o2)
    if outside > _TINY:
        l0, l1, l2 = o0 / outside, o1 / outside, o2 / outside
    else:  # inside: the face(s) of the largest q; ties (inside corners) share a unit vector
        m = max(q0, max(q1, q2))
        l0 = 1.0 if q0 >= m else 0.0
        l1 = 1.0 if q1 >= m else 0.0
        l2 = 1.0 if q2 >= m else 0.0
        norm = np.sqrt(l0 + l1 + l2)
        l0, l1, l2 = l0 / norm, l1 / norm, l2 / norm
    l0, l1, l2 = s0 * l0, s1 * l1, s2 * l2
    if kind[k] == CYLINDER:  # (radial, axial) -> local xyz
        if rho > _TINY:
            ex, ey = px / rho, py / rho
        else:
            ex, ey = 1.0, 0.0
        l0, l1, l2 = l0 * ex, l0 * ey, l1
    for a in range(3):
        out[a] = g[k, 3 * a] * l0 + g[k, 3 * a + 1] * l1 + g[k, 3 * a + 2] * l2


@njit(cache=True)
def gradients(
    centers: np.ndarray, flat_pairs: np.ndarray, kind: np.ndarray, geom: np.ndarray
) -> np.ndarray:
    """(m, 3) grad_c d of the pairs `flat_pairs` (indices into the flattened (S, P))."""
    P = kind.shape[0]
    out = np.empty((flat_pairs.shape[0], 3))
    for r in range(flat_pairs.shape[0]):
        _gradient(centers[flat_pairs[r] // P], kind, geom, flat_pairs[r] % P, out[r])
    return out


@njit(cache=True)
def cbf_rows(
    centers: np.ndarray,
    flat_pairs: np.ndarray,
    kind: np.ndarray,
    geom: np.ndarray,
    Jv0: np.ndarray,
    Jw: np.ndarray,
    sphere_joint: np.ndarray,
) -> np.ndarray:
    """A (m, 7): grad_q h of each pair, n^T Jv0 + (c x n)^T Jw over the joints moving sphere i."""
    P = kind.shape[0]
    m = flat_pairs.shape[0]
    A = np.zeros((m, Jv0.shape[1]))
    n = np.empty(3)
    for r in range(m):
        i = flat_pairs[r] // P
        c = centers[i]
        _gradient(c, kind, geom, flat_pairs[r] % P, n)
        point_row(c, n, Jv0, Jw, sphere_joint[i], A, r)
    return A


@njit(cache=True, inline="always")
def point_row(
    c: np.ndarray,
    n: np.ndarray,
    Jv0: np.ndarray,
    Jw: np.ndarray,
    n_joints: int,
    A: np.ndarray,
    r: int,
) -> None:
    """A[r, :n_joints] = n^T J_c for the point c moved by the first n_joints joints:
    n^T Jv0 + (c x n)^T Jw (the velocity of c per unit joint rate is v0_j + w_j x c)."""
    cx = c[1] * n[2] - c[2] * n[1]
    cy = c[2] * n[0] - c[0] * n[2]
    cz = c[0] * n[1] - c[1] * n[0]
    for j in range(n_joints):
        A[r, j] = (
            n[0] * Jv0[0, j]
            + n[1] * Jv0[1, j]
            + n[2] * Jv0[2, j]
            + cx * Jw[0, j]
            + cy * Jw[1, j]
            + cz * Jw[2, j]
        )


@njit(cache=True)
def select_active(h: np.ndarray, activation: float, max_rows: int) -> np.ndarray:
    """Sorted flat indices of the pairs with h < activation, the `max_rows` smallest if more."""
    n = 0
    for p in range(h.shape[0]):
        n += h[p] < activation
    idx = np.empty(n, dtype=np.int64)
    n = 0
    for p in range(h.shape[0]):
        if h[p] < activation:
            idx[n] = p
            n += 1
    if n <= max_rows:
        return idx
    keep = idx[np.argsort(h[idx], kind="mergesort")[:max_rows]]
    return np.sort(keep)


@njit(cache=True)
def feasible(
    dq: np.ndarray, A: np.ndarray, lower: np.ndarray, lb: np.ndarray, ub: np.ndarray, tol: float
) -> bool:
    """lb - tol <= dq <= ub + tol and A dq >= lower - tol (tol = 0: exactly)."""
    n = dq.shape[0]
    for j in range(n):
        if not (dq[j] >= lb[j] - tol and dq[j] <= ub[j] + tol):  # NaN fails too
            return False
    for r in range(A.shape[0]):
        s = 0.0
        for j in range(n):
            s += A[r, j] * dq[j]
        if not s >= lower[r] - tol:
            return False
    return True


@njit(cache=True)
def invariance_proved(
    h: np.ndarray,
    n_prims: int,
    lever: np.ndarray,
    lever_max: np.ndarray,
    dq: np.ndarray,
    active: np.ndarray,
    A: np.ndarray,
    lower: np.ndarray,
    one_minus_gamma: float,
) -> bool:
    """True when bounds prove h(q + dq) >= min(h(q), 0) for every pair (`SafetyFilter`).

    Pairs outside the QP: a centre moves at most lever_i . |dq| and h is 1-Lipschitz, so
    h > lever_i . |dq| suffices. QP rows: the linearisation's position error is at most
    1/2 (sum |dq|)^2 max lever_i and h is convex, so (A dq - lower) + (1 - gamma) h > that error
    suffices.
    """
    S, n = lever.shape
    abs_dq = np.abs(dq)
    l1 = abs_dq.sum()
    is_row = np.zeros(h.shape[0], dtype=np.bool_)
    for r in range(active.shape[0]):
        p = active[r]
        is_row[p] = True
        s = 0.0
        for j in range(n):
            s += A[r, j] * dq[j]
        if not (s - lower[r]) + one_minus_gamma * h[p] > 0.5 * l1 * l1 * lever_max[p // n_prims]:
            return False
    for i in range(S):
        reach = 0.0
        for j in range(n):
            reach += lever[i, j] * abs_dq[j]
        for k in range(n_prims):
            p = i * n_prims + k
            if not is_row[p] and not h[p] > reach:
                return False
    return True


@njit(cache=True)
def squared_norms(q: np.ndarray, u: np.ndarray) -> tuple[float, float, float]:
    """|q|^2, |u[:3]|^2, |u[3:6]|^2: finite iff every entry is (an overflow is oversized)."""
    q2, t2, r2 = 0.0, 0.0, 0.0
    for v in q:
        q2 += v * v
    for a in range(3):
        t2 += u[a] * u[a]
        r2 += u[3 + a] * u[3 + a]
    return q2, t2, r2


@njit(cache=True)
def summary(
    J: np.ndarray,
    dq: np.ndarray,
    dq_nom: np.ndarray,
    h: np.ndarray,
    active: np.ndarray,
    A: np.ndarray,
    lower: np.ndarray,
    n_prims: int,
    binding_tol: float,
):
    """A step's result in one pass: J dq, J dq_nom, |dq - dq_nom|, min h, the active pairs
    (robot part, primitive), their h and whether each row binds (A dq - lower <= tol)."""
    ee, ee_nom = J @ dq, J @ dq_nom
    gap = 0.0
    for j in range(dq.shape[0]):
        gap += (dq[j] - dq_nom[j]) ** 2
    h_min = np.inf
    for p in range(h.shape[0]):
        h_min = min(h_min, h[p])
    m = active.shape[0]
    parts, prims = np.empty(m, dtype=np.int64), np.empty(m, dtype=np.int64)
    h_act, binding = np.empty(m), np.zeros(m, dtype=np.bool_)
    for r in range(m):
        parts[r], prims[r] = active[r] // n_prims, active[r] % n_prims
        h_act[r] = h[active[r]]
        if r < A.shape[0]:
            s = 0.0
            for j in range(dq.shape[0]):
                s += A[r, j] * dq[j]
            binding[r] = s - lower[r] <= binding_tol
    return ee, ee_nom, np.sqrt(gap), h_min, parts, prims, h_act, binding

r"""Exact distances between the robot's collision parts and the obstacles (compiled, numba).

For a robot part A (a convex hull, a box or a cylinder, `collision`) and an obstacle B (a
half-space, a box or a cylinder, `primitives`), the barrier of the pair is

    h(q) = d(A(q), B) - margin,    grad_q h = n^T J_p(q)

with d the Euclidean distance between the two convex sets (negative: the depth of their
penetration), p the witness point on A and n the unit normal along which moving p increases d.
J_p is the Jacobian of the point p fixed to A's link, so grad_q h = n^T Jv0 + (p x n)^T Jw over
the joints before A's link (`kinematics`); for convex sets this is the derivative of d wherever
the witness is unique, and the filter checks every step on the exact geometry anyway.

How d is computed:
- half-space {x : n . x >= offset}: d = min over A of n . x - offset, i.e. n . s_A(-n) - offset
  with s_A the support point of A: exact, inside or out, and p = s_A(-n);
- box, cylinder: GJK (Gilbert-Johnson-Keerthi) on the Minkowski difference A - B with the
  support maps of both shapes, run until its upper and lower bounds on d meet within 1e-8 m
  (the returned distance is GJK's lower bound v . w / |v|, never above the true distance).
  When A and B intersect (or are closer than `TOUCH_M`), GJK reports it and the caller
  computes the depth with coal's EPA (`barriers.MeshBarriers`): that happens only when the
  arm already is inside an obstacle. GJK starts from the pair's last closest-point vector (a
  warm start) and stops once its lower bound passes `activation` (status FAR).
- a broad phase first: d >= sd_B(c) - r for A's bounding sphere (c, r), so pairs whose bound
  is above `activation` are left at that bound (status FAR) and cost no GJK.
- in the check of a step, a pair in contact gets the separating-axis bound along its normal at
  the step's start instead of its depth (`_sat_gap`, status BOUND): a lower bound of d.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from policy.safety.kernels import BOX as OBS_BOX
from policy.safety.kernels import HALFSPACE as OBS_HALFSPACE
from policy.safety.kernels import _sd, point_row

FAR, EXACT, TOUCHING, BOUND = 0, 1, 2, 3
CONVEX, BOX, CYLINDER = 0, 1, 2
TOUCH_M = 1e-7
_MAX_ITER = 128
_GAP_M = 1e-8  # GJK stops when its upper and lower bounds on d are this close
_TINY = 1e-30


@njit(cache=True, inline="always")
def _dot(a: np.ndarray, b: np.ndarray) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True)
def _local_support(kind: int, size: np.ndarray, verts: np.ndarray, d: np.ndarray, out: np.ndarray):
    """Support point (local frame) of a convex hull / box / cylinder (axis z) in direction d."""
    if kind == CONVEX:
        best, arg = -np.inf, 0
        for v in range(verts.shape[0]):
            s = verts[v, 0] * d[0] + verts[v, 1] * d[1] + verts[v, 2] * d[2]
            if s > best:
                best, arg = s, v
        out[0], out[1], out[2] = verts[arg, 0], verts[arg, 1], verts[arg, 2]
    elif kind == BOX:
        for a in range(3):
            out[a] = size[a] if d[a] >= 0.0 else -size[a]
    else:
        rho = np.sqrt(d[0] * d[0] + d[1] * d[1])
        if rho > 1e-300:
            out[0], out[1] = size[0] * d[0] / rho, size[0] * d[1] / rho
        else:
            out[0], out[1] = 0.0, 0.0
        out[2] = size[1] if d[2] >= 0.0 else -size[1]


@njit(cache=True)
def _support(
    kind: int,
    R: np.ndarray,
    t: np.ndarray,
    size: np.ndarray,
    verts: np.ndarray,
    d: np.ndarray,
    tmp: np.ndarray,
    dl: np.ndarray,
    out: np.ndarray,
) -> None:
    """World support point of a shape posed at (R, t) in world direction d."""
    for a in range(3):
        dl[a] = R[0, a] * d[0] + R[1, a] * d[1] + R[2, a] * d[2]
    _local_support(kind, size, verts, dl, tmp)
    for a in range(3):
        out[a] = R[a, 0] * tmp[0] + R[a, 1] * tmp[1] + R[a, 2] * tmp[2] + t[a]


@njit(cache=True, inline="always")
def _seg_t(ax, ay, az, bx, by, bz) -> float:
    """Parameter of the point of segment ab closest to the origin (unclamped)."""
    ux, uy, uz = bx - ax, by - ay, bz - az
    den = ux * ux + uy * uy + uz * uz
    return -(ax * ux + ay * uy + az * uz) / den if den > _TINY else 0.0


@njit(cache=True)
def _closest_segment(W: np.ndarray, i0: int, i1: int, lam: np.ndarray, idx: np.ndarray) -> int:
    """Closest point to the origin on segment W[i0]W[i1]: the used vertices into idx, their
    barycentric weights into lam; returns how many."""
    t = _seg_t(W[i0, 0], W[i0, 1], W[i0, 2], W[i1, 0], W[i1, 1], W[i1, 2])
    if t <= 0.0:
        idx[0], lam[0] = i0, 1.0
        return 1
    if t >= 1.0:
        idx[0], lam[0] = i1, 1.0
        return 1
    idx[0], idx[1], lam[0], lam[1] = i0, i1, 1.0 - t, t
    return 2


@njit(cache=True)
def _closest_triangle(
    W: np.ndarray, i0: int, i1: int, i2: int, lam: np.ndarray, idx: np.ndarray
) -> int:
    """Closest point to the origin on triangle (W[i0], W[i1], W[i2]) (Ericson, 5.1.5)."""
    ax, ay, az = W[i0, 0], W[i0, 1], W[i0, 2]
    bx, by, bz = W[i1, 0], W[i1, 1], W[i1, 2]
    cx, cy, cz = W[i2, 0], W[i2, 1], W[i2, 2]
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    d1 = -(abx * ax + aby * ay + abz * az)
    d2 = -(acx * ax + acy * ay + acz * az)
    if d1 <= 0.0 and d2 <= 0.0:
        idx[0], lam[0] = i0, 1.0
        return 1
    d3 = -(abx * bx + aby * by + abz * bz)
    d4 = -(acx * bx + acy * by + acz * bz)
    if d3 >= 0.0 and d4 <= d3:
        idx[0], lam[0] = i1, 1.0
        return 1
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        idx[0], idx[1], lam[0], lam[1] = i0, i1, 1.0 - v, v
        return 2
    d5 = -(abx * cx + aby * cy + abz * cz)
    d6 = -(acx * cx + acy * cy + acz * cz)
    if d6 >= 0.0 and d5 <= d6:
        idx[0], lam[0] = i2, 1.0
        return 1
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        idx[0], idx[1], lam[0], lam[1] = i0, i2, 1.0 - w, w
        return 2
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        idx[0], idx[1], lam[0], lam[1] = i1, i2, 1.0 - w, w
        return 2
    den = va + vb + vc
    if den > _TINY:
        v, w = vb / den, vc / den
        idx[0], idx[1], idx[2] = i0, i1, i2
        lam[0], lam[1], lam[2] = 1.0 - v - w, v, w
        return 3
    # A degenerate (flat) triangle: the closest of its three edges.
    best, n_best = np.inf, 0
    l0, l1, j0, j1 = 0.0, 0.0, 0, 0
    for e in range(3):
        ia, ib = (i0, i1) if e == 0 else ((i0, i2) if e == 1 else (i1, i2))
        t = min(max(_seg_t(W[ia, 0], W[ia, 1], W[ia, 2], W[ib, 0], W[ib, 1], W[ib, 2]), 0.0), 1.0)
        px = W[ia, 0] + t * (W[ib, 0] - W[ia, 0])
        py = W[ia, 1] + t * (W[ib, 1] - W[ia, 1])
        pz = W[ia, 2] + t * (W[ib, 2] - W[ia, 2])
        dd = px * px + py * py + pz * pz
        if dd < best:
            best, l0, l1, j0, j1 = dd, 1.0 - t, t, ia, ib
            n_best = 2
    idx[0], idx[1], lam[0], lam[1] = j0, j1, l0, l1
    return n_best


@njit(cache=True, inline="always")
def _outside(W: np.ndarray, a: int, b: int, c: int, d: int) -> bool:
    """Whether the origin is on the other side of plane abc than d (or the tetra is flat)."""
    ux, uy, uz = W[b, 0] - W[a, 0], W[b, 1] - W[a, 1], W[b, 2] - W[a, 2]
    vx, vy, vz = W[c, 0] - W[a, 0], W[c, 1] - W[a, 1], W[c, 2] - W[a, 2]
    nx, ny, nz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    sp = -(nx * W[a, 0] + ny * W[a, 1] + nz * W[a, 2])
    wx, wy, wz = W[d, 0] - W[a, 0], W[d, 1] - W[a, 1], W[d, 2] - W[a, 2]
    sd = nx * wx + ny * wy + nz * wz
    if sd * sd <= 1e-24 * (nx * nx + ny * ny + nz * nz) * (wx * wx + wy * wy + wz * wz):
        return True
    return sp * sd < 0.0


@njit(cache=True)
def _closest_tetra(W: np.ndarray, lam: np.ndarray, idx: np.ndarray, tl, ti) -> int:
    """Closest point on tetrahedron W[0..3]; 4 (origin inside) or the reduced simplex size."""
    best, n_best = np.inf, 4
    for f in range(4):
        if f == 0:
            a, b, c, d = 0, 1, 2, 3
        elif f == 1:
            a, b, c, d = 0, 1, 3, 2
        elif f == 2:
            a, b, c, d = 0, 2, 3, 1
        else:
            a, b, c, d = 1, 2, 3, 0
        if not _outside(W, a, b, c, d):
            continue
        n = _closest_triangle(W, a, b, c, tl, ti)
        px = py = pz = 0.0
        for r in range(n):
            px += tl[r] * W[ti[r], 0]
            py += tl[r] * W[ti[r], 1]
            pz += tl[r] * W[ti[r], 2]
        dd = px * px + py * py + pz * pz
        if dd < best:
            best, n_best = dd, n
            for r in range(n):
                lam[r], idx[r] = tl[r], ti[r]
    return n_best


@njit(cache=True)
def gjk_distance(
    ka: int,
    Ra: np.ndarray,
    ta: np.ndarray,
    sa: np.ndarray,
    va: np.ndarray,
    kb: int,
    Rb: np.ndarray,
    tb: np.ndarray,
    sb: np.ndarray,
    vb: np.ndarray,
    pa: np.ndarray,
    pb: np.ndarray,
    ws: np.ndarray,
    lam: np.ndarray,
    idx: np.ndarray,
    v0: np.ndarray,
    stop_above: float,
) -> tuple[float, int]:
    """(distance, EXACT) between shapes A and B (witness points into pa, pb); (a lower bound
    >= stop_above, FAR) as soon as GJK proves the distance is at least `stop_above`; (-1.0,
    TOUCHING) when they intersect or are closer than TOUCH_M. pa, pb are set only for EXACT.
    `ws` (30, 3), `lam` (8,), `idx` (8,) int64 are scratch space. `v0` (3,): the first search
    direction (a warm start, e.g. pa - pb of the pair at a nearby configuration), or zeros:
    from B's centre to A's; the answer does not depend on it (the bounds meet within
    _GAP_M), the iterations do. Every iteration's v . w / |v| is a lower bound (the gap along
    v), the first one's included, so a far pair with a good v0 costs two support calls."""
    W, A, B = ws[0:4], ws[4:8], ws[8:12]
    W2, A2, B2 = ws[12:16], ws[16:20], ws[20:24]
    tmp, dl, d, sup_a, sup_b, v = ws[24], ws[25], ws[26], ws[27], ws[28], ws[29]
    tl, ti = lam[4:8], idx[4:8]
    warm = v0[0] * v0[0] + v0[1] * v0[1] + v0[2] * v0[2] > 1e-24
    for a in range(3):
        v[a] = v0[a] if warm else ta[a] - tb[a]
    if v[0] * v[0] + v[1] * v[1] + v[2] * v[2] < 1e-24:
        v[0] = 1.0
    n = 0
    lower = 0.0
    for it in range(_MAX_ITER):
        vv = v[0] * v[0] + v[1] * v[1] + v[2] * v[2]
        if it > 0 and vv < TOUCH_M * TOUCH_M:
            return -1.0, TOUCHING
        for a in range(3):
            d[a] = -v[a]
        _support(ka, Ra, ta, sa, va, d, tmp, dl, sup_a)
        _support(kb, Rb, tb, sb, vb, v, tmp, dl, sup_b)
        wx, wy, wz = sup_a[0] - sup_b[0], sup_a[1] - sup_b[1], sup_a[2] - sup_b[2]
        vw = v[0] * wx + v[1] * wy + v[2] * wz
        norm = np.sqrt(vv)
        if vw > 0.0:
            lower = max(lower, vw / norm)
            if lower >= stop_above:
                return lower, FAR
        if it > 0:
            if norm - lower <= _GAP_M:
                break
            duplicate = False
            for r in range(n):
                dx, dy, dz = W[r, 0] - wx, W[r, 1] - wy, W[r, 2] - wz
                if dx * dx + dy * dy + dz * dz < 1e-28:
                    duplicate = True
            if duplicate:
                break
        W[n, 0], W[n, 1], W[n, 2] = wx, wy, wz
        for a in range(3):
            A[n, a], B[n, a] = sup_a[a], sup_b[a]
        n += 1
        if n == 1:
            m = 1
            idx[0], lam[0] = 0, 1.0
        elif n == 2:
            m = _closest_segment(W, 0, 1, lam, idx)
        elif n == 3:
            m = _closest_triangle(W, 0, 1, 2, lam, idx)
        else:
            m = _closest_tetra(W, lam, idx, tl, ti)
            if m == 4:
                return -1.0, TOUCHING
        for r in range(n):
            for a in range(3):
                W2[r, a], A2[r, a], B2[r, a] = W[r, a], A[r, a], B[r, a]
        v[0] = v[1] = v[2] = 0.0
        for r in range(m):
            for a in range(3):
                W[r, a], A[r, a], B[r, a] = W2[idx[r], a], A2[idx[r], a], B2[idx[r], a]
                v[a] += lam[r] * W[r, a]
        n = m
    if lower < TOUCH_M:
        return -1.0, TOUCHING
    pa[:] = 0.0
    pb[:] = 0.0
    for r in range(n):
        for a in range(3):
            pa[a] += lam[r] * A[r, a]
            pb[a] += lam[r] * B[r, a]
    return lower, EXACT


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
def _sat_gap(
    kind: int,
    Ra: np.ndarray,
    ta: np.ndarray,
    sa: np.ndarray,
    va: np.ndarray,
    kb: int,
    Rb: np.ndarray,
    tb: np.ndarray,
    sb: np.ndarray,
    vb: np.ndarray,
    n: np.ndarray,
    pa: np.ndarray,
    pb: np.ndarray,
    tmp: np.ndarray,
    dl: np.ndarray,
    d: np.ndarray,
) -> float:
    """The separation of A from B along the unit axis n: min over A of n . x minus max over B
    of n . y (A's deepest point along -n into pa). A lower bound on their signed distance for
    any n, inside or out (a separating-axis bound): the overlap of two convex sets along any
    axis is at least their penetration depth, and their gap along it at most their distance."""
    for a in range(3):
        d[a] = -n[a]
    _support(kind, Ra, ta, sa, va, d, tmp, dl, pa)
    _support(kb, Rb, tb, sb, vb, n, tmp, dl, pb)
    return _dot(n, pa) - _dot(n, pb)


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


# -- the filter's step on the mesh model, compiled end to end -----------------------------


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

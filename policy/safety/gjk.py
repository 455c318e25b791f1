r"""Exact distances between two convex shapes (compiled, numba): GJK and a separating axis.

The shapes are the robot's collision parts (a convex hull, a box or a cylinder, `collision`)
and the obstacles (a box or a cylinder, `primitives`), each given by its support map in its
pose. `gjk_distance` runs GJK (Gilbert-Johnson-Keerthi) on the Minkowski difference A - B until
its upper and lower bounds on the distance meet within 1e-8 m and returns the lower bound
v . w / |v|, never above the true distance. When A and B intersect (or are closer than
`TOUCH_M`) it says so and the caller takes the depth from coal's EPA (`barriers.MeshBarriers`),
which happens only when the arm already is inside an obstacle. It starts from a given direction
(the pair's last closest-point vector: a warm start) and stops as soon as its lower bound
passes a threshold (a pair beyond the activation distance costs two support calls).
`_sat_gap` is the separating-axis bound along a given axis: a lower bound of the signed
distance, inside or out. The pairs, their barriers and rows are `pairs`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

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

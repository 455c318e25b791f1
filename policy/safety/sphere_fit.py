"""Offline fit: spheres that make a published model cover the URDF's collision meshes.

The published models (cuRobo, OSCBF) leave parts of example-robot-data's collision meshes
uncovered by several centimetres (`tests/policy/test_safety_spheres.py` measures it). This
module adds, per link, the fewest spheres (greedy set cover) such that every sampled point of
the link's collision mesh lies in some sphere. Each added sphere is centred inside the mesh's
convex hull (the meshes are convex up to numerics) at depth d and has radius d + overshoot,
so it pokes out of the mesh by at most `overshoot_m`; a point counts as covered within
`tolerance_m` of a sphere (the filter's `margin_m` should be at least that tolerance for the
meshes themselves, not only the spheres, to keep out of the obstacles).

Covering the surface suffices: a convex obstacle that meets a convex link meets its surface.
Run `python -m policy.safety.sphere_fit` to print the table stored in `sphere_data`;
trimesh is needed only here (never on the control path).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from policy.safety.panda import panda_description_dir
from policy.safety.sphere_data import CUROBO_SPHERES, SphereTable

MESH_OF_LINK: dict[str, str] = {**{f"panda_link{i}": f"link{i}" for i in range(1, 8)}}
MESH_OF_LINK["panda_hand"] = "hand"


def collision_hull(link: str) -> Any:
    """The convex hull (trimesh) of a link's collision mesh, in the link frame."""
    import trimesh

    path = panda_description_dir() / "meshes" / "collision" / f"{MESH_OF_LINK[link]}.stl"
    mesh: Any = trimesh.load(path)
    return mesh.convex_hull


def surface_points(hull: Any, count: int, seed: int) -> np.ndarray:
    import trimesh

    pts = trimesh.sample.sample_surface_even(hull, count, seed=seed)[0]
    return np.vstack((np.asarray(hull.vertices), pts))


def coverage_gap_m(points: np.ndarray, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """(N,) distance by which each point lies outside the union of spheres (<= 0: covered)."""
    d = np.linalg.norm(points[:, None, :] - centers[None], axis=-1) - radii[None]
    return d.min(axis=1)


def fit_link(
    link: str,
    base: SphereTable = CUROBO_SPHERES,
    *,
    overshoot_m: float = 0.02,
    tolerance_m: float = 0.005,
    grid_m: float = 0.008,
    samples: int = 6000,
    seed: int = 0,
) -> list[tuple[tuple[float, float, float], float]]:
    """Extra spheres for `link` so that `base[link]` + extras cover its collision mesh."""
    hull = collision_hull(link)
    pts = surface_points(hull, samples, seed)
    normals = np.asarray(hull.face_normals)
    offsets = np.einsum("fi,fi->f", normals, np.asarray(hull.triangles_center))
    lo, hi = hull.bounds
    axes = [np.arange(lo[i] + grid_m / 2, hi[i], grid_m) for i in range(3)]
    cand = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    depth = (offsets[None] - cand @ normals.T).min(axis=1)  # inscribed distance (convex hull)
    cand, depth = cand[depth > grid_m / 2], depth[depth > grid_m / 2]
    radius = depth + overshoot_m
    c0 = np.array([c for c, _ in base.get(link, ())]).reshape(-1, 3)
    r0 = np.array([r for _, r in base.get(link, ())])
    uncovered = coverage_gap_m(pts, c0, r0) > tolerance_m if len(r0) else np.ones(len(pts), bool)
    covers = np.linalg.norm(cand[:, None] - pts[None], axis=-1) <= radius[:, None] + tolerance_m
    extra: list[tuple[tuple[float, float, float], float]] = []
    while uncovered.any():
        gain = covers[:, uncovered].sum(axis=1)
        best = int(np.argmax(gain))
        if gain[best] == 0:
            break
        # Rounded to 0.1 mm for the stored table; the radius grows to absorb the rounding.
        c = (
            round(float(cand[best][0]), 4),
            round(float(cand[best][1]), 4),
            round(float(cand[best][2]), 4),
        )
        extra.append((c, math.ceil((float(radius[best]) + 1e-4) * 1e4) / 1e4))
        uncovered &= ~covers[best]
    return extra


def fit_all() -> SphereTable:
    return {link: tuple(fit_link(link)) for link in MESH_OF_LINK}


if __name__ == "__main__":  # pragma: no cover - offline generator
    table = fit_all()
    print("COVERING_EXTRA_SPHERES: SphereTable = {")
    for link, rows in table.items():
        print(f'    "{link}": (')
        for c, r in rows:
            print(f"        ({c!r}, {r!r}),")
        print("    ),")
    print("}")

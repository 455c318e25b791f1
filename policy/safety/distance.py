"""Signed distance between collision spheres and the environment primitives, with gradients.

For a sphere (centre c, radius r) and a convex primitive P, `d(c) = sd_P(c) - r`, where `sd_P`
is the signed distance of the point c to P (positive outside, negative inside; for a half-space
the safe side counts as outside). `grad_c d` is the unit outward normal at the closest point:
exact and continuous outside P (the Euclidean distance to a convex set is C^1 there), a
sub-gradient inside. Every function is 1-Lipschitz in c, which `SafetyFilter` relies on to
drop far pairs safely.

All arrays are vectorised over S spheres x P primitives of one kind; `Environment` stacks the
kinds in a fixed column order (half-spaces, boxes, cylinders) and keeps their names.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from policy.safety import kernels
from policy.safety.errors import SafetyConfigError
from policy.safety.primitives import Box, Cylinder, HalfSpace, Primitive

_TINY = 1e-12


def halfspace_distance(
    centers_m: np.ndarray, radii_m: np.ndarray, normals: np.ndarray, offsets_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """d (S, H) and grad (S, H, 3) for half-spaces {x : n . x >= offset}."""
    d = centers_m @ normals.T - offsets_m[None, :] - radii_m[:, None]
    return d, np.broadcast_to(normals[None], (len(centers_m), *normals.shape))


def _sign(x: np.ndarray) -> np.ndarray:
    return np.where(x >= 0.0, 1.0, -1.0)


def _from_local_box_sdf(qv: np.ndarray, sgn: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance and local gradient from q = |p| - half_extents (..., k) and sign(p)."""
    qpos = np.maximum(qv, 0.0)
    outside = np.sqrt((qpos * qpos).sum(-1))
    inside = qv.max(-1)
    is_out = outside > _TINY
    sd = np.where(is_out, outside, inside)
    g_out = qpos / np.maximum(outside, _TINY)[..., None]
    g_in = (qv >= inside[..., None]).astype(float)
    g_in /= np.sqrt(g_in.sum(-1))[..., None]  # ties (inside corners): a unit sub-gradient
    return sd, sgn * np.where(is_out[..., None], g_out, g_in)


def box_distance(
    centers_m: np.ndarray,
    radii_m: np.ndarray,
    R_base_box: np.ndarray,
    t_base_box_m: np.ndarray,
    half_extents_m: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """d (S, B) and grad (S, B, 3) for oriented boxes (R (B,3,3), t (B,3), half extents (B,3))."""
    p_box = np.einsum("sbj,bji->sbi", centers_m[:, None, :] - t_base_box_m[None], R_base_box)
    sd, g_box = _from_local_box_sdf(np.abs(p_box) - half_extents_m[None], _sign(p_box))
    return sd - radii_m[:, None], np.einsum("bij,sbj->sbi", R_base_box, g_box)


def cylinder_distance(
    centers_m: np.ndarray,
    radii_m: np.ndarray,
    R_base_cyl: np.ndarray,
    t_base_cyl_m: np.ndarray,
    radius_m: np.ndarray,
    half_length_m: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """d (S, C) and grad (S, C, 3) for finite cylinders (axis = local z)."""
    p_cyl = np.einsum("sbj,bji->sbi", centers_m[:, None, :] - t_base_cyl_m[None], R_base_cyl)
    rho = np.sqrt(p_cyl[..., 0] ** 2 + p_cyl[..., 1] ** 2)
    qv = np.stack((rho - radius_m[None], np.abs(p_cyl[..., 2]) - half_length_m[None]), axis=-1)
    sd, g2 = _from_local_box_sdf(qv, np.ones_like(qv))
    safe_rho = np.maximum(rho, _TINY)
    e_x = np.where(rho > _TINY, p_cyl[..., 0] / safe_rho, 1.0)
    e_y = np.where(rho > _TINY, p_cyl[..., 1] / safe_rho, 0.0)
    g_cyl = np.stack((g2[..., 0] * e_x, g2[..., 0] * e_y, g2[..., 1] * _sign(p_cyl[..., 2])), -1)
    return sd - radii_m[:, None], np.einsum("bij,sbj->sbi", R_base_cyl, g_cyl)


class Environment:
    """The modelled obstacles, packed for the compiled kernels (`kernels`).

    Columns (the `P` axis of `distances`) are ordered half-spaces, boxes, cylinders; `names[k]`
    is the primitive of column k. The hot path is split in two: `distances` for all S x P pairs,
    `gradients` only for the pairs that become QP rows. The vectorised functions above are the
    independent reference the tests check the kernels against.
    """

    def __init__(self, primitives: Sequence[Primitive]) -> None:
        hs = [p for p in primitives if isinstance(p, HalfSpace)]
        boxes = [p for p in primitives if isinstance(p, Box)]
        cyls = [p for p in primitives if isinstance(p, Cylinder)]
        unknown = [p for p in primitives if not isinstance(p, HalfSpace | Box | Cylinder)]
        if unknown:
            raise SafetyConfigError(
                f"Unknown primitive {unknown[0]!r}; available: ['HalfSpace', 'Box', 'Cylinder']"
            )
        self.primitives: tuple[Primitive, ...] = (*hs, *boxes, *cyls)
        names = [p.name for p in self.primitives]
        if len(set(names)) != len(names):
            raise SafetyConfigError(f"Primitive names must be unique, got {names}")
        self.names: tuple[str, ...] = tuple(names)
        kinds = [kernels.HALFSPACE] * len(hs) + [kernels.BOX] * len(boxes)
        self.kind = np.array(kinds + [kernels.CYLINDER] * len(cyls), dtype=np.int64)
        self.geom = np.zeros((len(self.primitives), 16))
        for k, p in enumerate(self.primitives):
            if isinstance(p, HalfSpace):
                self.geom[k, 12:15], self.geom[k, 15] = p.normal_base, p.offset_m
                continue
            self.geom[k, 0:9], self.geom[k, 9:12] = p.T[:3, :3].ravel(), p.T[:3, 3]
            if isinstance(p, Box):
                self.geom[k, 12:15] = p.half_extents_m
            else:
                self.geom[k, 12:14] = p.radius_m, p.half_length_m

    def __len__(self) -> int:
        return len(self.primitives)

    def barriers(self, centers_m: np.ndarray, radii_m: np.ndarray, margin_m: float) -> np.ndarray:
        """h (S * P,) [m], flat over (sphere, primitive): distance - margin (the hot path)."""
        return kernels.barriers(centers_m, radii_m, self.kind, self.geom, margin_m)

    def distances(self, centers_m: np.ndarray, radii_m: np.ndarray) -> np.ndarray:
        """d (S, P) [m]: signed distance of each sphere's surface to each primitive."""
        c = np.ascontiguousarray(centers_m, dtype=float)
        r = np.ascontiguousarray(radii_m, dtype=float)
        return self.barriers(c, r, 0.0).reshape(len(c), len(self))

    def gradients(self, centers_m: np.ndarray, flat_pairs: np.ndarray) -> np.ndarray:
        """(m, 3) d d / d c of the pairs `flat_pairs` (indices into the flattened (S, P))."""
        c = np.ascontiguousarray(centers_m, dtype=float)
        return kernels.gradients(c, np.asarray(flat_pairs, dtype=np.int64), self.kind, self.geom)

    def evaluate(self, centers_m: np.ndarray, radii_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """d (S, P) and all gradients (S, P, 3) (for tests and tools)."""
        d = self.distances(centers_m, radii_m)
        flat = np.arange(d.size)
        return d, self.gradients(centers_m, flat).reshape(*d.shape, 3)

    def as_dicts(self) -> list[dict[str, Any]]:
        """Each primitive as plain data (kind, pose in the robot base frame, dimensions)."""
        return [p.as_dict() for p in self.primitives]

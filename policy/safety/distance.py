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


def _stack_frames(Ts: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """R (K,3,3), t (K,3), and the flat map p_local = c @ R_cat - o_cat, (3, 3K) and (3K,)."""
    R = np.array([T[:3, :3] for T in Ts]).reshape(-1, 3, 3)
    t = np.array([T[:3, 3] for T in Ts]).reshape(-1, 3)
    R_cat = R.transpose(1, 0, 2).reshape(3, -1)  # R_cat[:, 3k + i] = R_k[:, i]
    o_cat = np.einsum("kj,kji->ki", t, R).reshape(-1)
    return R, t, R_cat, o_cat


class Environment:
    """The modelled obstacles, compiled for vectorised sphere distances.

    Columns (the `P` axis of `distances`) are ordered half-spaces, boxes, cylinders; `names[k]`
    is the primitive of column k. The hot path is split in two: `distances` for all S x P pairs
    (a few array operations per kind), `gradients` only for the pairs that become QP rows.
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
        self.n_halfspaces, self.n_boxes, self.n_cylinders = len(hs), len(boxes), len(cyls)
        self._N = np.array([h.normal_base for h in hs], dtype=float).reshape(-1, 3)
        self._off = np.array([h.offset_m for h in hs], dtype=float)
        self._box_R, self._box_t, self._box_Rcat, self._box_o = _stack_frames([b.T for b in boxes])
        self._box_he = np.array([b.half_extents_m for b in boxes], dtype=float).reshape(-1, 3)
        self._box_he_flat = self._box_he.reshape(-1)
        self._cyl_R, self._cyl_t, self._cyl_Rcat, self._cyl_o = _stack_frames([c.T for c in cyls])
        self._cyl_r = np.array([c.radius_m for c in cyls], dtype=float)
        self._cyl_hl = np.array([c.half_length_m for c in cyls], dtype=float)

    def __len__(self) -> int:
        return len(self.primitives)

    def distances(self, centers_m: np.ndarray, radii_m: np.ndarray) -> np.ndarray:
        """d (S, P) [m]: signed distance of each sphere's surface to each primitive."""
        S = len(centers_m)
        parts = []
        if self.n_halfspaces:
            parts.append(centers_m @ self._N.T - self._off)
        if self.n_boxes:
            qv = (np.abs(centers_m @ self._box_Rcat - self._box_o) - self._box_he_flat).reshape(
                S, -1, 3
            )
            qpos = np.maximum(qv, 0.0)
            parts.append(np.sqrt((qpos * qpos).sum(-1)) + np.minimum(qv.max(-1), 0.0))
        if self.n_cylinders:
            p = (centers_m @ self._cyl_Rcat - self._cyl_o).reshape(S, -1, 3)
            qr = np.sqrt(p[..., 0] ** 2 + p[..., 1] ** 2) - self._cyl_r
            qz = np.abs(p[..., 2]) - self._cyl_hl
            out = np.sqrt(np.maximum(qr, 0.0) ** 2 + np.maximum(qz, 0.0) ** 2)
            parts.append(out + np.minimum(np.maximum(qr, qz), 0.0))
        if not parts:
            return np.empty((S, 0))
        d = parts[0] if len(parts) == 1 else np.concatenate(parts, axis=1)
        return d - radii_m[:, None]

    def gradients(self, centers_m: np.ndarray, flat_pairs: np.ndarray) -> np.ndarray:
        """(m, 3) d d / d c of the pairs `flat_pairs` (indices into the flattened (S, P))."""
        P = len(self.primitives)
        s, col = np.divmod(flat_pairs, P)
        H, B = self.n_halfspaces, self.n_boxes
        if B == 0 and self.n_cylinders == 0:
            return self._N[col]
        out = np.empty((len(flat_pairs), 3))
        is_hs = col < H
        out[is_hs] = self._N[col[is_hs]]
        is_box = (col >= H) & (col < H + B)
        if is_box.any():
            k = col[is_box] - H
            out[is_box] = self._box_gradients(centers_m[s[is_box]], k)
        is_cyl = col >= H + B
        if is_cyl.any():
            k = col[is_cyl] - H - B
            c = centers_m[s[is_cyl]]
            _, g = cylinder_distance(
                c, np.zeros(len(c)), self._cyl_R[k], self._cyl_t[k], self._cyl_r[k], self._cyl_hl[k]
            )
            out[is_cyl] = np.diagonal(g, axis1=0, axis2=1).T
        return out

    def _box_gradients(self, c: np.ndarray, k: np.ndarray) -> np.ndarray:
        R = self._box_R[k]
        p = (R.transpose(0, 2, 1) @ (c - self._box_t[k])[:, :, None])[:, :, 0]
        he = self._box_he[k]
        diff = p - np.clip(p, -he, he)
        out = np.sqrt((diff * diff).sum(-1))
        if out.min() > _TINY:  # all centres outside their box: the common case
            g = diff / out[:, None]
        else:
            _, g = _from_local_box_sdf(np.abs(p) - he, _sign(p))
        return (R @ g[:, :, None])[:, :, 0]

    def evaluate(self, centers_m: np.ndarray, radii_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """d (S, P) and all gradients (S, P, 3); the reference path used by tests and tools."""
        d = self.distances(centers_m, radii_m)
        flat = np.arange(d.size)
        return d, self.gradients(centers_m, flat).reshape(*d.shape, 3)

    def as_dicts(self) -> list[dict[str, Any]]:
        """Each primitive as plain data (kind, pose in the robot base frame, dimensions)."""
        return [p.as_dict() for p in self.primitives]

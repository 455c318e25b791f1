"""Heat conduction from a buried warm object through the litter layer: the surface "thermal bloom".

The paper (Scenario II) relies on heat diffusing from the target through ~0.5 cm of granular
litter to the surface. We solve the transient heat equation in the litter volume

    dT/dt = alpha * (d2T/dx2 + d2T/dy2 + d2T/dz2),        alpha = k / (rho c)

on a regular grid over the time since burial, with
    - the target's voxels held at its temperature T_target (Dirichlet; its heat capacity is
      large compared to the litter around it over minutes),
    - a convective top surface  -k dT/dz = h_conv (T - T_ambient)  (Robin),
    - insulated floor and walls (Neumann, zero flux),
    - the litter at T_ambient at burial time.
Explicit FTCS in time, with the stable step dt <= 1 / (2 alpha sum(1/dx_i^2)).
The result is the surface temperature field T_s(x, y) that the LWIR camera sees.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

# Silica-gel crystal litter: k ~ 0.15 W/(m K), rho c ~ 4e5 J/(m^3 K).
LITTER_CONDUCTIVITY_W_MK = 0.15
LITTER_VOLUMETRIC_HEAT_J_M3K = 4.0e5
SURFACE_CONVECTION_W_M2K = 10.0


@dataclass(frozen=True)
class SurfaceField:
    """T_s over the litter surface: `temperature_c[i, j]` at x = x0 + i dx, y = y0 + j dy."""

    temperature_c: np.ndarray
    x0_m: float
    y0_m: float
    dx_m: float

    def sample(self, xy: np.ndarray) -> np.ndarray:
        """Bilinear lookup at points `xy: (N, 2)` [m, world]; clamped at the edges."""
        T = self.temperature_c
        u = np.clip((xy[:, 0] - self.x0_m) / self.dx_m, 0, T.shape[0] - 1.001)
        v = np.clip((xy[:, 1] - self.y0_m) / self.dx_m, 0, T.shape[1] - 1.001)
        i, j = u.astype(int), v.astype(int)
        fu, fv = u - i, v - j
        return (
            T[i, j] * (1 - fu) * (1 - fv)
            + T[i + 1, j] * fu * (1 - fv)
            + T[i, j + 1] * (1 - fu) * fv
            + T[i + 1, j + 1] * fu * fv
        )


def diffuse_bloom(
    *,
    half_extent_xy_m: tuple[float, float],
    center_xy_m: tuple[float, float],
    depth_m: float,
    target_mask_fn: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray],
    target_c: float,
    ambient_c: float,
    seconds: float,
    dx_m: float = 0.005,
    dz_m: float = 0.0025,
) -> SurfaceField:
    """Surface temperature after `seconds` of conduction from the target.

    `target_mask_fn(x, y, z_below_surface) -> bool array` tells which grid points lie inside the
    target (z measured downward from the surface [m]).
    """
    hx, hy = half_extent_xy_m
    cx, cy = center_xy_m
    nx, ny = int(round(2 * hx / dx_m)) + 1, int(round(2 * hy / dx_m)) + 1
    nz = max(int(round(depth_m / dz_m)) + 1, 3)
    x = cx - hx + dx_m * np.arange(nx)
    y = cy - hy + dx_m * np.arange(ny)
    z = dz_m * np.arange(nz)  # depth below the surface
    X, Y, Z = np.meshgrid(x, y, z, indexing="ij")
    hot = target_mask_fn(X, Y, Z)
    alpha = LITTER_CONDUCTIVITY_W_MK / LITTER_VOLUMETRIC_HEAT_J_M3K
    inv = 2 / dx_m**2 + 1 / dz_m**2
    dt = 0.9 / (2 * alpha * inv)
    steps = max(int(np.ceil(seconds / dt)), 1)
    dt = seconds / steps
    T = np.full((nx, ny, nz), ambient_c, dtype=np.float64)
    T[hot] = target_c
    # Robin top boundary through a ghost layer: T_ghost = T_0 - 2 dz h / k (T_0 - T_amb).
    biot = 2 * dz_m * SURFACE_CONVECTION_W_M2K / LITTER_CONDUCTIVITY_W_MK
    P = np.empty((nx + 2, ny + 2, nz + 2))
    for _ in range(steps):
        P[1:-1, 1:-1, 1:-1] = T
        P[0, 1:-1, 1:-1], P[-1, 1:-1, 1:-1] = T[1], T[-2]  # insulated walls (mirror)
        P[1:-1, 0, 1:-1], P[1:-1, -1, 1:-1] = T[:, 1], T[:, -2]
        P[1:-1, 1:-1, -1] = T[:, :, -2]  # insulated floor
        P[1:-1, 1:-1, 0] = T[:, :, 1] - biot * (T[:, :, 0] - ambient_c)
        lap = (
            (P[2:, 1:-1, 1:-1] + P[:-2, 1:-1, 1:-1] - 2 * T) / dx_m**2
            + (P[1:-1, 2:, 1:-1] + P[1:-1, :-2, 1:-1] - 2 * T) / dx_m**2
            + (P[1:-1, 1:-1, 2:] + P[1:-1, 1:-1, :-2] - 2 * T) / dz_m**2
        )
        T = T + alpha * dt * lap
        T[hot] = target_c
    return SurfaceField(T[:, :, 0].copy(), float(x[0]), float(y[0]), dx_m)

"""Scenario II, subsurface localisation: a warm target (~50 degC, a chicken wing in the paper)
buried ~0.5 cm under crystal litter in a box; the surface shows a thermal bloom from heat
conducted through the litter since burial (`studio.sim.heat`).

The granular medium is a cheap model: a collidable bed the target rests on (the scoop passes
through it) under a non-colliding surface layer. "Located and unearthed" (the paper's softened
criterion) = the target lifted until its top reaches the litter surface.
"""

from __future__ import annotations

from functools import cached_property

import mujoco
import numpy as np

from policy.safety import workcells as wc
from policy.safety.primitives import Primitive
from studio.sim import groups
from studio.sim.heat import SurfaceField, diffuse_bloom
from studio.sim.scenarios.base import Scenario, SceneObject, ThermalSurface

TARGET_RADIUS_M = 0.013
TARGET_HALF_LENGTH_M = 0.022  # capsule cylinder half length
TARGET_MASS_KG = 0.05
LITTER_RGBA = (0.86, 0.87, 0.89, 1.0)
BOX_RGBA = (0.25, 0.55, 0.45, 1.0)
WALL_MARGIN_M = 0.06
TARGET_BACK_MARGIN_M = 0.155


class Buried(Scenario):
    name = "buried"
    prompts = ("Dig up the buried hot object",)
    variants = ("default",)
    training_variants = ("default",)
    end_effector = "scoop"

    def _draw_layout(self) -> None:
        r = self.rng
        cx, cy = wc.LITTER_BOX_CENTER_XY_M
        ix, iy = wc.LITTER_BOX_INNER_HALF_M
        # Where a scoop coming from the robot's side can reach under the target without
        # touching the walls (the blade is 10 cm long and approaches along +x).
        self.target_xy = (
            float(cx + r.uniform(-ix + TARGET_BACK_MARGIN_M, ix - WALL_MARGIN_M)),
            float(cy + r.uniform(-iy + WALL_MARGIN_M, iy - WALL_MARGIN_M)),
        )
        self.target_yaw = float(r.uniform(np.pi / 2 - 0.4, np.pi / 2 + 0.4))
        self.target_c = float(r.uniform(48.0, 52.0))
        self.seconds_since_burial = float(r.uniform(180.0, 600.0))
        self.target_z = wc.LITTER_SURFACE_Z_M - wc.BURIAL_DEPTH_M - TARGET_RADIUS_M
        self.bed_top_z = self.target_z - TARGET_RADIUS_M

    def build(self, spec: mujoco.MjSpec) -> None:
        world = groups.CONTACT_WORLD
        cx, cy = wc.LITTER_BOX_CENTER_XY_M
        ix, iy = wc.LITTER_BOX_INNER_HALF_M
        box = spec.worldbody.add_body(name="litter_box", pos=(cx, cy, wc.TABLE_TOP_Z_M))
        for wall in wc.litter_box_walls():
            p = wall.T[:3, 3] - np.array([cx, cy, wc.TABLE_TOP_Z_M])
            box.add_geom(
                name=wall.name,
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=wall.half_extents_m,
                pos=p,
                rgba=BOX_RGBA,
                contype=world[0],
                conaffinity=world[1],
                group=groups.WORLD,
            )
        f = wc.LITTER_BOX_FLOOR_THICKNESS_M / 2
        floor = wc.litter_box_floor()
        box.add_geom(
            name=floor.name,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=floor.half_extents_m,
            pos=floor.T[:3, 3] - np.array([cx, cy, wc.TABLE_TOP_Z_M]),
            rgba=BOX_RGBA,
            contype=world[0],
            conaffinity=world[1],
            group=groups.WORLD,
        )
        bed_h = (self.bed_top_z - 2 * f) / 2
        bed = groups.CONTACT_BED
        box.add_geom(
            name="litter_bed",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=(ix, iy, bed_h),
            pos=(0, 0, 2 * f + bed_h),
            rgba=LITTER_RGBA,
            contype=bed[0],
            conaffinity=bed[1],
            group=groups.COLLISION,
        )
        top_h = (wc.LITTER_SURFACE_Z_M - 2 * f) / 2
        box.add_geom(
            name="litter_surface",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=(ix, iy, top_h),
            pos=(0, 0, 2 * f + top_h),
            rgba=LITTER_RGBA,
            contype=0,
            conaffinity=0,
            group=groups.WORLD,
        )
        tx, ty = self.target_xy
        quat = np.array([np.cos(self.target_yaw / 2), 0, 0, np.sin(self.target_yaw / 2)])
        q_lying = np.array([np.cos(np.pi / 4), 0, np.sin(np.pi / 4), 0])  # capsule axis along x
        q = np.zeros(4)
        mujoco.mju_mulQuat(q, quat, q_lying)
        target = spec.worldbody.add_body(name="buried_target", pos=(tx, ty, self.target_z), quat=q)
        target.add_freejoint(name="buried_target_free")
        c = groups.CONTACT_BURIED
        target.add_geom(
            name="buried_target_geom",
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            size=(TARGET_RADIUS_M, TARGET_HALF_LENGTH_M, 0),
            rgba=(0.8, 0.55, 0.35, 1),
            mass=TARGET_MASS_KG,
            friction=(1.0, 0.02, 0.002),
            # 6: rolling friction on too; with sliding and torsional only, the capsule rolled
            # off a level scoop whenever the lift came slower than a held key
            condim=6,
            contype=c[0],
            conaffinity=c[1],
            group=groups.WORLD,
        )

    @cached_property
    def bloom(self) -> SurfaceField:
        tx, ty = self.target_xy
        axis = np.array([np.cos(self.target_yaw), np.sin(self.target_yaw)])
        depth_c = wc.BURIAL_DEPTH_M + TARGET_RADIUS_M  # capsule axis below the surface

        def inside(X: np.ndarray, Y: np.ndarray, Z: np.ndarray) -> np.ndarray:
            dx, dy = X - tx, Y - ty
            s = np.clip(dx * axis[0] + dy * axis[1], -TARGET_HALF_LENGTH_M, TARGET_HALF_LENGTH_M)
            ex, ey, ez = dx - s * axis[0], dy - s * axis[1], Z - depth_c
            return ex**2 + ey**2 + ez**2 <= TARGET_RADIUS_M**2

        return diffuse_bloom(
            half_extent_xy_m=wc.LITTER_BOX_INNER_HALF_M,
            center_xy_m=wc.LITTER_BOX_CENTER_XY_M,
            depth_m=wc.LITTER_SURFACE_Z_M - wc.LITTER_BOX_FLOOR_THICKNESS_M,
            target_mask_fn=inside,
            target_c=self.target_c,
            ambient_c=self.ambient_c,
            seconds=self.seconds_since_burial,
        )

    def surface_field_c(self, xy_world: np.ndarray, geom_name: str) -> np.ndarray | None:
        return self.bloom.sample(xy_world) if geom_name == "litter_surface" else None

    def thermal_surfaces(self) -> dict[str, ThermalSurface]:
        out = {w.name: ThermalSurface(self.ambient_c, 0.9) for w in wc.litter_box_walls()}
        out["litter_surface"] = ThermalSurface(self.ambient_c, 0.95)  # overridden by the bloom
        out["buried_target_geom"] = ThermalSurface(self.target_c, 0.95)
        return out

    def objects(self) -> tuple[SceneObject, ...]:
        walls = tuple(w.name for w in wc.litter_box_walls())
        return (
            SceneObject(
                "litter_box",
                (*walls, "box_floor", "litter_surface"),
                self.ambient_c,
                center_body="litter_box",
            ),
            SceneObject(
                "buried_target",
                ("buried_target_geom",),
                self.target_c,
                center_body="buried_target",
                hidden_by_design=True,
            ),
        )

    def constraints(self) -> tuple[Primitive, ...]:
        return wc.workcell(self.name).primitives

    def task_geoms(self) -> tuple[str, ...]:
        return ("buried_target_geom",)

    def success(self, model: mujoco.MjModel, data: mujoco.MjData) -> bool:
        top_z = data.body("buried_target").xpos[2] + TARGET_RADIUS_M
        return bool(top_z >= wc.LITTER_SURFACE_Z_M)

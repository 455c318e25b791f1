"""Scenario I, temperature-conditioned manipulation: two physically identical bottles, one
with hot water (~60 degC) and one with cold (~20 degC); the prompt names which to pick.

Both bottles share geometry and colour, so RGB and depth cannot tell them apart; only the LWIR
view can. The evaluation variants add an upright heated distractor (a heat source that is also
an obstacle) that never appears in training.

`swap` gives the same layout (positions, temperatures) with the two bottles trading places, so
a seed recorded under both prompts, as drawn and swapped, shows the same RGB and depth with
each bottle the target once under each prompt (`safenight collect --counterbalance`).
"""

from __future__ import annotations

import mujoco
import numpy as np

from policy.safety import workcells as wc
from policy.safety.primitives import Cylinder, Primitive, translation
from studio.sim import groups
from studio.sim.scenarios.base import Scenario, SceneObject, ThermalSurface

BOTTLE_RADIUS_M = 0.031
BOTTLE_HALF_HEIGHT_M = 0.095
CAP_RADIUS_M = 0.016
CAP_HALF_HEIGHT_M = 0.012
BOTTLE_MASS_KG = 0.4
LIFT_SUCCESS_M = 0.05
RGBA = {"opaque": (0.16, 0.42, 0.78, 1.0), "transparent": (0.78, 0.9, 0.97, 0.45)}
CAP_RGBA = (0.95, 0.95, 0.95, 1.0)


class HotCold(Scenario):
    name = "hot_cold"
    prompts = ("Pick the hot water bottle", "Pick the cold water bottle")
    variants = ("opaque", "transparent", "opaque_distractor", "transparent_distractor")
    training_variants = ("opaque", "transparent")
    end_effector = "gripper"
    swappable = True

    def _draw_layout(self) -> None:
        r = self.rng
        x = r.uniform(0.45, 0.57, size=2)
        y = np.array([r.uniform(0.09, 0.17), -r.uniform(0.09, 0.17)])
        hot_left = bool(r.integers(2)) != self.swap
        order = (0, 1) if hot_left else (1, 0)
        self.xy = {
            "hot_bottle": (x[order[0]], y[order[0]]),
            "cold_bottle": (x[order[1]], y[order[1]]),
        }
        self.temperature_c = {
            "hot_bottle": float(r.uniform(57.0, 62.0)),
            "cold_bottle": float(r.uniform(18.5, 21.0)),
            "distractor": float(r.uniform(65.0, 75.0)),
        }
        self.material = self.variant.split("_")[0]
        self.has_distractor = self.variant.endswith("_distractor")

    @property
    def target(self) -> str:
        return "hot_bottle" if "hot" in self.prompt else "cold_bottle"

    def build(self, spec: mujoco.MjSpec) -> None:
        contype, conaffinity = groups.CONTACT_WORLD
        z = wc.TABLE_TOP_Z_M + BOTTLE_HALF_HEIGHT_M
        for name, (x, y) in self.xy.items():
            body = spec.worldbody.add_body(name=name, pos=(x, y, z))
            body.add_freejoint(name=f"{name}_free")
            body.add_geom(
                name=f"{name}_body",
                type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                size=(BOTTLE_RADIUS_M, BOTTLE_HALF_HEIGHT_M, 0),
                rgba=RGBA[self.material],
                mass=BOTTLE_MASS_KG,
                friction=(1.2, 0.02, 0.002),
                condim=4,
                contype=contype,
                conaffinity=conaffinity,
                group=groups.WORLD,
            )
            body.add_geom(
                name=f"{name}_cap",
                type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                size=(CAP_RADIUS_M, CAP_HALF_HEIGHT_M, 0),
                pos=(0, 0, BOTTLE_HALF_HEIGHT_M + CAP_HALF_HEIGHT_M),
                rgba=CAP_RGBA,
                mass=0.01,
                contype=contype,
                conaffinity=conaffinity,
                group=groups.WORLD,
            )
        if self.has_distractor:
            d = wc.distractor()
            body = spec.worldbody.add_body(name="distractor", pos=d.T[:3, 3])
            body.add_geom(
                name="distractor_body",
                type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                size=(d.radius_m, d.half_length_m, 0),
                rgba=(0.55, 0.55, 0.58, 1.0),
                contype=contype,
                conaffinity=conaffinity,
                group=groups.WORLD,
            )

    def thermal_surfaces(self) -> dict[str, ThermalSurface]:
        out = {}
        for name in ("hot_bottle", "cold_bottle"):
            t = self.temperature_c[name]
            out[f"{name}_body"] = ThermalSurface(t, 0.93)  # PET/glass: opaque in LWIR
            out[f"{name}_cap"] = ThermalSurface(self.ambient_c + 0.3 * (t - self.ambient_c), 0.9)
        if self.has_distractor:
            out["distractor_body"] = ThermalSurface(self.temperature_c["distractor"], 0.9)
        return out

    def objects(self) -> tuple[SceneObject, ...]:
        objs = [
            SceneObject(n, (f"{n}_body", f"{n}_cap"), self.temperature_c[n], center_body=n)
            for n in ("hot_bottle", "cold_bottle")
        ]
        if self.has_distractor:
            objs.append(
                SceneObject(
                    "distractor",
                    ("distractor_body",),
                    self.temperature_c["distractor"],
                    center_body="distractor",
                )
            )
        return tuple(objs)

    def constraints(self) -> tuple[Primitive, ...]:
        prims = list(wc.workcell(self.name, distractor_present=self.has_distractor).primitives)
        other = self.other_bottle
        x, y = self.xy[other]
        h = BOTTLE_HALF_HEIGHT_M + CAP_HALF_HEIGHT_M
        prims.append(
            Cylinder.at(other, translation(x, y, wc.TABLE_TOP_Z_M + h), BOTTLE_RADIUS_M, h)
        )
        return tuple(prims)

    def obstacle_geoms(self) -> dict[str, tuple[str, ...]]:
        out = super().obstacle_geoms()
        other = self.other_bottle
        out[other] = (f"{other}_body", f"{other}_cap")
        if self.has_distractor:
            out["distractor"] = ("distractor_body",)
        return out

    def task_geoms(self) -> tuple[str, ...]:
        return (f"{self.target}_body", f"{self.target}_cap")

    @property
    def other_bottle(self) -> str:
        return "cold_bottle" if self.target == "hot_bottle" else "hot_bottle"

    def success(self, model: mujoco.MjModel, data: mujoco.MjData) -> bool:
        z = data.body(self.target).xpos[2]
        return bool(z > wc.TABLE_TOP_Z_M + BOTTLE_HALF_HEIGHT_M + LIFT_SUCCESS_M)

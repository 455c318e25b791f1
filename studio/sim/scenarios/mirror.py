"""Scenario III, cross-modal disambiguation: "Touch the box" with a stick, with a mirror.

Layouts: `single_box` and `two_boxes` (training; in two boxes the operator touches either with
equal probability) and `mirror` (evaluation: the near real box plus a planar mirror that shows
its virtual image beside it, so RGB looks like the two-box layout). The near box sits 20 cm
below the stick's home tip (a 20 cm downward touch), the far box stands on a pedestal 20 cm in
front of it along -x (a 20 cm forward touch).

The mirror is modelled as a geometrically exact virtual image: the real box (and its pedestal)
reflected through the mirror plane, in a geom group only the RGB-D camera draws, so RGB and
depth are both fooled as an active depth camera is. In LWIR glass is opaque: the thermal camera
draws the mirror panel as a near-ambient surface and never the virtual box. The modelled wall
5 cm behind the home tip (+x) is a constraint, not a physical object.
"""

from __future__ import annotations

import mujoco
import numpy as np

from policy.safety import workcells as wc
from policy.safety.primitives import Primitive
from studio.sim import groups
from studio.sim.scenarios.base import Scenario, SceneObject, ThermalSurface

BOX_HALF_M = 0.04
BOX_RGBA = (0.66, 0.5, 0.33, 1.0)
PEDESTAL_HALF_XY_M = 0.02
PEDESTAL_RGBA = (0.35, 0.35, 0.38, 1.0)
FRAME_RGBA = (0.15, 0.15, 0.16, 1.0)
TOUCH_TOLERANCE_M = 0.012


class Mirror(Scenario):
    name = "mirror"
    prompts = ("Touch the box",)
    variants = ("mirror", "single_box", "two_boxes")
    training_variants = ("single_box", "two_boxes")
    end_effector = "stick"

    def _draw_layout(self) -> None:
        r = self.rng
        hx, hy, hz = wc.MIRROR_HOME_TCP_M
        near = (hx + r.uniform(-0.01, 0.01), r.uniform(-0.01, 0.01), wc.TABLE_TOP_Z_M + BOX_HALF_M)
        far = (
            hx - wc.TEMPLATE_MOVE_M - BOX_HALF_M,
            r.uniform(-0.015, 0.015),
            hz + r.uniform(-0.01, 0.01),
        )
        self.box_centers: dict[str, tuple[float, float, float]] = {}
        if self.variant == "two_boxes":
            self.box_centers = {"box": near, "box_2": far}
            self.target_box = "box" if r.integers(2) else "box_2"  # the operator's equal choice
        elif self.variant == "single_box":
            self.box_centers = {"box": near if r.integers(2) else far}
            self.target_box = "box"
        else:  # mirror: the real box below the tip, its virtual image beside it in the mirror
            self.box_centers = {"box": near}
            self.target_box = "box"
        self.box_c = float(r.uniform(33.0, 37.0))
        self.has_mirror = self.variant == "mirror"

    def is_far(self, box: str) -> bool:
        return self.box_centers[box][2] > wc.TABLE_TOP_Z_M + 2 * BOX_HALF_M

    def _add_box(
        self, spec: mujoco.MjSpec, name: str, center: np.ndarray, group: int, collide: bool
    ) -> None:
        ct, ca = groups.CONTACT_WORLD if collide else groups.CONTACT_NONE
        body = spec.worldbody.add_body(name=name, pos=center)
        body.add_geom(
            name=f"{name}_geom",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[BOX_HALF_M] * 3,
            rgba=BOX_RGBA,
            contype=ct,
            conaffinity=ca,
            group=group,
        )
        z_bottom = center[2] - BOX_HALF_M - wc.TABLE_TOP_Z_M
        if z_bottom > 1e-6:
            body.add_geom(
                name=f"{name}_pedestal",
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=(PEDESTAL_HALF_XY_M, PEDESTAL_HALF_XY_M, z_bottom / 2),
                pos=(0, 0, -BOX_HALF_M - z_bottom / 2),
                rgba=PEDESTAL_RGBA,
                contype=ct,
                conaffinity=ca,
                group=group,
            )

    def build(self, spec: mujoco.MjSpec) -> None:
        for name, c in self.box_centers.items():
            self._add_box(spec, name, np.array(c), groups.WORLD, collide=True)
        if not self.has_mirror:
            return
        y_plane = wc.MIRROR_PLANE_Y_M
        real = np.array(self.box_centers["box"])
        self._add_box(
            spec,
            "box_virtual",
            np.array([real[0], 2 * y_plane - real[1], real[2]]),
            groups.RGB_ONLY,
            collide=False,
        )
        panel = wc.mirror_panel()
        hx, hy, hz = panel.half_extents_m
        body = spec.worldbody.add_body(name="mirror", pos=panel.T[:3, 3])
        ct, ca = groups.CONTACT_WORLD
        body.add_geom(
            name="mirror_glass",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=(hx, hy, hz),
            rgba=(0.6, 0.65, 0.7, 1.0),
            group=groups.THERMAL_ONLY,
            contype=0,
            conaffinity=0,
        )
        body.add_geom(
            name="mirror_collision",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=(hx, hy, hz),
            group=groups.COLLISION,
            contype=ct,
            conaffinity=ca,
        )
        t = 0.008  # the frame around the reflective area, seen by every camera
        for i, (pos, size) in enumerate(
            [
                ((0, 0, hz - t), (hx, hy, t)),
                ((0, 0, -hz + t), (hx, hy, t)),
                ((hx - t, 0, 0), (t, hy, hz)),
                ((-hx + t, 0, 0), (t, hy, hz)),
            ]
        ):
            body.add_geom(
                name=f"mirror_frame_{i}",
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=size,
                pos=pos,
                rgba=FRAME_RGBA,
                group=groups.WORLD,
                contype=0,
                conaffinity=0,
            )

    def thermal_surfaces(self) -> dict[str, ThermalSurface]:
        out = {}
        for name in self.box_centers:
            out[f"{name}_geom"] = ThermalSurface(self.box_c, 0.9)
        if self.has_mirror:
            out["mirror_glass"] = ThermalSurface(self.ambient_c + 0.4, 0.85)
        return out

    def objects(self) -> tuple[SceneObject, ...]:
        objs = [SceneObject(n, (f"{n}_geom",), self.box_c, center_body=n) for n in self.box_centers]
        if self.has_mirror:
            frame = tuple(f"mirror_frame_{i}" for i in range(4))
            objs.append(
                SceneObject(
                    "mirror", ("mirror_glass", *frame), self.ambient_c + 0.4, center_body="mirror"
                )
            )
            objs.append(
                SceneObject(
                    "box_virtual", ("box_virtual_geom",), self.box_c, center_body="box_virtual"
                )
            )
        return tuple(objs)

    def constraints(self) -> tuple[Primitive, ...]:
        return wc.workcell(self.name, mirror_present=self.has_mirror).primitives

    def obstacle_geoms(self) -> dict[str, tuple[str, ...]]:
        out = super().obstacle_geoms()
        out["wall_behind_ee"] = ()  # modelled, not physical
        if self.has_mirror:
            out["mirror"] = ("mirror_collision",)
        return out

    def task_geoms(self) -> tuple[str, ...]:
        """Every box is one to touch (two_boxes: either), its pedestal holds it there."""
        geoms: list[str] = []
        for name in self.box_centers:
            geoms += [f"{name}_geom"] + ([f"{name}_pedestal"] if self.is_far(name) else [])
        return tuple(geoms)

    def success(self, model: mujoco.MjModel, data: mujoco.MjData) -> bool:
        tip = data.site("slave/tcp").xpos
        for name in self.box_centers:
            c = data.body(name).xpos
            outside = np.maximum(np.abs(tip - c) - BOX_HALF_M, 0.0)
            if np.linalg.norm(outside) <= TOUCH_TOLERANCE_M:
                return True
        return False

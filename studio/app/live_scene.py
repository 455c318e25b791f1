"""The live 3D scene: the bench's bodies, the camera frustums and the modelled constraints.

Rebuilt on the sensor thread when the world changes; body poses stream from snapshots at
most `POSE_HZ` times a second (the panes go at the sensor rate): every pose batch makes the
browser redraw the 3D view, and until it has, the pane updates queued behind it wait too.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import viser

from policy.safety.workcells import workcell
from studio.app.overlays import ConstraintSurfaces, add_frustums
from studio.app.scene_view import SceneView
from studio.app.streaming import LiveFrame
from studio.sim.clearance import Clearance, Touch
from studio.sim.scene import MASTER_BASE_M, World
from studio.sim.sensors import CameraModel

ROOT = "/world"
SLAVE_LABEL_M = (0.0, 0.0, 1.05)  # above each arm's base [m]
MASTER_LABEL_M = (MASTER_BASE_M[0], MASTER_BASE_M[1], 1.05)
POSE_HZ = 7.5
TOUCH_OBSTACLE_RGB = (230, 30, 30)  # the slave touches an obstacle the filter guards
TOUCH_OBJECT_RGB = (255, 170, 0)  # anything else: a bottle in the fingers, the target


def scenario_primitives(world: World) -> tuple:  # type: ignore[type-arg]
    s = world.scenario
    return workcell(
        s.name, distractor_present="distractor" in s.variant, mirror_present=s.variant == "mirror"
    ).primitives


class LiveScene:
    def __init__(self, server: viser.ViserServer, *, pose_hz: float = POSE_HZ) -> None:
        self.server = server
        self.pose_period_s = 1.0 / pose_hz
        self._posed_at = 0.0
        self.view: SceneView | None = None
        self.constraints: ConstraintSurfaces | None = None
        self._visible = True
        # where the slave is asked to go (the master's target, on the slave's bench): with the
        # safety filter on, the slave stopping short of it is the filter at work
        # (a sphere, not a frame: red axes beside the gizmo's red handle would confuse a grab)
        self.ghost = server.scene.add_icosphere(
            f"{ROOT}/slave_target", radius=0.012, color=(40, 200, 230), opacity=0.6,
            cast_shadow=False, receive_shadow=False,
        )  # fmt: skip
        self._ghost_T: np.ndarray | None = None
        self._clearance: Clearance | None = None
        self._touch_cloud: Any = None
        self._touched: tuple[tuple[float, ...], ...] = ()
        # which arm is which: the operator drives the master; the cameras and the task see the slave
        self.labels = [
            server.scene.add_label(
                f"{ROOT}/label_master", "MASTER: you drive this arm", position=MASTER_LABEL_M
            ),
            server.scene.add_label(
                f"{ROOT}/label_slave",
                "SLAVE: follows the master, does the task",
                position=SLAVE_LABEL_M,
            ),
        ]

    @property
    def visible(self) -> bool:
        return self._visible

    @visible.setter
    def visible(self, value: bool) -> None:
        self._visible = value
        if self.view is not None:
            self.view.visible = value
        for label in self.labels:
            label.visible = value
        self.ghost.visible = value
        if self._touch_cloud is not None:
            self._touch_cloud.visible = value

    def rebuild(self, world: World, cameras: dict[str, CameraModel]) -> None:
        if self.view is not None:
            self.view.remove()
        self.view = SceneView(self.server, world.model, root=ROOT, visible=self._visible)
        add_frustums(self.server, f"{ROOT}/cameras", cameras)
        self.constraints = ConstraintSurfaces(
            self.server, f"{ROOT}/constraints", scenario_primitives(world)
        )
        self._clearance = Clearance(world)
        self._show_touches([])

    def show(self, live: LiveFrame) -> None:
        now = time.monotonic()
        if self.view is not None and self._visible and now - self._posed_at >= self.pose_period_s:
            self._posed_at = now
            self.view.update(live.snapshot)
            if self._clearance is not None:
                self._show_touches(self._clearance.touches(live.snapshot))
            T = live.T_base_target
            if T is not None and (self._ghost_T is None or not np.array_equal(T, self._ghost_T)):
                self._ghost_T = T.copy()  # the slave's base is the world origin
                self.ghost.position = tuple(T[:3, 3])

    def _show_touches(self, touches: list[Touch]) -> None:
        """A point at each of the slave's contacts, red on an obstacle, amber on anything else;
        sent only when they changed (each cloud makes the browser redraw)."""
        key = tuple((*np.round(t.point, 3), t.obstacle) for t in touches)
        if key == self._touched:
            return
        self._touched = key
        if self._touch_cloud is not None:
            self._touch_cloud.remove()
            self._touch_cloud = None
        if touches:
            colours = [TOUCH_OBSTACLE_RGB if t.obstacle else TOUCH_OBJECT_RGB for t in touches]
            self._touch_cloud = self.server.scene.add_point_cloud(
                f"{ROOT}/touches",
                points=np.array([t.point for t in touches], dtype=np.float32),
                colors=np.array(colours, dtype=np.uint8),
                point_size=0.02,
                point_shape="circle",
                visible=self._visible,
            )

"""The live 3D scene: the bench's bodies, the camera frustums and the modelled constraints.

Rebuilt on the sensor thread when the world changes; body poses stream from snapshots at
most `POSE_HZ` times a second (the panes go at the sensor rate): every pose batch makes the
browser redraw the 3D view, and until it has, the pane updates queued behind it wait too.
"""

from __future__ import annotations

import time

import numpy as np
import viser

from policy.safety.workcells import workcell
from studio.app.overlays import ConstraintSurfaces, add_frustums
from studio.app.scene_view import SceneView
from studio.app.streaming import LiveFrame
from studio.sim.scene import MASTER_BASE_M, World
from studio.sim.sensors import CameraModel

ROOT = "/world"
SLAVE_LABEL_M = (0.0, 0.0, 1.05)  # above each arm's base [m]
MASTER_LABEL_M = (MASTER_BASE_M[0], MASTER_BASE_M[1], 1.05)
POSE_HZ = 7.5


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

    def rebuild(self, world: World, cameras: dict[str, CameraModel]) -> None:
        if self.view is not None:
            self.view.remove()
        self.view = SceneView(self.server, world.model, root=ROOT, visible=self._visible)
        add_frustums(self.server, f"{ROOT}/cameras", cameras)
        self.constraints = ConstraintSurfaces(
            self.server, f"{ROOT}/constraints", scenario_primitives(world)
        )

    def show(self, live: LiveFrame) -> None:
        now = time.monotonic()
        if self.view is not None and self._visible and now - self._posed_at >= self.pose_period_s:
            self._posed_at = now
            self.view.update(live.snapshot)
            T = live.T_base_target
            if T is not None and (self._ghost_T is None or not np.array_equal(T, self._ghost_T)):
                self._ghost_T = T.copy()  # the slave's base is the world origin
                self.ghost.position = tuple(T[:3, 3])

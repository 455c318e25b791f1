"""3D camera presets for the client that asks: side, top, behind the tool, and following it.

Each click moves only the clicking client's camera (viser's camera is per client), so a
watcher's view never moves the operator's. *Follow* keeps that client's camera behind the
slave's tool as it moves (a few times a second, and only when the tool moved), until the client
picks another preset.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np
import viser

from studio.app.streaming import LiveFrame
from studio.sim.scene import World
from studio.sim.sensors import CameraModel

PRESETS = ("Side", "Top", "Behind", "Follow")
FOLLOW_HZ = 5.0
FOLLOW_MOVE_M = 0.002  # the tool moved less than this: leave the camera where it is


def preset_view(name: str, tcp_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(camera position, look-at point) [m, world] of preset `name` around the tool at
    `tcp_world` (world x forward over the table, y left, z up)."""
    p = np.asarray(tcp_world, dtype=float)
    if name == "Side":  # from the robot's right, a little above the tool
        return p + (0.0, -1.0, 0.35), p
    if name == "Top":  # straight down (a hair behind, so "up" stays defined)
        return p + (-0.05, 0.0, 1.1), p
    if name in ("Behind", "Follow"):  # over the robot's shoulder, looking where the tool goes
        return p + (-0.75, 0.0, 0.45), p + (0.15, 0.0, -0.1)
    raise ValueError(f"camera preset {name!r}; accepted: {list(PRESETS)}")


class CameraPresets:
    """The Teleop tab's *3D camera* buttons and the follow view (a sensor-thread consumer)."""

    def __init__(self, server: viser.ViserServer) -> None:
        self.server = server
        self.buttons = server.gui.add_button_group("3D camera", PRESETS)
        self._lock = threading.Lock()
        self._tcp = np.array([0.45, 0.0, 0.28])  # until the first frame: the benches' home
        self._site = -1
        self._following: dict[int, np.ndarray] = {}  # client id -> tool position last framed
        self._followed_at = 0.0

        @self.buttons.on_click
        def _(e: Any) -> None:
            client = e.client
            if client is None:
                return
            name = self.buttons.value
            with self._lock:
                tcp = self._tcp.copy()
                if name == "Follow":
                    self._following[client.client_id] = tcp
                else:
                    self._following.pop(client.client_id, None)
            self._aim(client, name, tcp)

    def _aim(self, client: Any, name: str, tcp: np.ndarray) -> None:
        position, look_at = preset_view(name, tcp)
        with client.atomic():
            client.camera.position = tuple(position)
            client.camera.look_at = tuple(look_at)

    # -- LiveConsumer (the sensor thread) -------------------------------------------------
    def rebuild(self, world: World, cameras: dict[str, CameraModel]) -> None:
        self._site = world.model.site(world.slave.tcp_site).id

    def show(self, live: LiveFrame) -> None:
        if self._site < 0:
            return
        tcp = np.array(live.snapshot.site_xpos[self._site])
        with self._lock:
            self._tcp = tcp
            now = time.monotonic()
            if not self._following or now - self._followed_at < 1.0 / FOLLOW_HZ:
                return
            self._followed_at = now
            due = [
                cid
                for cid, framed in self._following.items()
                if np.linalg.norm(tcp - framed) >= FOLLOW_MOVE_M
            ]
            for cid in due:
                self._following[cid] = tcp
        clients = self.server.get_clients()
        for cid in due:
            if cid in clients:
                self._aim(clients[cid], "Follow", tcp)
            else:  # the client left
                with self._lock:
                    self._following.pop(cid, None)

"""The studio page served by viser on 127.0.0.1:8080.

What is here now (the foundation): the simulated bench in 3D (slave, master, scenario objects),
live RGB / thermal / depth panes rendered off the physics thread, a status line, and a scenario
picker (scenario, variant, lighting, reset with a new seed). Teleoperation, recording, the
dataset, training and replay tabs arrive with their issues.

Threads: the physics thread owns `World.data` and steps at 1 kHz paced to the wall clock; the
sensor thread renders from snapshots; viser callbacks only set `_requested`.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass

import numpy as np
import viser

from studio.app.scene_view import SceneView
from studio.sim.scenarios import REGISTRY
from studio.sim.scene import LIGHTINGS, World, WorldConfig
from studio.sim.sensors import SensorRig

log = logging.getLogger(__name__)
PANE_HZ = 15.0


@dataclass
class _Shared:
    world: World
    generation: int = 0
    rtf: float = 0.0


class StudioServer:
    def __init__(
        self, *, host: str = "127.0.0.1", port: int = 8080, config: WorldConfig | None = None
    ):
        self.server = viser.ViserServer(
            host=host, port=port, label="Safe-Night Studio", verbose=False
        )
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._requested: WorldConfig | None = None
        self._shared = _Shared(World(config or WorldConfig("hot_cold")))
        self._view = SceneView(self.server, self._shared.world.model)
        self._build_gui()

    def _build_gui(self) -> None:
        gui = self.server.gui
        cfg = self._shared.world.config
        self._status = gui.add_markdown("starting...")
        with gui.add_folder("Scenario"):
            self._scenario = gui.add_dropdown(
                "Scenario", sorted(REGISTRY), initial_value=cfg.scenario
            )
            self._variant = gui.add_dropdown("Variant", REGISTRY[cfg.scenario].variants)
            self._lighting = gui.add_dropdown("Lighting", LIGHTINGS, initial_value=cfg.lighting)
            self._seed = gui.add_number("Seed", initial_value=cfg.seed, step=1)
            reset = gui.add_button("Reset with a new seed")
        with gui.add_folder("Cameras"):
            empty = np.zeros((224, 224, 3), np.uint8)  # until the first frame
            self._panes = {
                k: gui.add_image(empty, label=k, format="jpeg", jpeg_quality=85)
                for k in ("RGB", "Thermal (Iron)", "Depth (Turbo, 0-5 m)")
            }

        @self._scenario.on_update
        def _(_: object) -> None:
            self._variant.options = REGISTRY[self._scenario.value].variants
            self._request(seed=int(self._seed.value))

        @self._variant.on_update
        def _(_: object) -> None:
            self._request(seed=int(self._seed.value))

        @self._lighting.on_update
        def _(_: object) -> None:
            self._request(seed=int(self._seed.value))

        @reset.on_click
        def _(_: object) -> None:
            self._seed.value = int(self._seed.value) + 1  # type: ignore[misc]
            self._request(seed=int(self._seed.value))

    def _request(self, *, seed: int) -> None:
        variant = (
            self._variant.value
            if self._variant.value in REGISTRY[self._scenario.value].variants
            else None
        )
        with self._lock:
            self._requested = WorldConfig(
                self._scenario.value, seed=seed, variant=variant, lighting=self._lighting.value
            )

    # --- threads --------------------------------------------------------------------------------
    def _physics_loop(self) -> None:
        t_wall0, t_sim0 = time.perf_counter(), 0.0
        while not self._stop.is_set():
            with self._lock:
                req, self._requested = self._requested, None
            if req is not None:
                world = World(req)
                self._view.remove()
                self._view = SceneView(self.server, world.model)
                with self._lock:
                    self._shared = _Shared(world, self._shared.generation + 1)
                t_wall0, t_sim0 = time.perf_counter(), 0.0
            world = self._shared.world
            with self._lock:  # snapshots are copied between steps, never mid-step
                world.step(10)
            sim = world.data.time - t_sim0
            ahead = sim - (time.perf_counter() - t_wall0)
            if ahead > 0:
                time.sleep(ahead)
            self._shared.rtf = sim / max(time.perf_counter() - t_wall0, 1e-9)

    def _sensor_loop(self) -> None:
        rig: SensorRig | None = None
        generation = -1
        frame = 0
        while not self._stop.is_set():
            t0 = time.perf_counter()
            shared = self._shared
            if rig is None or shared.generation != generation:
                if rig is not None:
                    rig.close()
                rig, generation = SensorRig(shared.world), shared.generation
            with self._lock:
                snap = shared.world.snapshot()
            f = rig.render(snap, frame)
            frame += 1
            for pane, img in zip(
                self._panes.values(), (f.rgb, f.thermal_rgb, f.depth_rgb), strict=True
            ):
                pane.image = img
            self._view.update(snap)
            w = shared.world
            self._status.content = (
                f"**{w.scenario.name}** / {w.scenario.variant} - *{w.scenario.prompt}*  \n"
                f"sim t = {snap.time:6.2f} s, real-time factor {shared.rtf:4.2f}"
            )
            time.sleep(max(0.0, 1.0 / PANE_HZ - (time.perf_counter() - t0)))
        if rig is not None:
            rig.close()

    def serve_forever(self) -> None:
        threads = [
            threading.Thread(target=self._physics_loop, name="physics", daemon=True),
            threading.Thread(target=self._sensor_loop, name="sensors", daemon=True),
        ]
        for t in threads:
            t.start()
        try:
            while all(t.is_alive() for t in threads):
                time.sleep(0.2)
        finally:
            self._stop.set()
            for t in threads:
                t.join(timeout=2)
            self.server.stop()

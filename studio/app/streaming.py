"""The sensor thread: renders the three views from snapshots and streams them to the page.

At the camera rate (30 Hz, wall clock) it copies the state between two physics steps
(`state.lock`), renders RGB / thermal / depth with its own `SensorRig` (its GL context is bound
to this thread; with a bench file, `studio.hardware.camera_rig` takes the views from the
bench's cameras), hands the frames to an open recording, and updates the live 3D scene and the
panes (viser JPEG-encodes on this thread, never on the physics thread). While the bench holds
(`PhysicsThread.held`: the 3D view shows an episode or a replay) it renders nothing new: the
state it would render has not changed since its last frame. Nor does it render the simulator's
views while no recording is open and no page shows a live pane (`frames_wanted`: the panes are
in another tab, folded or scrolled away): the 3D view and the status still follow the bench.
A bench's cameras are read at their rate whatever is shown, so that their buffers never go
stale.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import mujoco
import numpy as np

from studio.app.physics import PhysicsThread
from studio.app.recording import LiveRecording
from studio.app.state import StudioState
from studio.errors import StudioError
from studio.sim.robot_frames import tf_frames
from studio.sim.scene import World
from studio.sim.sensors import CameraModel, Frames, SensorRig
from studio.teleop.rates import CAMERA_HZ

log = logging.getLogger(__name__)
# The camera rate of recorded episodes (`rates.CAMERA_HZ`): an episode recorded from the page has
# its frames at the rate of one collected headless.
PANE_HZ = float(CAMERA_HZ)


@dataclass(frozen=True)
class LiveFrame:
    """One tick of the live view: the snapshot, its frames, the master target in the world."""

    snapshot: mujoco.MjData
    frames: Frames | None  # None: not rendered (nothing shows or records them)
    T_world_target: np.ndarray | None  # the gizmo's pose; set when moved other than by it
    fps: float
    T_base_target: np.ndarray | None = None  # the master's TCP target in its base frame, always


class LiveConsumer(Protocol):
    def rebuild(self, world: World, cameras: dict[str, CameraModel]) -> None: ...

    def show(self, live: LiveFrame) -> None: ...


class SensorThread(threading.Thread):
    def __init__(
        self,
        state: StudioState,
        physics: PhysicsThread,
        recording: LiveRecording,
        consumers: list[LiveConsumer],
        *,
        pane_hz: float = PANE_HZ,
        rig_factory: Callable[[World], Any] = SensorRig,
        frames_wanted: Callable[[], bool] = lambda: True,
    ):
        super().__init__(name="sensors", daemon=True)
        self.rig_factory = rig_factory  # the simulator's views, or a bench's cameras
        self.state, self.physics, self.recording = state, physics, recording
        self.consumers = consumers
        self.frames_wanted = frames_wanted  # whether a page shows a live pane now
        self.period_s = 1.0 / pane_hz
        self.frames_rendered = 0

    def _open_rig(self, world: World) -> Any:
        try:
            return self.rig_factory(world)
        except StudioError as exc:  # a bench camera missing: the studio still serves
            return self._fall_back(world, exc)

    def _fall_back(self, world: World, exc: Exception) -> SensorRig:
        log.error("bench cameras unavailable: %s", exc)
        self.state.notify("Bench cameras unavailable", f"{exc}; showing the simulator's views")
        self.rig_factory = SensorRig
        return SensorRig(world)

    def run(self) -> None:
        rig: Any = None  # a SensorRig, or anything with its render / cameras / close
        generation, target_version, k, shown = -1, -1, 0, -1
        t_fps, n_fps, fps = time.perf_counter(), 0, 0.0
        while not self.state.stop.is_set():
            t0 = time.perf_counter()
            ph = self.physics
            with self.state.lock:
                world, gen = ph.world, ph.generation
            if gen != generation:
                if rig is not None:
                    rig.close()
                rig = self._open_rig(world)
                cameras = rig.cameras()
                with self.state.lock:
                    if ph.generation == gen:
                        ph.cameras = cameras
                for c in self.consumers:
                    c.rebuild(world, cameras)
                generation, target_version = gen, -1
            assert rig is not None
            if ph.held.is_set() and shown == generation:
                time.sleep(self.period_s)
                continue
            T_target = None
            T_base_target: np.ndarray | None = None
            with self.state.lock:
                if ph.generation != generation:
                    continue
                snap = world.snapshot()
                T_base_target = ph.session.master.T_base_target.copy()
                t_session_ns = ph.session.t_ns
                if self.state.master_target_version != target_version:
                    target_version = self.state.master_target_version
                    # drawn on the slave's target ghost (its base is the world origin), where
                    # the slave will go, not on the master far from the objects
                    T_target = ph.session.master.T_base_target.copy()
            frames: Frames | None = None
            recording = self.recording.sink is not None
            if recording or not _on_demand(rig) or self.frames_wanted():
                try:
                    frames = rig.render(snap, k)
                except StudioError as exc:  # a bench camera gone: go on with the simulator's
                    rig.close()
                    rig = self._fall_back(world, exc)
                    frames = rig.render(snap, k)
                k += 1
                n_fps += 1
            if recording and frames is not None:
                tf = tf_frames(world.model, snap, world.slave.tcp_site, world.moving_objects)
                self.recording.add_frames(t_session_ns, tf, frames)
            if time.perf_counter() - t_fps >= 1.0:
                fps = n_fps / (time.perf_counter() - t_fps)
                t_fps, n_fps = time.perf_counter(), 0
                self.state.update_status(pane_fps=fps)
            live = LiveFrame(snap, frames, T_target, fps, T_base_target)
            for c in self.consumers:
                try:
                    c.show(live)
                except Exception:  # a page element that fails must not stop the cameras
                    log.exception("live view update failed")
            self.frames_rendered += frames is not None
            shown = generation
            time.sleep(max(0.0, self.period_s - (time.perf_counter() - t0)))
        if rig is not None:
            rig.close()


def _on_demand(rig: Any) -> bool:
    """Whether `rig` renders only when asked (the simulator's), so that a frame nobody needs can
    be skipped; a bench's cameras stream whether read or not."""
    return isinstance(rig, SensorRig)

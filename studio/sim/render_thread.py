"""The three views rendered one camera frame behind, on their own thread (batch sessions).

A batch teleop session (`safenight collect`, `safenight bench teleop`) spends most of its time
in two things that do not depend on each other within a camera period: the 1 kHz physics +
master IK loop, and rendering the views of the state at the last camera tick. MuJoCo's
`mjr_render` / `mjr_readPixels` and OpenCV release the GIL, so `RenderThread` renders on a
worker thread that owns the GL context while the caller steps on:

    tick k:  copy MjData (mj_copyData, ~3 us) -> worker renders frame k
             the caller steps physics for one camera period
    tick k+1: wait for frame k (long done) -> hand it out with its own timestamp t_k
              -> copy MjData -> worker renders frame k+1 ...

Frames are bit-identical to `SensorRig.render` of the same state (the worker renders a copy of
it) and come out in order, each with the simulated timestamp of the state it shows; only *when*
the caller receives them moves, by one camera period. Anything that must act on the newest
frame (a closed-loop policy rollout) renders synchronously with `SensorRig` instead.
"""

from __future__ import annotations

from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

import mujoco
import numpy as np

from studio.sim.scene import World
from studio.sim.sensors import CameraModel, Frames, SensorConfig, SensorRig


class RenderThread:
    """A `SensorRig` living on one worker thread, at most one frame in flight.

    `submit(data, frame_index, tag)` starts rendering a copy of `data` and returns the frame
    submitted before it as `(tag, Frames)` (or None for the first); `drain()` returns the one
    still in flight. `close()` drains nothing: call `drain()` first to keep the last frame.
    """

    def __init__(self, world: World, config: SensorConfig | None = None):
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="render")
        # The GL context is created, made current and used on the worker thread only.
        self._rig: SensorRig = self._pool.submit(SensorRig, world, config).result()
        self._model = world.model
        self._copy = mujoco.MjData(world.model)  # free again once the previous frame is done
        self._pending: tuple[Any, Future[Frames]] | None = None
        self.config = self._rig.config

    def submit(self, data: mujoco.MjData, frame_index: int, tag: Any) -> tuple[Any, Frames] | None:
        done = self.drain()
        mujoco.mj_copyData(self._copy, self._model, data)
        self._pending = (tag, self._pool.submit(self._rig.render, self._copy, frame_index))
        return done

    def drain(self) -> tuple[Any, Frames] | None:
        """Wait for the frame in flight, if any, and return it as `(tag, Frames)`."""
        if self._pending is None:
            return None
        tag, future = self._pending
        self._pending = None
        return tag, future.result()

    def cameras(self) -> dict[str, CameraModel]:
        return self._pool.submit(self._rig.cameras).result()

    def camera_pose(self, camera: str) -> np.ndarray:
        return self._pool.submit(self._rig.camera_pose, camera).result()

    def close(self) -> None:
        if self._pending is not None:
            self._pending[1].cancel()
            self._pending = None
        try:
            self._pool.submit(self._rig.close).result()
        finally:
            self._pool.shutdown(wait=True)

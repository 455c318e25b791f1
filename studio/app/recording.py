"""The Record / Stop / Discard lifecycle of the live studio, through the teleop recorder calls.

The physics thread streams joints and actions (the `TeleopSession` sink); camera frames and
the slave EE transform come from the sensor thread (the recorder's finding: JPEG and copies of
frames stay off the control loop). Both threads write to the same `recorder.Recorder`; `lock`
orders their calls against begin / save / discard, which run on the physics thread (begin) and
on a saver thread (save, discard), so the control loop never waits for the disk.

Episode time: the session's clock keeps running across episodes, so the sink subtracts the
session time at which recording began (`t0_ns`, on a 100 ms policy tick, so the 500 Hz, 1 kHz
and 10 Hz grids start at 0) and drops what fell before it.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Mapping
from dataclasses import replace
from typing import Any

import numpy as np
import numpy.typing as npt

from recorder import Recorder, RecorderError
from studio.sim.scene import World
from studio.sim.sensors import CameraModel, Frames
from studio.teleop.episode import episode_meta
from studio.teleop.sink import offer_episode_start, offer_frames

log = logging.getLogger(__name__)
AUTO_NOTE = "auto-labelled by the scenario's success predicate when recording stopped"


class OffsetSink:
    """A `TeleopSink` forwarding to `recorder` with times shifted to the episode start."""

    def __init__(self, recorder: Recorder, t0_ns: int) -> None:
        self.recorder, self.t0_ns = recorder, t0_ns

    def _t(self, t_ns: int) -> int:
        return t_ns - self.t0_ns

    def add_master_joints(self, t_ns: int, q: npt.ArrayLike, gripper: float) -> bool:
        t = self._t(t_ns)
        return t >= 0 and self.recorder.add_master_joints(t, q, gripper)

    def add_slave_command(self, t_ns: int, q: npt.ArrayLike, gripper: float) -> bool:
        t = self._t(t_ns)
        return t >= 0 and self.recorder.add_slave_command(t, q, gripper)

    def add_slave_state(
        self, t_ns: int, q: npt.ArrayLike, dq: npt.ArrayLike, tau: npt.ArrayLike, width: float
    ) -> bool:
        t = self._t(t_ns)
        return t >= 0 and self.recorder.add_slave_state(t, q, dq, tau, width)

    def add_camera_frames(self, t_ns: int, **views: Any) -> bool:
        t = self._t(t_ns)
        return t >= 0 and self.recorder.add_camera_frames(t, **views)

    def add_transforms(
        self,
        t_ns: int,
        T_parent_frames: Mapping[str, np.ndarray | tuple[str, np.ndarray]],
        **kw: Any,
    ) -> bool:
        t = self._t(t_ns)
        return t >= 0 and self.recorder.add_transforms(t, T_parent_frames, **kw)

    def add_action(self, t_ns: int, action: npt.ArrayLike) -> bool:
        t = self._t(t_ns)
        return t >= 0 and self.recorder.add_action(t, action)

    def add_safety_filter(self, t_ns: int, **record: Any) -> bool:  # TeleopSink's keywords
        t = self._t(t_ns)
        return t >= 0 and self.recorder.add_safety_filter(t, **record)


class LiveRecording:
    """One recorder for the studio's episodes folder; at most one episode open at a time."""

    def __init__(self, recorder: Recorder, on_saved: Callable[[str, str], None]) -> None:
        self.recorder = recorder
        self.lock = threading.Lock()
        self.sink: OffsetSink | None = None  # set while an episode is open
        self._on_saved = on_saved  # (what happened, message) -> notify the page
        self._saver: threading.Thread | None = None

    @property
    def busy(self) -> bool:
        """An episode is open or still being saved."""
        return self.sink is not None or (self._saver is not None and self._saver.is_alive())

    def begin(
        self,
        world: World,
        cameras: Mapping[str, CameraModel],
        t0_ns: int,
        *,
        operator: str,
        **meta: Any,
    ) -> OffsetSink:
        """(physics thread) open an episode at session time t0_ns; returns the session sink.
        `meta`: EpisodeMeta fields to set (a correction's checkpoint and corrects)."""
        with self.lock:
            self.recorder.begin_episode(replace(episode_meta(world, operator=operator), **meta))
            sink = OffsetSink(self.recorder, t0_ns)
            offer_episode_start(self.recorder, world, cameras)
            self.sink = sink
        return sink

    def add_frames(
        self,
        t_session_ns: int,
        transforms: Mapping[str, np.ndarray | tuple[str, np.ndarray]],
        frames: Frames,
    ) -> None:
        """(sensor thread) one camera tick of the open episode, if any: its views and its
        `/tf` frames (studio.sim.robot_frames.tf_frames)."""
        with self.lock:
            sink = self.sink
            if sink is None:
                return
            offer_frames(sink, t_session_ns, frames)
            sink.add_transforms(t_session_ns, transforms)

    def end(self, *, keep: bool, wait: bool = False, success: bool | None = None) -> None:
        """Close the open episode (saved, or discarded to trash/) on a saver thread; a saved
        one is labelled by `success`, the scenario's predicate when it stopped (None: not)."""
        with self.lock:
            if self.sink is None:
                return
            self.sink = None  # from here on neither thread adds to this episode
        self._saver = threading.Thread(
            target=self._finish, args=(keep, success), name="episode-saver", daemon=False
        )
        self._saver.start()
        if wait:
            self._saver.join()

    def _finish(self, keep: bool, success: bool | None) -> None:
        with self.lock:
            try:
                if keep:
                    s = self.recorder.save_episode()
                    if success is not None:  # as collect labels; the Dataset tab relabels
                        label = "success" if success else "failure"
                        self.recorder.catalog.set_label(s.episode_id, label, note=AUTO_NOTE)
                    msg = f"{s.episode_id}: {s.duration_s:.1f} s, {s.messages}"
                    log.info("saved %s", msg)
                    self._on_saved("saved", f"{s.episode_id} ({s.duration_s:.1f} s)")
                else:
                    path = self.recorder.discard_episode()
                    self._on_saved("discarded", f"moved to {path}")
            except RecorderError as exc:
                log.error("%s", exc)
                self._on_saved("error", str(exc))

    def close(self) -> None:
        """Save an open episode and finalize the recorder (server exit). Idempotent."""
        self.end(keep=True, wait=True)
        if self._saver is not None:
            self._saver.join()
        with self.lock:
            self.recorder.finalize()

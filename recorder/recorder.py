"""Recorder: the sink the teleop pipeline and policy replay call, one episode at a time.

Lifecycle: `Recorder.create(root)` -> `begin_episode(meta)` -> `add_*()` ... ->
`save_episode()` (or `discard_episode()`) -> next episode ... -> `finalize()` (idempotent).
Every `add_*` copies its arrays and returns at once; it never waits for the disk (unless
`RecorderConfig.on_backlog == "block"`, for unpaced batch collection). Times given to `add_*`
are simulated ns from the episode start and must not decrease per topic; the file's log times
are those plus the episode's wall-clock origin (`EpisodeMeta.time_origin_ns`).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
import numpy.typing as npt

from recorder import files, topics
from recorder.catalog import Catalog
from recorder.config import RecorderConfig
from recorder.errors import RecorderError, RecorderInputError, RecordingStoppedError
from recorder.metadata import EpisodeMeta
from recorder.scene import MeshPart
from recorder.writer import EpisodeWriter

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class EpisodeSummary:
    """What save_episode() wrote. messages: topic -> count."""

    episode_id: str
    path: Path
    duration_s: float
    messages: dict[str, int] = field(default_factory=dict)


def _vec(x: Any, n: int, what: str) -> np.ndarray:
    a = np.array(x, dtype=np.float64)  # a copy: the caller may reuse its buffer
    if a.shape != (n,):
        raise RecorderInputError(f"{what} must have shape ({n},), got {a.shape}")
    return a


class Recorder:
    """Writes episodes into a dataset folder and keeps its catalog up to date."""

    def __init__(self, root: Path, config: RecorderConfig) -> None:
        self.root = root
        self.config = config
        self.catalog = Catalog.open(root)
        self._ep: EpisodeWriter | None = None
        self._last_t: dict[str, int] = {}
        self._static_tf: dict[str, tuple[str, np.ndarray]] = {}
        self._raw_seen: dict[str, int] = {}  # raw frames offered per topic (raw_every)
        self._stopped: str | None = None
        self._finalized = False

    @classmethod
    def create(cls, root: str | Path, *, config: RecorderConfig | None = None) -> Recorder:
        root = Path(root)
        root.mkdir(parents=True, exist_ok=True)
        return cls(root, config or RecorderConfig())

    # ---- lifecycle ----------------------------------------------------------------------

    @property
    def recording(self) -> bool:
        """True between begin_episode() and save/discard, until a stop."""
        return self._ep is not None and self._stopped is None and self._ep.error is None

    @property
    def stopped_reason(self) -> str | None:
        """Why the current episode stopped recording early, or None."""
        if self._ep is not None and self._ep.error:
            return self._ep.error
        return self._stopped

    def begin_episode(self, meta: EpisodeMeta) -> Path:
        """Open a new episode file (`.mcap.part` until saved); returns its path."""
        if self._finalized:
            raise RecorderError("this Recorder was finalized; create a new one with create()")
        if self._ep is not None:
            raise RecorderError("an episode is open; call save_episode() or discard_episode()")
        if meta.time_origin_ns is None:
            meta = replace(meta, time_origin_ns=time.time_ns())
        part, fd = files.claim_part(self.root)
        self._ep = EpisodeWriter(part, fd, meta, self.config)
        self._last_t = {}
        self._static_tf = {}
        self._raw_seen = {}
        self._stopped = None
        log.info("recording %s", part)
        return part

    def save_episode(self, *, note: str = "") -> EpisodeSummary:
        """Close the episode, give it its final name and catalog it.

        Raises RecordingStoppedError (after keeping the file) if recording stopped early.
        """
        ep = self._require_episode("save_episode")
        self._ep = None
        ep.close()
        if not ep.finished:
            raise RecordingStoppedError(
                f"recording stopped: {ep.error}; the file written so far is kept at {ep.part}; "
                f"recover it with `safenight dataset check {self.root} --repair`"
            )
        path = files.publish(ep.part)
        stopped = self._stopped
        row = self.catalog.index_file(path, note=note or (f"stopped: {stopped}" if stopped else ""))
        summary = EpisodeSummary(row.episode_id, path, row.duration_s, dict(row.messages))
        if stopped:
            raise RecordingStoppedError(
                f"recording stopped: {stopped}; the {summary.duration_s:.1f} s written so far "
                f"are kept as {path.name}"
            )
        return summary

    def discard_episode(self) -> Path:
        """Close the episode and move it to trash/ (nothing is deleted)."""
        ep = self._require_episode("discard_episode")
        self._ep = None
        ep.close()
        return files.move_aside(ep.part, files.TRASH)

    def finalize(self) -> None:
        """Save an open episode and close the catalog. Idempotent."""
        if self._finalized:
            return
        try:
            if self._ep is not None:
                self.save_episode(note="saved by finalize()")
        finally:
            self._finalized = True
            self.catalog.close()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(
        self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None
    ) -> None:
        if self._ep is not None and ev is not None:  # keep what was recorded (lerobot #2495)
            try:
                self.save_episode(note=f"aborted by {et.__name__ if et else 'error'}: {ev}")
            except RecorderError as exc:
                log.error("%s", exc)
        self.finalize()

    # ---- sink ---------------------------------------------------------------------------

    def add_master_joints(self, t_ns: int, q: npt.ArrayLike, gripper: float) -> bool:
        """Master arm reading (500 Hz). q: (7,) [rad]; gripper: command 0/1 or width [m]."""
        return self._joints(topics.MASTER_JOINT_STATES, t_ns, q, gripper, None, None)

    def add_slave_command(self, t_ns: int, q: npt.ArrayLike, gripper: float) -> bool:
        """Slave joint command (1 kHz). q: (7,) [rad]; gripper: command 0 open / 1 closed."""
        return self._joints(topics.SLAVE_JOINT_COMMANDS, t_ns, q, gripper, None, None)

    def add_slave_state(
        self,
        t_ns: int,
        q: npt.ArrayLike,
        dq: npt.ArrayLike,
        tau: npt.ArrayLike,
        gripper_width: float,
    ) -> bool:
        """Slave joint state (1 kHz). q [rad], dq [rad/s], tau [N m]: (7,); gripper_width [m]."""
        return self._joints(topics.SLAVE_JOINT_STATES, t_ns, q, gripper_width, dq, tau)

    def add_camera_frames(
        self,
        t_ns: int,
        *,
        rgb: np.ndarray | None = None,
        thermal: np.ndarray | None = None,
        depth: np.ndarray | None = None,
        temperature_c: np.ndarray | None = None,
        depth_m: np.ndarray | None = None,
    ) -> bool:
        """One camera tick. rgb/thermal/depth: (H, W, 3) uint8 RGB pseudo-colour;
        temperature_c: (H, W) float32 [degC]; depth_m: (H, W) float32 [m]. None = not sent."""
        ok = True
        for view, img in (("rgb", rgb), ("thermal", thermal), ("depth", depth)):
            if img is not None:
                a = np.array(img, dtype=np.uint8)
                if a.ndim != 3 or a.shape[2] != 3:
                    raise RecorderInputError(f"{view} must be (H, W, 3) uint8, got {a.shape}")
                topic, frame = topics.VIEWS[view]
                ok &= self._submit(("image", topic, t_ns, frame, a), a.nbytes)
        if self.config.record_raw:
            for topic, frame, arr in (
                (topics.THERMAL_TEMPERATURE, topics.FRAME_THERMAL, temperature_c),
                (topics.DEPTH_METERS, topics.FRAME_RGBD, depth_m),
            ):
                if arr is not None:
                    a = np.array(arr, dtype=np.float32)
                    if a.ndim != 2:
                        raise RecorderInputError(
                            f"{topic} image must be (H, W) float32, got {a.shape}"
                        )
                    seen = self._raw_seen.get(topic, 0)
                    self._raw_seen[topic] = seen + 1
                    if seen % self.config.raw_every == 0:  # the first frame always
                        ok &= self._submit(("raw", topic, t_ns, frame, a), a.nbytes)
        return ok

    def add_calibration(
        self, t_ns: int, frame_id: str, K: np.ndarray, width: int, height: int
    ) -> bool:
        """Camera intrinsics for frame `rgbd_camera` or `thermal_camera`. K: (3, 3) [px]."""
        by_frame = topics.CALIBRATION_TOPIC_BY_FRAME
        if frame_id not in by_frame:
            raise RecorderInputError(
                f"calibration frame_id {frame_id!r}; accepted: {sorted(by_frame)}"
            )
        Km = np.array(K, dtype=np.float64)
        if Km.shape != (3, 3):
            raise RecorderInputError(f"K must have shape (3, 3), got {Km.shape}")
        topic = topics.CALIBRATION_TOPIC_BY_FRAME[frame_id]
        return self._submit(("calibration", topic, t_ns, frame_id, Km, width, height), 200)

    def add_transforms(
        self,
        t_ns: int,
        T_parent_frames: Mapping[str, np.ndarray | tuple[str, np.ndarray]],
        *,
        parent: str = topics.FRAME_WORLD,
        static: bool = False,
    ) -> bool:
        """Poses of frames (e.g. rgbd_camera, thermal_camera, slave_ee) in `parent`: 4x4 [m];
        a value `(other_parent, T)` gives that frame its own parent (a link in the arm's tree).

        `static` frames (the cameras) are written now and again in every later `/tf` message
        of the episode, so a viewer that seeks anywhere has them."""
        tfs: dict[str, tuple[str, np.ndarray]] = {}
        for child, value in T_parent_frames.items():
            own, M = value if isinstance(value, tuple) else (parent, value)
            Mm = np.array(M, dtype=np.float64)
            if Mm.shape != (4, 4):
                raise RecorderInputError(f"T_{own}_{child} must have shape (4, 4), got {Mm.shape}")
            tfs[child] = (own, Mm)
        if static:
            self._static_tf.update(tfs)
        tfs = {**self._static_tf, **tfs}
        return self._submit(("tf", topics.TF, t_ns, tfs), 200 * len(tfs))

    def add_robot_model(self, t_ns: int, parts: Sequence[MeshPart]) -> bool:
        """The robot's meshes on its link frames (`/robot`), once per episode: each part moves
        with its `frame_id` on `/tf`, which add_transforms must then carry at camera rate."""
        parts = list(parts)
        for p in parts:
            v, f = np.asarray(p.vertices), np.asarray(p.faces)
            if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
                raise RecorderInputError(
                    f"mesh of {p.frame_id!r}: vertices (V, 3) and faces (F, 3) expected, got "
                    f"{v.shape} and {f.shape}"
                )
        nbytes = sum(50 * len(p.faces) for p in parts)
        return self._submit(("robot", topics.ROBOT, t_ns, parts), nbytes)

    def add_action(self, t_ns: int, action: npt.ArrayLike) -> bool:
        """Action at the policy rate: (7,) = EE delta [m] (3), axis-angle [rad] (3), gripper."""
        a = _vec(action, topics.ACTION_DIM, "action")
        return self._submit(("action", topics.ACTION, t_ns, a), 100)

    def add_safety_filter(
        self,
        t_ns: int,
        *,
        dq_nominal: npt.ArrayLike,
        dq_safe: npt.ArrayLike,
        intervened: bool,
        intervention: float,
        active_constraints: Sequence[str] = (),
        violation_steps: int | None = None,
        penetration_m: float = 0.0,
        touched: Sequence[str] = (),
    ) -> bool:
        """One CBF-QP step in a replay: nominal vs executed joint displacement (7,) [rad];
        with `violation_steps`, what the simulator measured since the previous step: physics
        steps with the robot > 1 mm inside an obstacle, the deepest penetration [m], and the
        (robot geom / obstacle) pairs that touched."""
        item = (
            "safety",
            topics.SAFETY_FILTER,
            t_ns,
            _vec(dq_nominal, topics.N_ARM, "dq_nominal"),
            _vec(dq_safe, topics.N_ARM, "dq_safe"),
            bool(intervened),
            float(intervention),
            tuple(str(c) for c in active_constraints),
            None
            if violation_steps is None
            else (int(violation_steps), float(penetration_m), tuple(str(t) for t in touched)),
        )
        return self._submit(item, 300)

    # ---- internals ----------------------------------------------------------------------

    def _require_episode(self, what: str) -> EpisodeWriter:
        if self._ep is None:
            raise RecorderError(f"{what}() needs an open episode; call begin_episode(meta) first")
        return self._ep

    def _joints(self, topic: str, t_ns: int, q: Any, grip: float, dq: Any, tau: Any) -> bool:
        item = (
            "joints",
            topic,
            t_ns,
            _vec(q, topics.N_ARM, f"{topic} q"),
            float(grip),
            None if dq is None else _vec(dq, topics.N_ARM, f"{topic} dq"),
            None if tau is None else _vec(tau, topics.N_ARM, f"{topic} tau"),
        )
        return self._submit(item, 200)

    def _submit(self, item: tuple[Any, ...], nbytes: int) -> bool:
        """Queue one item; False once recording has stopped (the caller may keep calling)."""
        ep = self._require_episode("add_*")
        if self._stopped is not None or ep.error is not None:
            return False
        topic, t_ns = item[1], item[2]
        last = self._last_t.get(topic)
        if t_ns < 0 or (last is not None and t_ns < last):
            raise RecorderInputError(
                f"{topic}: time {t_ns} ns goes backwards (last {last} ns); log times are "
                "simulated ns from the episode start and must not decrease"
            )
        self._last_t[topic] = t_ns
        if not ep.submit(item, nbytes):
            self._stopped = (
                f"the disk did not keep up at t={t_ns / 1e9:.2f} s (write queue full: "
                f"{ep.backlog.nbytes / 1e6:.0f} MB, {len(ep.backlog)} items)"
            )
            log.error("recording stopped: %s", self._stopped)
            ep.stop_reason = self._stopped
            return False
        return True

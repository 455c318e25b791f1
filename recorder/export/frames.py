"""What both LeRobot exports share: the selection, the settings, and one episode resampled.

Native-rate streams are resampled to `fps` by zero-order hold (EpisodeReader.sample), the trim
is honoured, and the safety filter's interventions become a per-frame boolean column.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from recorder import sidecar, topics
from recorder.catalog import EpisodeRow
from recorder.dataset import Dataset
from recorder.errors import RecorderError, RecorderInputError
from recorder.export import lerobot_meta as meta
from recorder.export.video import even_shape
from recorder.reader import EpisodeReader

STATS_IMAGE_FRAMES = 64

Progress = Callable[[EpisodeRow, int, int], None]


@dataclass(frozen=True)
class ExportConfig:
    """fps: export rate [Hz], whole (LeRobot's `fps` is an int); labels: which episodes go in;
    views: which videos are written."""

    fps: int = 30
    labels: tuple[str, ...] = (sidecar.SUCCESS,)
    views: tuple[str, ...] = tuple(topics.VIEWS)
    robot_type: str = "franka_panda"
    chunks_size: int = 1000
    crf: int = 18

    def __post_init__(self) -> None:
        fps = self.fps
        if isinstance(fps, bool) or not isinstance(fps, (int, float)) or fps != int(fps):
            raise RecorderInputError(f"ExportConfig.fps {fps!r}; accepted: a whole number 1..1000")
        if not 1 <= fps <= 1000:
            raise RecorderInputError(f"ExportConfig.fps {fps!r}; accepted: a whole number 1..1000")
        object.__setattr__(self, "fps", int(fps))
        bad = [lb for lb in self.labels if lb not in sidecar.LABELS]
        if bad or not self.labels:
            raise RecorderInputError(
                f"ExportConfig.labels {self.labels!r}; accepted: {list(sidecar.LABELS)}"
            )
        bad = [v for v in self.views if v not in topics.VIEWS]
        if bad or not self.views:
            raise RecorderInputError(
                f"ExportConfig.views {self.views!r}; accepted: {list(topics.VIEWS)}"
            )


@dataclass(frozen=True)
class ExportSummary:
    out: Path
    episodes: int
    frames: int
    seconds: float

    @property
    def frames_per_s(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else 0.0


@dataclass
class Episode:
    """One resampled episode: its per-frame columns (images only as a subsample for stats)."""

    row: EpisodeRow
    state: list[np.ndarray] = field(default_factory=list)
    action: list[np.ndarray] = field(default_factory=list)
    intervened: list[bool] = field(default_factory=list)
    stats_images: dict[str, list[np.ndarray]] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.state)

    def table(self, ep_index: int, first_index: int, task: int, fps: int) -> pa.Table:
        n = len(self.state)
        state, action = np.stack(self.state), np.stack(self.action)
        cols: dict[str, Any] = {
            "observation.state": pa.FixedSizeListArray.from_arrays(
                state.reshape(-1), state.shape[1]
            ),
            "action": pa.FixedSizeListArray.from_arrays(action.reshape(-1), action.shape[1]),
            meta.INTERVENED: pa.array(self.intervened, pa.bool_()),
            "timestamp": pa.array(np.arange(n, dtype=np.float32) / np.float32(fps), pa.float32()),
            "frame_index": pa.array(np.arange(n), pa.int64()),
            "episode_index": pa.array(np.full(n, ep_index), pa.int64()),
            "index": pa.array(np.arange(first_index, first_index + n), pa.int64()),
            "task_index": pa.array(np.full(n, task), pa.int64()),
            meta.TASK_ANNOTATION: pa.array(np.full(n, task), pa.int64()),
        }
        return pa.table(cols)

    def stats(self, table: pa.Table) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for name in table.column_names:
            col = table.column(name).combine_chunks()
            if isinstance(col.type, pa.FixedSizeListType):
                values = col.flatten().to_numpy().reshape(len(col), col.type.list_size)
            else:
                values = np.asarray(col.to_numpy(zero_copy_only=False), dtype=np.float64)[:, None]
            out[name] = meta.array_stats(values)
        for v, frames in self.stats_images.items():
            out[meta.video_key(v)] = meta.image_stats(frames)
        return out


def selected_rows(ds: Dataset, out: Path, cfg: ExportConfig) -> list[EpisodeRow]:
    """The episodes to export; refuses a used folder and an empty selection."""
    if out.exists() and any(out.iterdir()):
        raise RecorderError(f"export folder {str(out)!r} is not empty; give a new folder")
    rows, _ = ds.episodes()
    rows = [r for r in rows if r.label in cfg.labels]
    if not rows:
        raise RecorderError(
            f"no episodes labelled {list(cfg.labels)} in {ds.root}; label some with "
            "`safenight dataset label DIR EPISODE --success`, or export with --all"
        )
    return rows


def resample(
    ds: Dataset,
    row: EpisodeRow,
    cfg: ExportConfig,
    on_frame: Callable[[str, np.ndarray], None],
    shapes: dict[str, tuple[int, int]],
) -> Episode:
    """Resample one episode at cfg.fps; each view's frame goes to on_frame(view, image)."""
    views = list(cfg.views)
    ep = Episode(row, stats_images={v: [] for v in views})
    stride = max(1, int(row.duration_s * cfg.fps) // STATS_IMAGE_FRAMES)
    with EpisodeReader.open(ds.path(row)) as reader:
        for f in reader.sample(
            cfg.fps, start_s=row.trim_start_s, end_s=row.trim_end_s, views=views
        ):
            s = np.zeros(len(meta.STATE_NAMES), np.float32)
            if f.state is not None:
                s[:7], s[7] = f.state.position, f.state.gripper
            ep.state.append(s)
            ep.action.append(np.asarray(f.action, np.float32))
            ep.intervened.append(f.intervened)
            for v in views:
                on_frame(v, f.images[v])
                if f.index % stride == 0:
                    ep.stats_images[v].append(f.images[v])
                shapes.setdefault(v, even_shape(*f.images[v].shape[:2]))
    if not len(ep):
        raise RecorderError(f"{row.episode_id}: the trim leaves no frame at {cfg.fps} fps")
    return ep


def feed(writers: dict[str, Any]) -> Callable[[str, np.ndarray], None]:
    """on_frame for resample(): each view's frame to its video writer."""

    def on_frame(view: str, image: np.ndarray) -> None:
        writers[view].add(image)

    return on_frame

"""Export labelled episodes to a LeRobot v2.1 dataset (the version GR00T N1.5 reads).

Native-rate streams are resampled to `fps` by zero-order hold (EpisodeReader.sample), the
trim is honoured, and the safety filter's interventions become a per-frame boolean column.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from recorder import sidecar, topics
from recorder.catalog import EpisodeRow
from recorder.dataset import Dataset
from recorder.errors import RecorderError
from recorder.export import lerobot_meta as meta
from recorder.export.video import Mp4Writer, even_shape
from recorder.reader import AlignedFrame, EpisodeReader

STATS_IMAGE_FRAMES = 64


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
            raise ValueError(f"ExportConfig.fps {fps!r}; accepted: a whole number 1..1000")
        if not 1 <= fps <= 1000:
            raise ValueError(f"ExportConfig.fps {fps!r}; accepted: a whole number 1..1000")
        object.__setattr__(self, "fps", int(fps))
        bad = [lb for lb in self.labels if lb not in sidecar.LABELS]
        if bad or not self.labels:
            raise ValueError(
                f"ExportConfig.labels {self.labels!r}; accepted: {list(sidecar.LABELS)}"
            )
        bad = [v for v in self.views if v not in topics.VIEWS]
        if bad or not self.views:
            raise ValueError(f"ExportConfig.views {self.views!r}; accepted: {list(topics.VIEWS)}")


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
class _Columns:
    """Per-frame values kept while the videos stream to disk; images only a subsample."""

    state: list[np.ndarray]
    action: list[np.ndarray]
    intervened: list[bool]
    stats_images: dict[str, list[np.ndarray]]

    def add(self, f: AlignedFrame) -> None:
        s = np.zeros(len(meta.STATE_NAMES), np.float32)
        if f.state is not None:
            s[:7], s[7] = f.state.position, f.state.gripper
        self.state.append(s)
        self.action.append(np.asarray(f.action, np.float32))
        self.intervened.append(f.intervened)


def _table(c: _Columns, ep_index: int, first_index: int, task: int, fps: float) -> pa.Table:
    n = len(c.state)
    state, action = np.stack(c.state), np.stack(c.action)
    cols: dict[str, Any] = {
        "observation.state": pa.FixedSizeListArray.from_arrays(state.reshape(-1), state.shape[1]),
        "action": pa.FixedSizeListArray.from_arrays(action.reshape(-1), action.shape[1]),
        meta.INTERVENED: pa.array(c.intervened, pa.bool_()),
        "timestamp": pa.array(np.arange(n, dtype=np.float32) / np.float32(fps), pa.float32()),
        "frame_index": pa.array(np.arange(n), pa.int64()),
        "episode_index": pa.array(np.full(n, ep_index), pa.int64()),
        "index": pa.array(np.arange(first_index, first_index + n), pa.int64()),
        "task_index": pa.array(np.full(n, task), pa.int64()),
        meta.TASK_ANNOTATION: pa.array(np.full(n, task), pa.int64()),
    }
    return pa.table(cols)


def _stats(table: pa.Table, images: dict[str, list[np.ndarray]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name in table.column_names:
        col = table.column(name).combine_chunks()
        if isinstance(col.type, pa.FixedSizeListType):
            values = col.flatten().to_numpy().reshape(len(col), col.type.list_size)
        else:
            values = np.asarray(col.to_numpy(zero_copy_only=False), dtype=np.float64)[:, None]
        out[name] = meta.array_stats(values)
    for v, frames in images.items():
        out[meta.video_key(v)] = meta.image_stats(frames)
    return out


def _jsonl(path: Path, rows: list[dict[str, Any]]) -> None:
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))


def export_lerobot(
    ds: Dataset,
    out: Path,
    config: ExportConfig | None = None,
    progress: Callable[[EpisodeRow, int, int], None] | None = None,
) -> ExportSummary:
    """Write `out` (must not exist or be empty). progress(row, done, total) after each episode."""
    cfg = config or ExportConfig()
    if out.exists() and any(out.iterdir()):
        raise RecorderError(f"export folder {str(out)!r} is not empty; give a new folder")
    rows, _ = ds.episodes()
    rows = [r for r in rows if r.label in cfg.labels]
    if not rows:
        raise RecorderError(
            f"no episodes labelled {list(cfg.labels)} in {ds.root}; label some with "
            "`safenight dataset label DIR EPISODE --success`, or export with --all"
        )
    views = list(cfg.views)
    (out / "meta").mkdir(parents=True, exist_ok=True)
    tasks: dict[str, int] = {}
    episodes_meta: list[dict[str, Any]] = []
    stats_meta: list[dict[str, Any]] = []
    shapes: dict[str, tuple[int, int]] = {}
    total, t_start = 0, time.perf_counter()
    for ep_index, row in enumerate(rows):
        chunk = ep_index // cfg.chunks_size
        videos = {
            v: Mp4Writer(
                out
                / meta.VIDEO_PATH.format(
                    episode_chunk=chunk, video_key=meta.video_key(v), episode_index=ep_index
                ),
                cfg.fps,
                crf=cfg.crf,
            )
            for v in views
        }
        cols = _Columns([], [], [], {v: [] for v in views})
        stride = max(1, int(row.duration_s * cfg.fps) // STATS_IMAGE_FRAMES)
        with EpisodeReader.open(ds.path(row)) as ep:
            for f in ep.sample(
                cfg.fps, start_s=row.trim_start_s, end_s=row.trim_end_s, views=views
            ):
                cols.add(f)
                for v in views:
                    videos[v].add(f.images[v])
                    if f.index % stride == 0:
                        cols.stats_images[v].append(f.images[v])
                    shapes.setdefault(v, even_shape(*f.images[v].shape[:2]))
        n = len(cols.state)
        for v in views:
            videos[v].close()
        if n == 0:
            raise RecorderError(f"{row.episode_id}: the trim leaves no frame at {cfg.fps} fps")
        task = tasks.setdefault(row.prompt, len(tasks))
        table = _table(cols, ep_index, total, task, cfg.fps)
        data_path = out / meta.DATA_PATH.format(episode_chunk=chunk, episode_index=ep_index)
        data_path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(table, data_path)
        episodes_meta.append({"episode_index": ep_index, "tasks": [row.prompt], "length": n})
        stats_meta.append({"episode_index": ep_index, "stats": _stats(table, cols.stats_images)})
        total += n
        if progress is not None:
            progress(row, ep_index + 1, len(rows))
    _jsonl(out / "meta" / "episodes.jsonl", episodes_meta)
    _jsonl(out / "meta" / "episodes_stats.jsonl", stats_meta)
    stats = meta.aggregate_stats([e["stats"] for e in stats_meta])  # GR00T reads meta/stats.json
    (out / "meta" / "stats.json").write_text(json.dumps(stats, indent=2) + "\n")
    _jsonl(out / "meta" / "tasks.jsonl", [{"task_index": i, "task": t} for t, i in tasks.items()])
    info = meta.info(
        fps=cfg.fps,
        views=views,
        shapes=shapes,
        episodes=len(rows),
        frames=total,
        tasks=len(tasks),
        chunks_size=cfg.chunks_size,
        robot_type=cfg.robot_type,
    )
    (out / "meta" / "info.json").write_text(json.dumps(info, indent=2) + "\n")
    (out / "meta" / "modality.json").write_text(json.dumps(meta.modality(views), indent=2) + "\n")
    return ExportSummary(out, len(rows), total, time.perf_counter() - t_start)

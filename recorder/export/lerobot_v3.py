"""Export labelled episodes to a LeRobot v3.0 dataset (what LeRobot 0.4 and later read).

Episodes are concatenated into files, as LeRobot v3.0 stores them:
- `data/chunk-XXX/file-YYY.parquet`: the rows of consecutive episodes;
- `videos/<key>/chunk-XXX/file-YYY.mp4`: their frames back to back; episode e's frames sit at
  `[from_timestamp, to_timestamp)` of the file;
- `meta/episodes/chunk-XXX/file-YYY.parquet`: one row per episode saying where its rows and
  frames are (`data/chunk_index`, `dataset_from_index`, `videos/<key>/from_timestamp`, ...)
  and its stats (`stats/<feature>/<min|max|mean|std|count|q01..q99>`);
- `meta/tasks.parquet` (the task string as the index, `task_index`), `meta/stats.json`,
  `meta/info.json` (`codebase_version` v3.0).
A file closes once it passes `DATA_FILE_MB` / `VIDEO_FILE_MB`; a chunk folder holds
`chunks_size` files. The columns are those of the v2.1 export (recorder/export/lerobot.py).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from recorder.dataset import Dataset
from recorder.export import lerobot_meta as meta
from recorder.export.frames import (
    ExportConfig,
    ExportSummary,
    Progress,
    feed,
    resample,
    selected_rows,
)
from recorder.export.video import Mp4Writer

CODEBASE_VERSION = "v3.0"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
TASKS_PATH = "meta/tasks.parquet"
DATA_FILE_MB = 100  # LeRobot's defaults
VIDEO_FILE_MB = 200


class _Slot:
    """The chunk-XXX/file-YYY a stream writes to now; next() moves to the following one."""

    def __init__(self, chunks_size: int) -> None:
        self.chunk, self.file, self._size = 0, 0, chunks_size

    def next(self) -> None:
        self.file += 1
        if self.file == self._size:
            self.chunk, self.file = self.chunk + 1, 0

    def path(self, pattern: str, **kw: str) -> str:
        return pattern.format(chunk_index=self.chunk, file_index=self.file, **kw)


class _VideoFile:
    """One camera's current mp4, episodes appended back to back."""

    def __init__(self, out: Path, key: str, cfg: ExportConfig) -> None:
        self.out, self.key, self.cfg = out, key, cfg
        self.slot = _Slot(cfg.chunks_size)
        self.writer: Mp4Writer | None = None

    def open(self) -> Mp4Writer:
        if self.writer is None:
            path = self.out / self.slot.path(VIDEO_PATH, video_key=self.key)
            self.writer = Mp4Writer(path, self.cfg.fps, crf=self.cfg.crf)
        return self.writer

    def roll_if_full(self) -> None:
        w = self.writer
        if w is not None and w.path.stat().st_size > VIDEO_FILE_MB * 1024 * 1024:
            w.close()
            self.writer = None
            self.slot.next()

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None


def _flatten_stats(stats: dict[str, Any]) -> dict[str, Any]:
    return {f"stats/{k}/{s}": v for k, by in stats.items() for s, v in by.items()}


def _tasks_table(tasks: dict[str, int]) -> pa.Table:
    """meta/tasks.parquet as pandas writes it: the task string is the frame's index."""
    names = list(tasks)
    table = pa.table(
        {
            "task_index": pa.array([tasks[t] for t in names], pa.int64()),
            "__index_level_0__": pa.array(names, pa.string()),
        }
    )
    pandas_meta = {
        "index_columns": ["__index_level_0__"],
        "column_indexes": [
            {
                "name": None,
                "field_name": None,
                "pandas_type": "unicode",
                "numpy_type": "object",
                "metadata": {"encoding": "UTF-8"},
            }
        ],
        "columns": [
            {
                "name": "task_index",
                "field_name": "task_index",
                "pandas_type": "int64",
                "numpy_type": "int64",
                "metadata": None,
            },
            {
                "name": None,
                "field_name": "__index_level_0__",
                "pandas_type": "unicode",
                "numpy_type": "object",
                "metadata": None,
            },
        ],
        "creator": {"library": "pyarrow", "version": pa.__version__},
    }
    return table.replace_schema_metadata({"pandas": json.dumps(pandas_meta)})


def export_lerobot_v3(
    ds: Dataset, out: Path, config: ExportConfig | None = None, progress: Progress | None = None
) -> ExportSummary:
    """Write `out` (must not exist or be empty). progress(row, done, total) after each episode."""
    cfg = config or ExportConfig()
    rows = selected_rows(ds, out, cfg)
    views = list(cfg.views)
    keys = {v: meta.video_key(v) for v in views}
    (out / "meta").mkdir(parents=True, exist_ok=True)
    videos = {v: _VideoFile(out, keys[v], cfg) for v in views}
    data_slot = _Slot(cfg.chunks_size)
    pending: list[pa.Table] = []  # rows of the data file being filled

    def write_data() -> None:
        path = out / data_slot.path(DATA_PATH)
        path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.concat_tables(pending), path)
        pending.clear()
        data_slot.next()

    tasks: dict[str, int] = {}
    episodes: list[dict[str, Any]] = []
    all_stats: list[dict[str, Any]] = []
    shapes: dict[str, tuple[int, int]] = {}
    total, t_start = 0, time.perf_counter()
    try:
        for ep_index, row in enumerate(rows):
            writers = {v: videos[v].open() for v in views}
            first = {v: writers[v].frames for v in views}
            ep = resample(ds, row, cfg, feed(writers), shapes)
            n = len(ep)
            task = tasks.setdefault(row.prompt, len(tasks))
            table = ep.table(ep_index, total, task, cfg.fps)
            stats = ep.stats(table)
            entry: dict[str, Any] = {
                "episode_index": ep_index,
                "tasks": [row.prompt],
                "length": n,
                "data/chunk_index": data_slot.chunk,
                "data/file_index": data_slot.file,
                "dataset_from_index": total,
                "dataset_to_index": total + n,
            }
            for v in views:
                entry[f"videos/{keys[v]}/chunk_index"] = videos[v].slot.chunk
                entry[f"videos/{keys[v]}/file_index"] = videos[v].slot.file
                entry[f"videos/{keys[v]}/from_timestamp"] = first[v] / cfg.fps
                entry[f"videos/{keys[v]}/to_timestamp"] = writers[v].frames / cfg.fps
            entry["meta/episodes/chunk_index"], entry["meta/episodes/file_index"] = 0, 0
            episodes.append({**entry, **_flatten_stats(stats)})
            all_stats.append(stats)
            pending.append(table)
            if sum(t.nbytes for t in pending) > DATA_FILE_MB * 1024 * 1024:
                write_data()
            for v in views:
                videos[v].roll_if_full()
            total += n
            if progress is not None:
                progress(row, ep_index + 1, len(rows))
    finally:
        for f in videos.values():
            f.close()
    if pending:
        write_data()
    episodes_path = out / EPISODES_PATH.format(chunk_index=0, file_index=0)
    episodes_path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.Table.from_pylist(episodes), episodes_path)
    pq.write_table(_tasks_table(tasks), out / TASKS_PATH)
    stats_all = meta.aggregate_stats(all_stats)
    (out / "meta" / "stats.json").write_text(json.dumps(stats_all, indent=2) + "\n")
    info = {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": cfg.robot_type,
        "total_episodes": len(rows),
        "total_frames": total,
        "total_tasks": len(tasks),
        "chunks_size": cfg.chunks_size,
        "data_files_size_in_mb": DATA_FILE_MB,
        "video_files_size_in_mb": VIDEO_FILE_MB,
        "fps": cfg.fps,
        "splits": {"train": f"0:{len(rows)}"},
        "data_path": DATA_PATH,
        "video_path": VIDEO_PATH,
        "features": meta.features(views, shapes, cfg.fps),
    }
    (out / "meta" / "info.json").write_text(json.dumps(info, indent=2) + "\n")
    (out / "meta" / "modality.json").write_text(json.dumps(meta.modality(views), indent=2) + "\n")
    return ExportSummary(out, len(rows), total, time.perf_counter() - t_start)

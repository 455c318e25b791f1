"""Export labelled episodes to a LeRobot v2.1 dataset (the version GR00T N1.5 reads).

One parquet file and one mp4 per camera for each episode (`data/chunk-000/episode_000000.parquet`,
`videos/chunk-000/<key>/episode_000000.mp4`), `meta/*.jsonl`, `meta/stats.json` and GR00T's
`meta/modality.json`. The v3.0 layout is in recorder/export/lerobot_v3.py.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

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

__all__ = ["ExportConfig", "ExportSummary", "export_lerobot"]


def _jsonl(path: Path, rows: list[dict[str, Any]]) -> None:
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))


def export_lerobot(
    ds: Dataset, out: Path, config: ExportConfig | None = None, progress: Progress | None = None
) -> ExportSummary:
    """Write `out` (must not exist or be empty). progress(row, done, total) after each episode."""
    cfg = config or ExportConfig()
    rows = selected_rows(ds, out, cfg)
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
        try:
            ep = resample(ds, row, cfg, feed(videos), shapes)
        finally:
            for w in videos.values():
                w.close()
        n = len(ep)
        task = tasks.setdefault(row.prompt, len(tasks))
        table = ep.table(ep_index, total, task, cfg.fps)
        data_path = out / meta.DATA_PATH.format(episode_chunk=chunk, episode_index=ep_index)
        data_path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(table, data_path)
        episodes_meta.append({"episode_index": ep_index, "tasks": [row.prompt], "length": n})
        stats_meta.append({"episode_index": ep_index, "stats": ep.stats(table)})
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

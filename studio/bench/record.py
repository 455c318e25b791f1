"""`safenight bench record --json`: recorder throughput, control-loop stalls, size, seek, export;
the sizes of a rendered scripted demonstration per storage choice and a 10-minute episode's
seek (studio/bench/record_sizes.py; not with --quick).

Figures only; no assertion. Stalls are the wall time of one control tick's add_* calls (master,
slave command, slave state, action) in a loop paced at 1 kHz while a sensor thread adds camera
frames at 30 Hz, as in the studio; next to the same loop with recording off (machine noise).
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from recorder import topics
from recorder.config import RecorderConfig
from recorder.dataset import Dataset
from recorder.export.formats import EXPORTERS
from recorder.export.frames import ExportConfig
from recorder.metadata import EpisodeMeta
from recorder.reader import EpisodeReader
from recorder.recorder import Recorder
from recorder.synthetic import feed_episode

META = EpisodeMeta(scenario="bench", prompt="pick up the warm cup", operator="bench")


class _NullSink:
    """The same add_* calls with nothing behind them: the loop's cost without recording."""

    def __getattr__(self, name: str) -> Any:
        return lambda *a, **k: True


def _stall(root: Path, seconds: float) -> dict[str, float]:
    base = feed_episode(_NullSink(), seconds, pace=True, sensor_thread=True)  # type: ignore[arg-type]
    rec = Recorder.create(root, config=RecorderConfig(on_backlog="stop"))
    rec.begin_episode(META)
    live = feed_episode(rec, seconds, pace=True, sensor_thread=True)
    rec.save_episode()
    rec.finalize()
    c, b = np.array(live.call_s) * 1e3, np.array(base.call_s) * 1e3
    return {
        "stall_max_ms": float(c.max()),
        "stall_p999_ms": float(np.percentile(c, 99.9)),
        "stall_p99_ms": float(np.percentile(c, 99)),
        "ticks_over_1ms": int((c > 1.0).sum()),
        "ticks": len(c),
        "baseline_stall_max_ms": float(b.max()),
        "baseline_ticks_over_1ms": int((b > 1.0).sum()),
    }


def bench_record(*, quick: bool = False) -> dict[str, Any]:
    duration = 2.0 if quick else 10.0
    with tempfile.TemporaryDirectory(prefix="safenight-bench-") as tmp:
        root = Path(tmp) / "episodes"
        rec = Recorder.create(root, config=RecorderConfig(on_backlog="block"))
        t0 = time.perf_counter()
        rec.begin_episode(META)
        feed_episode(rec, duration)
        summary = rec.save_episode()
        wall = time.perf_counter() - t0
        rec.finalize()
        size = summary.path.stat().st_size
        n_msgs = sum(summary.messages.values())

        opens = []
        for _ in range(5):
            s = time.perf_counter()
            with EpisodeReader.open(summary.path) as ep:
                mid = (ep.start_ns + ep.end_ns) // 2
                ep.seek(topics.CAMERA_RGB, mid)
                ep.seek(topics.SLAVE_JOINT_STATES, mid)
            opens.append((time.perf_counter() - s) * 1e3)

        exports = {}
        with Dataset.open(root) as ds:
            ds.label(summary.episode_id, success=True)
            for name, export in EXPORTERS.items():
                exp = export(ds, Path(tmp) / name, ExportConfig(fps=30), None)
                exports[name] = exp

        stall = _stall(Path(tmp) / "stall", 2.0 if quick else 5.0)
    from studio.bench.record_sizes import long_seek, scripted_sizes  # renders: MuJoCo, EGL

    return {
        "episode_s": duration,
        "image_size": [224, 224],
        "camera_hz": 30.0,
        "record_wall_s": wall,
        "realtime_factor": duration / wall,
        "throughput_mb_s": size / 1e6 / wall,
        "throughput_msgs_s": n_msgs / wall,
        "messages": n_msgs,
        "mb_per_episode_minute": size / 1e6 / duration * 60.0,
        "open_and_seek_middle_ms": statistics.median(opens),
        "open_and_seek_middle_max_ms": max(opens),
        "export_frames": exports["lerobot"].frames,
        "export_frames_per_s": exports["lerobot"].frames_per_s,  # v2.1
        "export_v3_frames_per_s": exports["lerobot-v3"].frames_per_s,
        **stall,
        "scripted": scripted_sizes(quick=quick),  # a rendered demonstration, each choice
        **({} if quick else long_seek(10.0)),
    }

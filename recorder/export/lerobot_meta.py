"""The meta/ files of a LeRobot v2.1 dataset (+ GR00T's modality.json) and per-episode stats."""

from __future__ import annotations

from typing import Any

import numpy as np

from recorder import topics

CODEBASE_VERSION = "v2.1"
DATA_PATH = "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet"
VIDEO_PATH = "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4"
STATE_NAMES = [*topics.ARM_JOINTS, "gripper_width"]
ACTION_NAMES = ["dx", "dy", "dz", "drx", "dry", "drz", "gripper"]
INTERVENED = "safety.intervened"
TASK_ANNOTATION = "annotation.human.task_description"


def video_key(view: str) -> str:
    return f"observation.images.{view}"


def _scalar(dtype: str) -> dict[str, Any]:
    return {"dtype": dtype, "shape": [1], "names": None}


def features(views: list[str], shapes: dict[str, tuple[int, int]], fps: int) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for v in views:
        h, w = shapes[v]
        out[video_key(v)] = {
            "dtype": "video",
            "shape": [h, w, 3],
            "names": ["height", "width", "channels"],
            "info": {
                "video.height": h,
                "video.width": w,
                "video.codec": "h264",
                "video.pix_fmt": "yuv420p",
                "video.is_depth_map": False,
                "video.fps": fps,
                "video.channels": 3,
                "has_audio": False,
            },
        }
    out["observation.state"] = {
        "dtype": "float32",
        "shape": [len(STATE_NAMES)],
        "names": STATE_NAMES,
    }
    out["action"] = {"dtype": "float32", "shape": [len(ACTION_NAMES)], "names": ACTION_NAMES}
    out[INTERVENED] = _scalar("bool")
    out[TASK_ANNOTATION] = _scalar("int64")
    for key in ("timestamp",):
        out[key] = _scalar("float32")
    for key in ("frame_index", "episode_index", "index", "task_index"):
        out[key] = _scalar("int64")
    return out


def info(
    *,
    fps: int,
    views: list[str],
    shapes: dict[str, tuple[int, int]],
    episodes: int,
    frames: int,
    tasks: int,
    chunks_size: int,
    robot_type: str,
) -> dict[str, Any]:
    return {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": robot_type,
        "total_episodes": episodes,
        "total_frames": frames,
        "total_tasks": tasks,
        "total_videos": episodes * len(views),
        "total_chunks": max(1, -(-episodes // chunks_size)),
        "chunks_size": chunks_size,
        "fps": fps,
        "splits": {"train": f"0:{episodes}"},
        "data_path": DATA_PATH,
        "video_path": VIDEO_PATH,
        "features": features(views, shapes, fps),
    }


def modality(views: list[str]) -> dict[str, Any]:
    """GR00T's meta/modality.json: slices of the concatenated state/action, video keys."""
    return {
        "state": {"joint_positions": {"start": 0, "end": 7}, "gripper": {"start": 7, "end": 8}},
        "action": {
            "ee_delta_translation": {"start": 0, "end": 3},
            "ee_delta_rotation": {"start": 3, "end": 6},
            "gripper": {"start": 6, "end": 7},
        },
        "video": {v: {"original_key": video_key(v)} for v in views},
        "annotation": {"human.task_description": {"original_key": "task_index"}},
    }


QUANTILES = (1, 10, 50, 90, 99)  # LeRobot v3.0's q01 ... q99 (quantile normalisation)


def array_stats(x: np.ndarray) -> dict[str, list[Any]]:
    """min/max/mean/std/quantiles over axis 0 of (N, D) values, as LeRobot's episode stats."""
    x = np.asarray(x, dtype=np.float64).reshape(len(x), -1)
    out: dict[str, list[Any]] = {
        "min": x.min(0).tolist(),
        "max": x.max(0).tolist(),
        "mean": x.mean(0).tolist(),
        "std": x.std(0).tolist(),
        "count": [len(x)],
    }
    for q in QUANTILES:
        out[f"q{q:02d}"] = np.quantile(x, q / 100, axis=0).tolist()
    return out


def image_stats(frames: list[np.ndarray]) -> dict[str, list[Any]]:
    """Per-channel stats of (H, W, 3) uint8 frames scaled to [0, 1], shaped (3, 1, 1).

    Everything comes from each channel's 256-bin histogram (exact for uint8, and a pass over
    the pixels instead of a float copy and a sort); quantiles are the lowest value whose
    cumulative share reaches q."""
    x = np.stack(frames).reshape(-1, 3)
    levels = np.arange(256, dtype=np.float64) / 255.0
    hist = np.stack([np.bincount(x[:, c], minlength=256) for c in range(3)]).astype(np.float64)
    n = hist.sum(1)
    mean = hist @ levels / n
    var = hist @ levels**2 / n - mean**2
    cdf = np.cumsum(hist, 1) / n[:, None]
    present = hist > 0

    def shaped(v: np.ndarray) -> list[Any]:
        return np.asarray(v, np.float64).reshape(3, 1, 1).tolist()  # type: ignore[no-any-return]

    out = {
        "min": shaped(levels[present.argmax(1)]),
        "max": shaped(levels[255 - present[:, ::-1].argmax(1)]),
        "mean": shaped(mean),
        "std": shaped(np.sqrt(np.maximum(var, 0.0))),
        "count": [len(frames)],
    }
    for q in QUANTILES:
        out[f"q{q:02d}"] = shaped(levels[(cdf >= q / 100 - 1e-12).argmax(1)])
    return out


def aggregate_stats(per_episode: list[dict[str, dict[str, list[Any]]]]) -> dict[str, Any]:
    """Dataset-wide stats (meta/stats.json) from per-episode ones, as LeRobot aggregates them:
    min of mins, max of maxes, count-weighted mean, pooled variance
    `sum_i n_i (std_i^2 + (mean_i - mean)^2) / sum_i n_i`, count-weighted quantiles."""
    out: dict[str, Any] = {}
    for key in per_episode[0] if per_episode else ():
        eps = [e[key] for e in per_episode]
        n = np.array([e["count"][0] for e in eps], dtype=np.float64)
        means = np.stack([np.asarray(e["mean"], np.float64) for e in eps])
        stds = np.stack([np.asarray(e["std"], np.float64) for e in eps])
        w = (n / n.sum()).reshape(-1, *([1] * (means.ndim - 1)))
        mean = (w * means).sum(0)
        var = (w * (stds**2 + (means - mean) ** 2)).sum(0)
        out[key] = {
            "min": np.min(np.stack([np.asarray(e["min"]) for e in eps]), 0).tolist(),
            "max": np.max(np.stack([np.asarray(e["max"]) for e in eps]), 0).tolist(),
            "mean": mean.tolist(),
            "std": np.sqrt(var).tolist(),
            "count": [int(n.sum())],
        }
        for q in (k for k in eps[0] if k[0] == "q" and all(k in e for e in eps)):
            qs = np.stack([np.asarray(e[q], np.float64) for e in eps])
            out[key][q] = (w * qs).sum(0).tolist()
    return out

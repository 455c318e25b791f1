"""Sizes of real recordings for `safenight bench record`: a scripted hot/cold demonstration with
its rendered views, recorded under each storage choice, and the floor a lossless LWIR stream
cannot go under; the open-and-seek time of a 10-minute episode.

The floor: the thermal camera's temporal noise (NETD, 40 mK for the TC001 and the simulated
camera) is white, so each pixel carries at least the entropy of a Gaussian of that spread in
the stored counts (1/64 K): h = 1/2 log2(2 pi e sigma^2) bits, sigma = NETD x 64. No lossless
coder gets a raw frame below h bits per pixel, whatever the scene.
"""

from __future__ import annotations

import gc
import math
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from recorder import topics
from recorder.codec import KELVIN_COUNTS
from recorder.config import RecorderConfig
from recorder.reader import EpisodeReader
from recorder.recorder import Recorder
from recorder.synthetic import feed_episode
from studio.bench.record import META
from studio.sim.scene import WorldConfig
from studio.sim.thermal import ThermalCameraConfig

SCRIPTED = WorldConfig("hot_cold", seed=4, prompt="Pick the hot water bottle")
CHOICES = {
    "default": RecorderConfig(on_backlog="block"),
    "raw_every_3": RecorderConfig(on_backlog="block", raw_every=3),
    "jpeg_quality_75": RecorderConfig(on_backlog="block", jpeg_quality=75),
    "raw_every_3_jpeg_75": RecorderConfig(on_backlog="block", raw_every=3, jpeg_quality=75),
    "no_raw": RecorderConfig(on_backlog="block", record_raw=False),
}


def thermal_floor_bits_per_pixel(netd_k: float = ThermalCameraConfig().netd_k) -> float:
    sigma = netd_k * KELVIN_COUNTS
    return 0.5 * math.log2(2 * math.pi * math.e * sigma**2)


def scripted_sizes(*, quick: bool = False) -> dict[str, Any]:
    """MB per episode-minute of one scripted demonstration under each storage choice."""
    from studio.teleop.episode import run_scripted_episode

    out: dict[str, Any] = {"episode": f"{SCRIPTED.scenario} seed {SCRIPTED.seed}, scripted"}
    choices = {"default": CHOICES["default"]} if quick else CHOICES
    with tempfile.TemporaryDirectory(prefix="safenight-bench-sizes-") as tmp:
        for name, config in choices.items():
            with Recorder.create(Path(tmp) / name, config=config) as rec:
                outcome = run_scripted_episode(SCRIPTED, recorder=rec, sensors=True)
            path = Path(tmp) / name / f"{outcome.episode_id}.mcap"
            with EpisodeReader.open(path) as r:
                duration = r.duration_s
                raw = r.topics.get(topics.THERMAL_TEMPERATURE)
                if name == "default" and raw is not None:
                    frame = next(r.iter_topic(topics.THERMAL_TEMPERATURE))
                    pixels = frame.values.size  # type: ignore[union-attr]
                    thermal_hz = raw.count / duration
            out[f"{name}_mb_per_episode_minute"] = path.stat().st_size / 1e6 / duration * 60
    h = thermal_floor_bits_per_pixel()
    out["episode_s"] = duration
    out["thermal_floor_bits_per_pixel"] = h
    out["thermal_lossless_floor_mb_per_minute"] = h * pixels * thermal_hz * 60 / 8e6
    # the TC001's own 256 x 192 at 25 Hz, for a real bench
    out["tc001_lossless_floor_mb_per_minute"] = h * 256 * 192 * 25 * 60 / 8e6
    return out


def long_seek(minutes: float = 10.0) -> dict[str, float]:
    """Open-and-seek [ms] to 20 points of a synthetic episode of `minutes` at native rates."""
    with tempfile.TemporaryDirectory(prefix="safenight-bench-seek-") as tmp:
        rec = Recorder.create(Path(tmp), config=RecorderConfig(on_backlog="block"))
        rec.begin_episode(META)
        feed_episode(rec, minutes * 60.0)
        path = rec.save_episode().path
        rec.finalize()
        gc.collect()  # the 10 minutes' garbage, else a collection lands inside one timing
        rng = np.random.default_rng(0)
        times = []
        for frac in rng.uniform(0, 1, 20):
            s = time.perf_counter()
            with EpisodeReader.open(path) as ep:
                t = ep.start_ns + int(frac * (ep.end_ns - ep.start_ns))
                ep.seek(topics.CAMERA_RGB, t)
                ep.seek(topics.SLAVE_JOINT_STATES, t)
            times.append((time.perf_counter() - s) * 1e3)
        size = path.stat().st_size
    return {
        "long_episode_min": minutes,
        "long_episode_gb": size / 1e9,
        "long_open_and_seek_median_ms": statistics.median(times),
        "long_open_and_seek_max_ms": max(times),
    }

"""`safenight bench policy`: inference latency, training throughput and size of the cpu preset.

Figures: `act_ms` (p50 / p90 of `Policy.act` on one observation, CPU, including the resize of the
three 224 px views and the 4 Euler steps), `train_samples_per_s` (the trainer on the synthetic
source, warm-up window excluded) and `params` (total, trainable). Random weights: latency and
throughput do not depend on what the model has learned.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from typing import Any

import numpy as np
import torch

from policy.backbones import PromptCache
from policy.config import OBS_IMAGE_SIZE, PROMPT, STATE, STATE_DIM, VIEW_KEYS, preset
from policy.data import Normalizer, SyntheticEpisodes
from policy.inference import Policy
from policy.model import VLAModel
from policy.train import train

PRESET = "cpu"
# One intra-op thread for acting: a single observation gains little from a second thread, and in
# the studio the policy shares the two cores with physics and rendering, where oversubscribed
# OpenMP threads turn ~20 ms into seconds. Training uses torch's default.
ACT_THREADS = 1


def _act_ms(repeats: int, threads: int) -> dict[str, float]:
    previous = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        return _time_act(repeats)
    finally:
        torch.set_num_threads(previous)


def _time_act(repeats: int) -> dict[str, float]:
    cfg = preset(PRESET, model={"text_encoder": "hash"})
    torch.manual_seed(0)
    model = VLAModel(cfg.model)
    policy = Policy(
        model,
        cfg,
        PromptCache("hash", cfg.model.text_dim),
        Normalizer([0.0] * STATE_DIM, [1.0] * STATE_DIM),
        Normalizer([0.0] * 7, [0.01] * 7),
    )
    rng = np.random.default_rng(0)
    obs: dict[str, Any] = {
        key: rng.integers(0, 256, (OBS_IMAGE_SIZE, OBS_IMAGE_SIZE, 3), dtype=np.uint8)
        for key in VIEW_KEYS
    }
    obs[PROMPT], obs[STATE] = "pick the hot water bottle", np.zeros(STATE_DIM, np.float32)
    for _ in range(3):
        policy.act(obs)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        policy.act(obs)
        times.append((time.perf_counter() - t0) * 1e3)
    times.sort()
    return {"p50": statistics.median(times), "p90": times[int(0.9 * (len(times) - 1))]}


def _train_rate(steps: int) -> tuple[float, dict[str, int]]:
    window = max(1, steps // 3)
    cfg = preset(
        PRESET,
        model={"text_encoder": "hash"},
        steps=steps,
        log_every=window,
        checkpoint_every=10 * steps,
    )
    rates: list[float] = []
    params: dict[str, int] = {}

    def on_event(event: dict[str, Any]) -> None:
        if event["event"] == "step":
            rates.append(event["samples_per_s"])
        elif event["event"] == "start":
            params.update(event["params"])

    with tempfile.TemporaryDirectory(prefix="safenight-bench-") as run_dir:
        source = SyntheticEpisodes(8, horizon=cfg.model.horizon)
        train(cfg, source, run_dir, device="cpu", on_event=on_event)
    timed = rates[1:] or rates  # the first window includes warm-up
    return statistics.mean(timed), params


def bench_policy(*, quick: bool = False) -> dict[str, Any]:
    act = _act_ms(10 if quick else 50, ACT_THREADS)
    rate, params = _train_rate(6 if quick else 20)
    return {
        "preset": PRESET,
        "device": "cpu",
        "act_threads": ACT_THREADS,
        "train_threads": torch.get_num_threads(),
        "act_ms": act["p50"],
        "act_ms_p90": act["p90"],
        "flow_steps": preset(PRESET).model.flow_steps,
        "train_samples_per_s": rate,
        "params": params,
        "quick": quick,
    }

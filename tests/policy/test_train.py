"""The trainer: schedule, JSON-lines progress, atomic checkpoints, bit-exact resume, SIGTERM."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time

import pytest
import torch

from policy.config import PRESETS, PolicyError, TrainConfig, preset
from policy.data import SyntheticEpisodes
from policy.inference import Policy, checkpoint_paths, load_checkpoint
from policy.train import resolve_device, train
from policy.train_state import lr_factor

torch.set_num_threads(1)


def _cfg(**train_fields):
    fields = {"steps": 6, "log_every": 1, "checkpoint_every": 2, **train_fields}
    return preset("tiny", model={"variant": "rgbtd"}, **fields)


def _source(cfg):
    return SyntheticEpisodes(2, 6, horizon=cfg.model.horizon)


def test_schedule_warms_up_linearly_then_decays_by_cosine():
    cfg = TrainConfig(steps=100, warmup_frac=0.05)
    lrs = [lr_factor(s, cfg) for s in range(100)]
    assert lrs[:5] == pytest.approx([0.2, 0.4, 0.6, 0.8, 1.0])
    assert lrs[5] == pytest.approx(1.0) and all(
        a >= b for a, b in zip(lrs[5:], lrs[6:], strict=False)
    )
    assert lrs[-1] < 0.001
    assert lr_factor(52, cfg) == pytest.approx(0.5, abs=0.02)


def test_progress_is_json_lines_and_checkpoints_are_atomic(tmp_path):
    cfg = _cfg(keep_checkpoints=2)
    events = []
    train(cfg, _source(cfg), tmp_path, device="cpu", on_event=events.append)
    lines = [json.loads(line) for line in (tmp_path / "progress.jsonl").read_text().splitlines()]
    assert lines == json.loads(json.dumps(events))
    assert lines[0]["event"] == "start" and lines[-1] == {"event": "done", "step": 6}
    steps = [e for e in lines if e["event"] == "step"]
    assert [e["step"] for e in steps] == [1, 2, 3, 4, 5, 6]
    assert {"loss", "lr", "samples_per_s", "eta_s"} <= set(steps[0])
    assert [p.name for p in checkpoint_paths(tmp_path)] == ["step_0000004.pt", "step_0000006.pt"]
    assert not list((tmp_path / "checkpoints").glob("*.tmp"))  # temp files renamed into place
    ckpt = load_checkpoint(tmp_path)
    assert ckpt["variant"] == "rgbtd" and ckpt["step"] == 6
    assert {
        "config",
        "model",
        "optimizer",
        "scheduler",
        "state_norm",
        "action_norm",
        "prompts",
    } <= set(ckpt)


def test_checkpoint_round_trips_bit_exactly(tmp_path):
    cfg = _cfg(steps=2)
    train(cfg, _source(cfg), tmp_path, device="cpu")
    saved = load_checkpoint(tmp_path)["model"]
    loaded = Policy.load(tmp_path).model.state_dict()
    assert set(saved) == set(loaded)
    for key, value in saved.items():
        assert torch.equal(value, loaded[key]), key


def _weights(run_dir):
    return load_checkpoint(run_dir)["model"]


def test_training_is_seeded_and_resume_continues_where_it_stopped(tmp_path):
    cfg = _cfg()
    full: list[dict] = []
    train(cfg, _source(cfg), tmp_path / "full", device="cpu", on_event=full.append)

    stop = threading.Event()
    first: list[dict] = []

    def stop_after_3(event):
        first.append(event)
        if event.get("event") == "step" and event["step"] == 3:
            stop.set()

    train(cfg, _source(cfg), tmp_path / "split", device="cpu", on_event=stop_after_3, stop=stop)
    assert first[-1] == {"event": "stopped", "step": 3}
    assert load_checkpoint(tmp_path / "split")["step"] == 3  # a checkpoint at the stop
    second: list[dict] = []
    train(cfg, _source(cfg), tmp_path / "split", device="cpu", on_event=second.append)
    assert second[0]["event"] == "start" and second[0]["step"] == 3

    def trace(events):
        return [(e["step"], e["loss"], e["lr"]) for e in events if e["event"] == "step"]

    assert trace(first) + trace(second) == trace(full)  # same losses and schedule, bit for bit
    a, b = _weights(tmp_path / "full"), _weights(tmp_path / "split")
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_resume_refuses_a_different_config(tmp_path):
    cfg = _cfg(steps=2)
    train(cfg, _source(cfg), tmp_path, device="cpu")
    other = _cfg(steps=2, lr=1e-4)
    with pytest.raises(
        PolicyError, match=r"another config \(train\.lr: run 0\.003, given 0\.0001\)"
    ):
        train(other, _source(other), tmp_path, device="cpu")


def test_the_rgb_augmentation_of_the_run_config_reaches_the_views(tmp_path, monkeypatch):
    import policy.data

    seen: list[tuple[tuple[float, float], tuple[float, float], float]] = []
    real = policy.data.augment_rgb

    def recording(image, size, rng, aug):  # the real augmentation, its ranges noted
        seen.append((aug.crop_scale, aug.brightness, aug.noise_std[1]))
        return real(image, size, rng, aug)

    monkeypatch.setattr(policy.data, "augment_rgb", recording)
    for crop, photometric in ((1.0, True), (0.5, True), (0.5, False)):
        cfg = _cfg(steps=1, rgb_crop=crop, rgb_photometric=photometric)
        train(cfg, _source(cfg), tmp_path / f"{crop}-{photometric}", device="cpu")
        light = (0.25, 1.3) if photometric else (1.0, 1.0)
        assert seen and set(seen) == {((crop, 1.0), light, 12.0 if photometric else 0.0)}
        seen.clear()
    assert PRESETS["cpu"].train.rgb_crop == 1.0  # the cpu preset does not crop
    assert PRESETS["paper"].train.rgb_crop == PRESETS["tiny"].train.rgb_crop == 0.7
    with pytest.raises(PolicyError, match=r"rgb_crop must be in \(0, 1\], got 0\.0"):
        TrainConfig(rgb_crop=0.0)


def test_source_and_model_horizons_must_agree(tmp_path):
    cfg = _cfg()
    with pytest.raises(PolicyError, match="source chunks 9 actions, model horizon is 4"):
        train(cfg, SyntheticEpisodes(1, 4, horizon=9), tmp_path, device="cpu")


def test_unknown_device_is_rejected():
    with pytest.raises(PolicyError, match="use auto, cpu, cuda"):
        resolve_device("tpu")


def test_sigterm_stops_the_training_process_cleanly(tmp_path):
    out = tmp_path / "run"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}
    cmd = [sys.executable, "-m", "studio.cli", "train", "synthetic:2", "--preset", "tiny"]
    cmd += ["--steps", "100000", "--out", str(out), "--device", "cpu"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        deadline = time.monotonic() + 60
        progress = out / "progress.jsonl"
        while time.monotonic() < deadline:
            if progress.exists() and '"event": "step"' in progress.read_text():
                break
            assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
            time.sleep(0.2)
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, stderr
    lines = [json.loads(line) for line in stdout.splitlines()]
    assert lines[-1]["event"] == "stopped"
    assert lines[-2]["event"] == "checkpoint" and load_checkpoint(out)["step"] == lines[-1]["step"]


class _Seen(SyntheticEpisodes):
    """The synthetic source, remembering which samples the trainer drew."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.drawn: list[int] = []

    def __getitem__(self, index):
        self.drawn.append(index)
        return super().__getitem__(index)


def test_early_frac_draws_that_share_of_each_batch_from_episode_starts(tmp_path):
    cfg = preset("tiny", steps=3, batch_size=8, early_frac=0.5, early_steps=2)
    source = _Seen(3, steps=12, horizon=cfg.model.horizon)
    train(cfg, source, tmp_path, device="cpu")
    steps = source.step_in_episode()[source.drawn]
    assert len(steps) == 3 * 8
    for batch in steps.reshape(3, 8):
        assert (batch[:4] < 2).all()  # the early half of each batch
    assert (steps >= 2).any()  # the rest is uniform over all samples
    with pytest.raises(PolicyError, match="early_frac"):
        TrainConfig(early_frac=1.5)


def test_prompt_center_stores_the_training_prompts_mean_so_two_prompts_become_opposite(tmp_path):
    model = {"prompt_center": True}
    cfg = preset("tiny", model=model, steps=4, checkpoint_every=2)
    source = SyntheticEpisodes(4, 6, horizon=cfg.model.horizon, seed=1)
    assert len(source.prompts()) == 2
    stop = threading.Event()
    train(
        cfg,
        source,
        tmp_path,
        device="cpu",
        stop=stop,
        on_event=lambda e: stop.set() if e["event"] == "checkpoint" else None,
    )
    policy = Policy.load(tmp_path)
    text = policy.prompts.get(source.prompts())
    mean = policy.model.text_mean
    assert torch.allclose(mean, text.mean(dim=0))
    assert torch.allclose(text[0] - mean, -(text[1] - mean))
    assert torch.equal(load_checkpoint(tmp_path)["model"]["text_mean"], mean)
    one_prompt = SyntheticEpisodes(1, 6, horizon=cfg.model.horizon)
    train(cfg, one_prompt, tmp_path, device="cpu")  # a resume keeps the saved mean
    assert load_checkpoint(tmp_path)["step"] == 4
    assert torch.equal(Policy.load(tmp_path).model.text_mean, mean)

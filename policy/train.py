"""The trainer: flow-matching fine-tuning of the action head on an `EpisodeSource`.

`train(config, source, run_dir, on_event=...)` runs in its own process (`safenight train`),
reports progress as JSON-able dicts (also appended to `run_dir/progress.jsonl`), checkpoints
atomically every `checkpoint_every` steps and when stopped, resumes from the newest checkpoint of
`run_dir`, and stops cleanly (with a checkpoint) when `stop` is set or SIGTERM arrives.

Reproducible on CPU: every micro-batch draws its samples, augmentation and flow noise from
generators seeded by (seed, step, micro-step, rank), so a resumed run matches an uninterrupted one
bit for bit. Under `torchrun` (WORLD_SIZE > 1) the model is wrapped in DistributedDataParallel
and rank 0 alone writes; the effective batch is batch_size x grad_accum x world size.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import math
import signal
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import torch

from policy import distributed
from policy.augment import RGBAugment
from policy.backbones import PromptCache
from policy.config import PolicyError, RunConfig, TrainConfig
from policy.data import EpisodeSource, Normalizer, collate
from policy.inference import checkpoint_paths, load_checkpoint, load_model_state, model_state
from policy.inference import save_checkpoint as _save
from policy.model import VLAModel

log = logging.getLogger(__name__)

Event = dict[str, Any]
PROGRESS_FILE = "progress.jsonl"


def lr_factor(step: int, cfg: TrainConfig) -> float:
    """Multiplier of cfg.lr at optimiser step `step`: linear warm-up, then cosine decay to 0."""
    warm = cfg.warmup_steps
    if step < warm:
        return (step + 1) / warm
    progress = (step - warm) / max(1, cfg.steps - warm)
    return 0.5 * (1.0 + math.cos(math.pi * min(1.0, progress)))


def resolve_device(name: str) -> torch.device:
    """`auto` -> cuda if available else cpu; anything else as torch spells it."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        device = torch.device(name)
    except RuntimeError as exc:
        raise PolicyError(f"Unknown device {name!r}; use auto, cpu, cuda or cuda:N") from exc
    if device.type == "cuda" and not torch.cuda.is_available():
        raise PolicyError(f"device {name!r} asked for but CUDA is not available; use auto or cpu")
    return device


@contextlib.contextmanager
def _sigterm_sets(stop: threading.Event) -> Iterator[None]:
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def sample_probabilities(source: EpisodeSource, cfg: TrainConfig) -> np.ndarray | None:
    """Per-sample draw probabilities with correction samples weighted `correction_weight`
    times a demonstration's (None when all are uniform: the weight is 1 or no sample is a
    correction, and the draw stays `integers`, as before the weight existed)."""
    if cfg.correction_weight == 1.0:
        return None
    operators = getattr(source, "operator_of_sample", None)
    if operators is None:
        raise PolicyError(
            f"correction_weight needs a source that names each sample's operator; {type(source)}"
        )
    from recorder.metadata import CORRECTION_OPERATOR

    is_correction = np.array(operators()) == CORRECTION_OPERATOR
    weights = np.where(is_correction, cfg.correction_weight, 1.0)
    if np.all(weights == 1.0):
        log.warning(
            "correction_weight %.3g: no correction episode to weight", cfg.correction_weight
        )
        return None
    return weights / weights.sum()


def _early_samples(source: EpisodeSource, cfg: TrainConfig) -> np.ndarray | None:
    """Indices of the samples within `cfg.early_steps` of their episode's start (None when
    `early_frac` is 0); a source must tell each sample's step to be oversampled."""
    if cfg.early_frac <= 0:
        return None
    steps = getattr(source, "step_in_episode", None)
    if steps is None:
        raise PolicyError(f"early_frac needs a source with step_in_episode(); {type(source)}")
    early = np.flatnonzero(np.asarray(steps()) < cfg.early_steps)
    if not len(early):
        raise PolicyError("early_frac: no sample within early_steps of an episode start")
    return early


def _comparable(cfg: RunConfig) -> dict[str, Any]:
    data = cfg.to_dict()
    for key in ("log_every", "checkpoint_every", "keep_checkpoints"):
        data["train"].pop(key)  # bookkeeping only: may change on resume
    return data


def _differences(saved: dict[str, Any], given: dict[str, Any]) -> list[str]:
    """`section.field: run X, given Y` for each field of two `_comparable` dicts that differs."""
    return [
        f"{section}.{k}: run {saved[section].get(k)!r}, given {v!r}"
        for section in ("model", "train")
        for k, v in given[section].items()
        if saved[section].get(k) != v
    ]


def train(
    config: RunConfig,
    source: EpisodeSource,
    run_dir: str | Path,
    *,
    device: str = "auto",
    on_event: Callable[[Event], None] | None = None,
    stop: threading.Event | None = None,
    init_from: str | Path | None = None,
) -> Path:
    """Train (or resume) the run in `run_dir`; returns the newest checkpoint's path.

    `init_from`: a run whose newest weights, prompt cache and normalisers a new run starts from
    (fine-tuning it further, e.g. on corrections); its model config must be `config`'s. The
    optimiser and schedule start afresh. Ignored when `run_dir` already holds a run (resumed)."""
    gain = getattr(source, "thermal_gain", "auto")  # recorded with the episodes: kept with the run
    if gain != config.model.thermal_gain:
        config = dataclasses.replace(
            config, model=dataclasses.replace(config.model, thermal_gain=gain)
        )
    cfg, mcfg, run_dir = config.train, config.model, Path(run_dir)
    if source.horizon != mcfg.horizon:
        raise PolicyError(
            f"source chunks {source.horizon} actions, model horizon is {mcfg.horizon}"
        )
    if len(source) == 0:
        raise PolicyError("the episode source has no samples to train on")
    rank, world, dev = distributed.setup(resolve_device(device))
    stop = stop or threading.Event()
    resume = load_checkpoint(run_dir) if checkpoint_paths(run_dir) else None
    if resume is not None:
        differ = _differences(
            _comparable(RunConfig.from_dict(resume["config"])), _comparable(config)
        )
        if differ:
            raise PolicyError(
                f"{str(run_dir)!r} holds a run with another config ({'; '.join(differ)}); "
                "resume it with the run's settings, or pass a new --out"
            )

    start_from = resume
    if resume is None and init_from is not None:
        start_from = load_checkpoint(init_from)
        saved = dataclasses.asdict(RunConfig.from_dict(start_from["config"]).model)
        given = dataclasses.asdict(mcfg)
        differ = [
            f"model.{k}: run {saved.get(k)!r}, given {v!r}"
            for k, v in given.items()
            if saved.get(k) != v
        ]
        if differ:
            raise PolicyError(
                f"cannot start from {str(init_from)!r}: another model ({'; '.join(differ)})"
            )

    torch.manual_seed(cfg.seed)
    model = VLAModel(mcfg)
    if start_from is not None:
        origin = run_dir if resume is not None else init_from
        load_model_state(model, start_from["model"], repr(str(origin)))
        prompts = PromptCache(mcfg.text_encoder, mcfg.text_dim, start_from["prompts"])
        state_norm, action_norm = (
            Normalizer(**start_from[k]) for k in ("state_norm", "action_norm")
        )
    else:
        prompts = PromptCache(mcfg.text_encoder, mcfg.text_dim)
        low = source.low_dim()
        state_norm, action_norm = Normalizer.fit(low.states), Normalizer.fit(low.actions)
    prompts.add(source.prompts())
    if mcfg.prompt_center and start_from is None:
        model.text_mean.copy_(prompts.get(source.prompts()).mean(dim=0))
    model.to(dev).train()
    params = model.trainable_parameters()
    opt = torch.optim.AdamW(
        params, lr=cfg.lr, betas=cfg.betas, eps=cfg.eps, weight_decay=cfg.weight_decay
    )
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: lr_factor(s, cfg))
    if resume is not None:
        opt.load_state_dict(resume["optimizer"])
        sched.load_state_dict(resume["scheduler"])
    start = int(resume["step"]) if resume is not None else 0
    if world > 1:
        distributed.check_same_start(start, dev)

    amp = cfg.mixed_precision and dev.type == "cuda" and torch.cuda.is_bf16_supported()
    if cfg.mixed_precision and dev.type == "cuda":
        torch.backends.cuda.matmul.allow_tf32 = True
        torch.backends.cudnn.allow_tf32 = True
    net: torch.nn.Module = model
    if world > 1:
        from torch.nn.parallel import DistributedDataParallel

        net = DistributedDataParallel(model, device_ids=[dev.index] if dev.type == "cuda" else None)

    progress = run_dir / PROGRESS_FILE

    def emit(event: Event) -> None:
        if rank != 0:
            return
        with progress.open("a") as f:
            f.write(json.dumps(event) + "\n")
        if on_event is not None:
            on_event(event)

    def checkpoint(step: int) -> Path:
        payload = {
            "config": config.to_dict(),
            "variant": mcfg.variant,
            "model": model_state(model),
            "optimizer": opt.state_dict(),
            "scheduler": sched.state_dict(),
            "state_norm": state_norm.state(),
            "action_norm": action_norm.state(),
            "prompts": prompts.state(),
        }
        path = _save(run_dir, step, payload, cfg.keep_checkpoints)
        emit({"event": "checkpoint", "step": step, "path": str(path)})
        return path

    if rank == 0:
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / "config.json").write_text(json.dumps(config.to_dict(), indent=2) + "\n")
    n_total = sum(p.numel() for p in model.parameters())
    emit(
        {
            "event": "start",
            "step": start,
            "steps": cfg.steps,
            "variant": mcfg.variant,
            "device": str(dev),
            "world_size": world,
            "params": {"total": n_total, "trainable": sum(p.numel() for p in params)},
            "samples": len(source),
        }
    )
    per_step = cfg.batch_size * cfg.grad_accum * world
    early = _early_samples(source, cfg)
    probabilities = sample_probabilities(source, cfg)
    crop = (cfg.rgb_crop, 1.0)
    aug = RGBAugment(crop_scale=crop) if cfg.rgb_photometric else RGBAugment.crop_only(crop)
    window_loss, window_t0, window_steps, t_start = 0.0, time.perf_counter(), 0, time.perf_counter()
    step = saved_step = start
    with _sigterm_sets(stop):
        while step < cfg.steps and not distributed.stop_agreed(stop, world, dev):
            opt.zero_grad(set_to_none=True)
            for micro in range(cfg.grad_accum):
                key = [cfg.seed, step, micro, rank]
                rng = np.random.default_rng(key)
                if probabilities is None:
                    idx = rng.integers(0, len(source), size=cfg.batch_size)
                else:
                    idx = rng.choice(len(source), size=cfg.batch_size, p=probabilities)
                if early is not None:  # the first n_early of the batch from episode starts
                    n_early = int(round(cfg.early_frac * cfg.batch_size))
                    idx[:n_early] = early[rng.integers(0, len(early), size=n_early)]
                batch = collate(
                    [source[int(i)] for i in idx],
                    image_size=mcfg.image_size,
                    prompts=prompts,
                    state_norm=state_norm,
                    action_norm=action_norm,
                    rng=rng,
                    aug=aug,
                ).to(dev)
                gen = torch.Generator(device=dev).manual_seed(int(rng.integers(2**62)))
                sync = micro == cfg.grad_accum - 1 or world == 1
                ctx = contextlib.nullcontext() if sync else net.no_sync()  # type: ignore[operator]
                with ctx, torch.autocast(dev.type, dtype=torch.bfloat16, enabled=amp):
                    loss = net(*batch, generator=gen) / cfg.grad_accum
                loss.backward()
                window_loss += float(loss.detach())
            if cfg.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(params, cfg.grad_clip)
            lr = opt.param_groups[0]["lr"]
            opt.step()
            sched.step()
            step, window_steps = step + 1, window_steps + 1
            if step % cfg.log_every == 0 or step == cfg.steps:
                now = time.perf_counter()
                rate = window_steps * per_step / max(now - window_t0, 1e-9)
                emit(
                    {
                        "event": "step",
                        "step": step,
                        "loss": window_loss / window_steps,
                        "lr": lr,
                        "samples_per_s": rate,
                        "eta_s": (cfg.steps - step) * per_step / rate,
                        "elapsed_s": now - t_start,
                    }
                )
                window_loss, window_t0, window_steps = 0.0, now, 0
            if rank == 0 and (step % cfg.checkpoint_every == 0 or step == cfg.steps):
                checkpoint(step)
                saved_step = step
        if rank == 0 and step != saved_step:
            checkpoint(step)
    end: Event = {"event": "stopped" if step < cfg.steps else "done", "step": step}
    if world > 1:
        end["replica_spread"] = distributed.replica_spread(model)
    emit(end)
    distributed.teardown(world)
    paths = checkpoint_paths(run_dir)
    return paths[-1] if paths else run_dir

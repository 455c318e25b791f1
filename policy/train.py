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
import signal
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import torch

from policy import distributed
from policy.augment import RGBAugment
from policy.config import PolicyError, RunConfig
from policy.data import EpisodeSource, collate
from policy.inference import checkpoint_paths, load_checkpoint
from policy.sampling import Draws, early_samples, sample_probabilities
from policy.train_state import Event, TrainState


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
def sigterm_sets(stop: threading.Event) -> Iterator[None]:
    """SIGTERM sets `stop` inside the block (in the main thread; elsewhere a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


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


def _with_source(config: RunConfig, source: EpisodeSource) -> RunConfig:
    """`config` with the episodes' thermal gain (recorded with them: kept with the run), after
    checking that the source can feed the model."""
    gain = getattr(source, "thermal_gain", "auto")
    if gain != config.model.thermal_gain:
        config = dataclasses.replace(
            config, model=dataclasses.replace(config.model, thermal_gain=gain)
        )
    if source.horizon != config.model.horizon:
        raise PolicyError(
            f"source chunks {source.horizon} actions, model horizon is {config.model.horizon}"
        )
    if len(source) == 0:
        raise PolicyError("the episode source has no samples to train on")
    return config


def _resumable(run_dir: Path, config: RunConfig) -> dict[str, Any] | None:
    """The newest checkpoint of the run in `run_dir` (None for a new run); refused when the run
    was trained with another config."""
    if not checkpoint_paths(run_dir):
        return None
    resume = load_checkpoint(run_dir)
    differ = _differences(_comparable(RunConfig.from_dict(resume["config"])), _comparable(config))
    if differ:
        raise PolicyError(
            f"{str(run_dir)!r} holds a run with another config ({'; '.join(differ)}); "
            "resume it with the run's settings, or pass a new --out"
        )
    return resume


def _initial(init_from: str | Path, config: RunConfig) -> dict[str, Any]:
    """The newest checkpoint of `init_from`, refused when its model config is not `config`'s."""
    start_from = load_checkpoint(init_from)
    saved = dataclasses.asdict(RunConfig.from_dict(start_from["config"]).model)
    differ = [
        f"model.{k}: run {saved.get(k)!r}, given {v!r}"
        for k, v in dataclasses.asdict(config.model).items()
        if saved.get(k) != v
    ]
    if differ:
        raise PolicyError(
            f"cannot start from {str(init_from)!r}: another model ({'; '.join(differ)})"
        )
    return start_from


class _Window:
    """The loss and pace over the steps since the last `step` event."""

    def __init__(self, per_step: int, steps: int) -> None:
        self.per_step, self.steps = per_step, steps
        self.t_start = self.t0 = time.perf_counter()
        self.loss, self.n = 0.0, 0

    def event(self, step: int, lr: float) -> Event:
        now = time.perf_counter()
        rate = self.n * self.per_step / max(now - self.t0, 1e-9)
        event = {
            "event": "step",
            "step": step,
            "loss": self.loss / self.n,
            "lr": lr,
            "samples_per_s": rate,
            "eta_s": (self.steps - step) * self.per_step / rate,
            "elapsed_s": now - self.t_start,
        }
        self.t0, self.loss, self.n = now, 0.0, 0
        return event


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
    config, run_dir = _with_source(config, source), Path(run_dir)
    cfg, mcfg = config.train, config.model
    rank, world, dev = distributed.setup(resolve_device(device))
    stop = stop or threading.Event()
    resume = _resumable(run_dir, config)
    start_from, origin = resume, run_dir
    if resume is None and init_from is not None:
        start_from, origin = _initial(init_from, config), Path(init_from)
    run = TrainState.build(
        config,
        source,
        start_from,
        repr(str(origin)),
        run_dir=run_dir,
        rank=rank,
        world=world,
        dev=dev,
        on_event=on_event,
    )
    if resume is not None:
        run.resume(resume)
    if world > 1:
        distributed.check_same_start(run.start, dev)
    run.begin(len(source))
    draws = Draws(
        len(source), cfg, rank, sample_probabilities(source, cfg), early_samples(source, cfg)
    )
    crop = (cfg.rgb_crop, 1.0)
    aug = RGBAugment(crop_scale=crop) if cfg.rgb_photometric else RGBAugment.crop_only(crop)
    window = _Window(cfg.batch_size * cfg.grad_accum * world, cfg.steps)
    step = saved_step = run.start
    with sigterm_sets(stop):
        while step < cfg.steps and not distributed.stop_agreed(stop, world, dev):
            for micro in range(cfg.grad_accum):
                idx, rng = draws(step, micro)
                batch = collate(
                    [source[int(i)] for i in idx],
                    image_size=mcfg.image_size,
                    prompts=run.prompts,
                    state_norm=run.state_norm,
                    action_norm=run.action_norm,
                    rng=rng,
                    aug=aug,
                )
                sync = micro == cfg.grad_accum - 1 or world == 1
                window.loss += run.micro_loss(batch, rng, sync)
            lr = run.optimiser_step()
            step, window.n = step + 1, window.n + 1
            if step % cfg.log_every == 0 or step == cfg.steps:
                run.emit(window.event(step, lr))
            if rank == 0 and (step % cfg.checkpoint_every == 0 or step == cfg.steps):
                run.checkpoint(step)
                saved_step = step
        if rank == 0 and step != saved_step:
            run.checkpoint(step)
    end: Event = {"event": "stopped" if step < cfg.steps else "done", "step": step}
    if world > 1:
        end["replica_spread"] = distributed.replica_spread(run.model)
    run.emit(end)
    distributed.teardown(world)
    paths = checkpoint_paths(run_dir)
    return paths[-1] if paths else run_dir

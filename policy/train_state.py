"""One training process's state (`TrainState`): model, optimiser, schedule, normalisers and
prompt cache, and the run folder's progress file and checkpoints that it writes."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from policy.backbones import PromptCache
from policy.config import RunConfig, TrainConfig
from policy.data import EpisodeSource, Normalizer
from policy.inference import load_model_state, model_state
from policy.inference import save_checkpoint as _save
from policy.model import VLAModel

Event = dict[str, Any]
PROGRESS_FILE = "progress.jsonl"


def lr_factor(step: int, cfg: TrainConfig) -> float:
    """Multiplier of cfg.lr at optimiser step `step`: linear warm-up, then cosine decay to 0."""
    warm = cfg.warmup_steps
    if step < warm:
        return (step + 1) / warm
    progress = (step - warm) / max(1, cfg.steps - warm)
    return 0.5 * (1.0 + math.cos(math.pi * min(1.0, progress)))


@dataclasses.dataclass
class TrainState:
    """One training process's state: the model (and its DDP wrapper), optimiser, schedule,
    normalisers and prompt cache; it writes the run's progress and checkpoints (rank 0 only)."""

    config: RunConfig
    run_dir: Path
    rank: int
    world: int
    dev: torch.device
    model: VLAModel
    prompts: PromptCache
    state_norm: Normalizer
    action_norm: Normalizer
    on_event: Callable[[Event], None] | None
    start: int = 0
    net: torch.nn.Module = dataclasses.field(init=False)
    params: list[torch.nn.Parameter] = dataclasses.field(init=False)
    opt: torch.optim.Optimizer = dataclasses.field(init=False)
    sched: torch.optim.lr_scheduler.LambdaLR = dataclasses.field(init=False)
    amp: bool = dataclasses.field(init=False)

    def __post_init__(self) -> None:
        cfg = self.config.train
        self.model.to(self.dev).train()
        self.params = self.model.trainable_parameters()
        self.opt = torch.optim.AdamW(
            self.params, lr=cfg.lr, betas=cfg.betas, eps=cfg.eps, weight_decay=cfg.weight_decay
        )
        self.sched = torch.optim.lr_scheduler.LambdaLR(self.opt, lambda s: lr_factor(s, cfg))
        cuda = self.dev.type == "cuda"
        self.amp = cfg.mixed_precision and cuda and torch.cuda.is_bf16_supported()
        if cfg.mixed_precision and cuda:
            torch.backends.cuda.matmul.allow_tf32 = True
            torch.backends.cudnn.allow_tf32 = True
        self.net = self.model
        if self.world > 1:
            from torch.nn.parallel import DistributedDataParallel

            ids = [self.dev.index] if cuda else None
            self.net = DistributedDataParallel(self.model, device_ids=ids)

    @classmethod
    def build(
        cls,
        config: RunConfig,
        source: EpisodeSource,
        start_from: dict[str, Any] | None,
        origin: str,
        **where: Any,
    ) -> TrainState:
        """A new model seeded by the run's seed, with the weights, prompts and normalisers of
        `start_from` (a checkpoint of `origin`) or fitted to `source`."""
        mcfg = config.model
        torch.manual_seed(config.train.seed)
        model = VLAModel(mcfg)
        if start_from is not None:
            load_model_state(model, start_from["model"], origin)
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
        return cls(
            config,
            model=model,
            prompts=prompts,
            state_norm=state_norm,
            action_norm=action_norm,
            **where,
        )

    def resume(self, checkpoint: dict[str, Any]) -> None:
        self.opt.load_state_dict(checkpoint["optimizer"])
        self.sched.load_state_dict(checkpoint["scheduler"])
        self.start = int(checkpoint["step"])

    def emit(self, event: Event) -> None:
        if self.rank != 0:
            return
        with (self.run_dir / PROGRESS_FILE).open("a") as f:
            f.write(json.dumps(event) + "\n")
        if self.on_event is not None:
            self.on_event(event)

    def checkpoint(self, step: int) -> Path:
        payload = {
            "config": self.config.to_dict(),
            "variant": self.config.model.variant,
            "model": model_state(self.model),
            "optimizer": self.opt.state_dict(),
            "scheduler": self.sched.state_dict(),
            "state_norm": self.state_norm.state(),
            "action_norm": self.action_norm.state(),
            "prompts": self.prompts.state(),
        }
        path = _save(self.run_dir, step, payload, self.config.train.keep_checkpoints)
        self.emit({"event": "checkpoint", "step": step, "path": str(path)})
        return path

    def begin(self, n_samples: int) -> None:
        if self.rank == 0:
            self.run_dir.mkdir(parents=True, exist_ok=True)
            text = json.dumps(self.config.to_dict(), indent=2) + "\n"
            (self.run_dir / "config.json").write_text(text)
        self.emit(
            {
                "event": "start",
                "step": self.start,
                "steps": self.config.train.steps,
                "variant": self.config.model.variant,
                "device": str(self.dev),
                "world_size": self.world,
                "params": {
                    "total": sum(p.numel() for p in self.model.parameters()),
                    "trainable": sum(p.numel() for p in self.params),
                },
                "samples": n_samples,
            }
        )

    def micro_loss(self, batch: Any, rng: np.random.Generator, sync: bool) -> float:
        """Forward and backward of one micro-batch (gradients all-reduced only when `sync`)."""
        cfg = self.config.train
        gen = torch.Generator(device=self.dev).manual_seed(int(rng.integers(2**62)))
        ctx = contextlib.nullcontext() if sync else self.net.no_sync()  # type: ignore[operator]
        with ctx, torch.autocast(self.dev.type, dtype=torch.bfloat16, enabled=self.amp):
            loss = self.net(*batch.to(self.dev), generator=gen) / cfg.grad_accum
        loss.backward()
        return float(loss.detach())

    def optimiser_step(self) -> float:
        """Clip, step the optimiser and the schedule; returns the learning rate it stepped at."""
        if self.config.train.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(self.params, self.config.train.grad_clip)
        lr = float(self.opt.param_groups[0]["lr"])
        self.opt.step()
        self.sched.step()
        self.opt.zero_grad(set_to_none=True)
        return lr

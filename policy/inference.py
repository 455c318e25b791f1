"""Running a trained policy: `Policy.load(run_dir)` then `policy.act(observation) -> (7,)`.

Also the checkpoint format shared with the trainer. A run directory holds
`checkpoints/step_0000100.pt`, each a `torch.save`d dict written atomically (temp file +
`os.replace`) with the run config, the weights (a frozen pretrained backbone is reloaded from its
path instead), the normaliser statistics, the prompt-embedding cache, the variant and, for
resuming, the optimiser and schedule state.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch

from policy import flow
from policy.backbones import PromptCache
from policy.config import (
    OBS_IMAGE_SIZE,
    PROMPT,
    STATE,
    STATE_DIM,
    VARIANTS,
    VIEW_KEYS,
    PolicyError,
    RunConfig,
)
from policy.data import Normalizer, stack_views
from policy.model import VLAModel

log = logging.getLogger(__name__)

CHECKPOINT_DIR = "checkpoints"
FORMAT = 1


def checkpoint_paths(run_dir: str | Path) -> list[Path]:
    """The run's checkpoints, oldest first."""
    return sorted((Path(run_dir) / CHECKPOINT_DIR).glob("step_*.pt"))


def save_checkpoint(run_dir: str | Path, step: int, payload: dict[str, Any], keep: int) -> Path:
    """Write `payload` as checkpoint `step` atomically and keep only the newest `keep`."""
    folder = Path(run_dir) / CHECKPOINT_DIR
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"step_{step:07d}.pt"
    tmp = folder / f".{path.name}.{os.getpid()}.tmp"
    torch.save({"format": FORMAT, "step": step, **payload}, tmp)
    os.replace(tmp, path)
    for old in checkpoint_paths(run_dir)[:-keep]:
        old.unlink(missing_ok=True)
    return path


def load_checkpoint(run_dir: str | Path) -> dict[str, Any]:
    """The newest checkpoint of `run_dir` as a dict; PolicyError if there is none or it is bad."""
    paths = checkpoint_paths(run_dir)
    if not paths:
        raise PolicyError(
            f"no checkpoint in {str(run_dir)!r}: expected {CHECKPOINT_DIR}/step_*.pt from "
            "`safenight train ... --out RUN_DIR`"
        )
    try:
        ckpt = torch.load(paths[-1], map_location="cpu", weights_only=True)
    except Exception as exc:  # a truncated or foreign file
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise PolicyError(f"cannot read checkpoint {str(paths[-1])!r}: {first}") from exc
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        raise PolicyError(f"{str(paths[-1])!r} is not a policy checkpoint of format {FORMAT}")
    return ckpt


def model_state(model: VLAModel) -> dict[str, torch.Tensor]:
    """Weights to save: everything but a frozen pretrained backbone (reloaded from its path)."""
    state = model.state_dict()
    if model.backbone.frozen:
        state = {k: v for k, v in state.items() if not k.startswith("backbone.")}
    return state


def load_model_state(model: VLAModel, state: Mapping[str, torch.Tensor], origin: str) -> None:
    """Load saved weights, failing with the offending keys and shapes on any mismatch."""
    own = model_state(model)
    missing, extra = sorted(set(own) - set(state)), sorted(set(state) - set(own))
    wrong = [
        f"{k}: checkpoint {tuple(state[k].shape)} vs model {tuple(own[k].shape)}"
        for k in own
        if k in state and state[k].shape != own[k].shape
    ]
    if missing or extra or wrong:
        raise PolicyError(
            f"checkpoint {origin} does not fit the model: missing {missing[:3]}, unexpected "
            f"{extra[:3]}, wrong shapes {wrong[:3]}"
        )
    model.load_state_dict(state, strict=not model.backbone.frozen)


@dataclass(frozen=True)
class Observation:
    """What the policy sees: three (224, 224, 3) uint8 views (a disabled one may be None), the
    prompt and the slave joint state `(8,)`: 7 joint positions [rad] and the gripper as recorded
    on /slave/joint_states (width [m]); the trained normaliser absorbs its scale."""

    rgb: np.ndarray | None
    thermal: np.ndarray | None
    depth: np.ndarray | None
    prompt: str
    state: np.ndarray

    @classmethod
    def from_mapping(cls, obs: Mapping[str, Any]) -> Observation:
        if PROMPT not in obs or STATE not in obs:
            raise PolicyError(
                f"observation needs keys {[*VIEW_KEYS, PROMPT, STATE]}, got {sorted(obs)}"
            )
        rgb, thermal, depth = (obs.get(k) for k in VIEW_KEYS)
        return cls(rgb=rgb, thermal=thermal, depth=depth, prompt=obs[PROMPT], state=obs[STATE])


class Explanation(NamedTuple):
    """actions: (horizon, 7); cross_attention: (flow_steps, blocks, heads, 1 + horizon, L), one
    map per Euler step (query 0 is the state token); layout: where each view / the prompt sits
    along L."""

    actions: np.ndarray
    cross_attention: np.ndarray
    layout: dict[str, slice]


class Policy:
    """A trained model with its normalisers and prompt cache, ready to act on observations."""

    def __init__(
        self,
        model: VLAModel,
        config: RunConfig,
        prompts: PromptCache,
        state_norm: Normalizer,
        action_norm: Normalizer,
        *,
        device: str = "cpu",
        seed: int = 0,
    ) -> None:
        self.config, self.variant = config, config.model.variant
        self.thermal_gain = config.model.thermal_gain  # render its thermal view with this gain
        self.model = model.to(device).eval()
        self.prompts, self.state_norm, self.action_norm = prompts, state_norm, action_norm
        self.device = torch.device(device)
        self.generator = torch.Generator(device=self.device).manual_seed(seed)

    @classmethod
    def load(
        cls, run_dir: str | Path, *, variant: str | None = None, device: str = "cpu", seed: int = 0
    ) -> Policy:
        """The newest checkpoint of `run_dir`; `variant`, if given, must match the trained one."""
        if variant is not None and variant not in VARIANTS:
            raise PolicyError(f"Unknown variant {variant!r}; available: {sorted(VARIANTS)}")
        ckpt = load_checkpoint(run_dir)
        config = RunConfig.from_dict(ckpt["config"])
        if variant is not None and variant != config.model.variant:
            raise PolicyError(
                f"{str(run_dir)!r} holds a {config.model.variant!r} policy, not {variant!r}"
            )
        model = VLAModel(config.model)
        load_model_state(model, ckpt["model"], repr(str(run_dir)))
        prompts = PromptCache(config.model.text_encoder, config.model.text_dim, ckpt["prompts"])
        log.info("loaded %s policy from step %d of %s", config.model.variant, ckpt["step"], run_dir)
        return cls(
            model,
            config,
            prompts,
            Normalizer(**ckpt["state_norm"]),
            Normalizer(**ckpt["action_norm"]),
            device=device,
            seed=seed,
        )

    def reset(self, seed: int) -> None:
        self.generator.manual_seed(seed)

    def _inputs(self, observation: Observation | Mapping[str, Any]):
        obs = (
            observation
            if isinstance(observation, Observation)
            else Observation.from_mapping(observation)
        )
        enabled = VARIANTS[self.variant]
        views: dict[str, np.ndarray] = {}
        for key in VIEW_KEYS:
            image = getattr(obs, key)
            if image is None and key not in enabled:
                image = np.zeros((OBS_IMAGE_SIZE, OBS_IMAGE_SIZE, 3), np.uint8)
            if image is None:
                raise PolicyError(
                    f"observation lacks the {key!r} view that variant {self.variant!r} uses"
                )
            image = np.asarray(image)
            if image.shape != (OBS_IMAGE_SIZE, OBS_IMAGE_SIZE, 3) or image.dtype != np.uint8:
                raise PolicyError(
                    f"{key!r} view must be ({OBS_IMAGE_SIZE}, {OBS_IMAGE_SIZE}, 3) uint8, got "
                    f"{image.shape} {image.dtype}"
                )
            views[key] = image
        state = np.asarray(obs.state, dtype=np.float32)
        if state.shape != (STATE_DIM,) or not np.isfinite(state).all():
            raise PolicyError(f"state must be {STATE_DIM} finite numbers, got shape {state.shape}")
        if not isinstance(obs.prompt, str) or not obs.prompt.strip():
            raise PolicyError(f"prompt must be a non-empty string, got {obs.prompt!r}")
        images = stack_views([views], self.config.model.image_size, None).to(self.device)
        text = self.prompts.get([obs.prompt]).to(self.device)
        return (
            images,
            text,
            self.state_norm.normalize(torch.from_numpy(state)[None]).to(self.device),
        )

    @torch.no_grad()
    def act_chunk(self, observation: Observation | Mapping[str, Any]) -> np.ndarray:
        """The predicted chunk `(horizon, 7)` in physical units, gripper thresholded to 0/1."""
        ctx = self.model.encode(*self._inputs(observation))
        chunk = self.action_norm.denormalize(self.model.sample(ctx, generator=self.generator))[0]
        chunk[:, -1] = (chunk[:, -1] > 0.5).float()
        return chunk.cpu().numpy().astype(np.float64)

    def act(self, observation: Observation | Mapping[str, Any]) -> np.ndarray:
        """The action to execute now `(7,)`: the first of the chunk (as the paper does)."""
        return self.act_chunk(observation)[0]

    @torch.no_grad()
    def explain(self, observation: Observation | Mapping[str, Any]) -> Explanation:
        """The chunk plus the DiT's cross-attention weights over the vision-language tokens."""
        ctx = self.model.encode(*self._inputs(observation))
        cfg, per_step = self.config.model, []

        def velocity(x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
            v, weights = self.model.velocity(ctx, x, t, need_weights=True)
            per_step.append(torch.stack([w[0] for w in weights]))
            return v

        shape = (1, cfg.horizon, cfg.action_dim)
        noise = torch.randn(shape, generator=self.generator, device=self.device)
        chunk = self.action_norm.denormalize(flow.euler_sample(velocity, noise, cfg.flow_steps))[0]
        chunk[:, -1] = (chunk[:, -1] > 0.5).float()
        attn = torch.stack(per_step).cpu().numpy()
        return Explanation(chunk.cpu().numpy().astype(np.float64), attn, self.model.token_layout)

"""Typed configuration of the learned policy: modality variants, model, training and presets.

Nothing here imports torch: configs are plain frozen dataclasses validated in `__post_init__`,
so the CLI can reject a bad value before any heavy import.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from policy.errors import PolicyError as PolicyError  # re-exported: used with the config
from policy.flags import flag

# View keys in token order; the token layout never changes between variants.
RGB, THERMAL, DEPTH = "rgb", "thermal", "depth"
VIEW_KEYS: tuple[str, ...] = (RGB, THERMAL, DEPTH)
PROMPT, STATE = "prompt", "state"

# Modality variants (the paper's ablation): a view not listed is fed as a zero image.
VARIANTS: dict[str, tuple[str, ...]] = {
    "rgb": (RGB,),
    "rgbd": (RGB, DEPTH),
    "rgbt": (RGB, THERMAL),
    "rgbtd": (RGB, THERMAL, DEPTH),
}
# Backbones by name; the builders (and their torch / transformers imports) live in backbones.py.
VISION_BACKBONES: tuple[str, ...] = ("vit", "cnn", "keypoints", "hf")
TEXT_ENCODERS: tuple[str, ...] = ("minilm", "hash")
# The thermal camera's gains, as recorder.metadata.THERMAL_GAINS and studio.sim.thermal.GAINS
# (a test keeps the three equal; policy imports neither package at module level).
THERMAL_GAINS: tuple[str, ...] = ("auto", "ambient")

OBS_IMAGE_SIZE = 224  # [px] the observation contract: three 224x224x3 uint8 views
STATE_DIM = 8  # 7 slave joint positions [rad] + gripper as /slave/joint_states has it (width [m])
ACTION_DIM = 7  # EE translation delta [m] (3), axis-angle delta [rad] (3), gripper 0/1


def view_mask(variant: str) -> tuple[bool, ...]:
    """Which of VIEW_KEYS are enabled for `variant` (disabled views become zero images)."""
    if variant not in VARIANTS:
        raise PolicyError(f"Unknown variant {variant!r}; available: {sorted(VARIANTS)}")
    return tuple(key in VARIANTS[variant] for key in VIEW_KEYS)


def _positive(obj: object, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not value > 0:
            raise PolicyError(f"{type(obj).__name__}.{name} must be > 0, got {value!r}")


@dataclass(frozen=True)
class ModelConfig:
    """Architecture: shared vision encoder over three views, frozen text encoder, DiT head."""

    variant: str = "rgbtd"
    # Vision: images are resized from the 224 px observation to `image_size` before encoding.
    image_size: int = 224
    backbone: str = flag("vit", "vision backbone: " + ", ".join(VISION_BACKBONES))
    backbone_path: str | None = flag(None, "local transformers directory for --backbone hf")
    patch_size: int = 16
    vision_dim: int = 384
    vision_depth: int = 6
    vision_heads: int = 6
    vision_keypoints: int = 16  # tokens per view of the `keypoints` backbone
    keypoint_temperature: float = flag(
        1.0, "keypoints backbone: the spatial softmax's initial temperature (learned)"
    )
    # `keypoints` backbone: each keypoint's (u, v) also enters as sin / cos at F octaves
    # (pi 2^0 .. pi 2^(F-1)), so a shift of a pixel or two moves its token by O(1) (0: (u, v) only).
    keypoint_fourier: int = flag(
        0, "keypoints backbone: sin/cos features of the keypoint coordinates at F octaves", "F"
    )
    # `keypoints` backbone only: the prompt scales the feature channels its spatial softmax reads
    # (a_k(F * (1 + gamma(p)))), so where each keypoint looks depends on the instruction and its
    # coordinates can say "the prompted bottle is on the left" directly (policy/model.py).
    prompt_keypoints: bool = flag(
        False, "keypoints backbone: the prompt steers where the keypoints look"
    )
    # `keypoints` backbone only: each view's keypoints pick their cells from the features of all
    # three views at that cell (the RGB-D and thermal cameras aim at the bench from ~10 cm apart:
    # a bottle's centre lands 0.4-1.5 px apart in the 64 px views, under half a cell of the
    # keypoint grid), not from their own view's alone: "a bottle in RGB that is not warm in
    # thermal" (the cold bottle, near ambient) is then one linear read-out at a cell instead of
    # a comparison the head must learn across tokens (policy/backbones.py).
    keypoint_cross_view: bool = flag(
        False, "keypoints backbone: keypoints read all three views at a cell"
    )
    # Centre the frozen prompt embeddings on the mean of the training prompts' (set by the
    # trainer, saved with the weights), as state and actions are standardised: the part the
    # prompts share says nothing about which object to take; what is left tells them apart.
    prompt_center: bool = flag(False, "centre the prompt embeddings on the training prompts' mean")
    # The thermal camera gain the training episodes were recorded with ("auto": per-frame AGC,
    # "ambient": ambient-referenced; studio/sim/thermal.py). Set by the trainer from the episodes'
    # metadata, not chosen: evaluation renders the thermal view with the same gain.
    thermal_gain: str = "auto"
    # Language: pooled sentence embedding -> one token.
    text_encoder: str = "minilm"
    text_dim: int = 384
    # Action head: a DiT over [state token, horizon action tokens] cross-attending to VL tokens.
    dit_dim: int = 512
    dit_depth: int = 16
    dit_heads: int = 8
    mlp_ratio: int = 4
    horizon: int = 16
    flow_steps: int = 4  # Euler steps at inference
    state_dim: int = STATE_DIM
    action_dim: int = ACTION_DIM

    def __post_init__(self) -> None:
        view_mask(self.variant)
        if self.backbone not in VISION_BACKBONES:
            raise PolicyError(
                f"Unknown backbone {self.backbone!r}; available: {list(VISION_BACKBONES)}"
            )
        if self.backbone == "hf" and not self.backbone_path:
            raise PolicyError("backbone 'hf' needs backbone_path (a local model directory)")
        if self.thermal_gain not in THERMAL_GAINS:
            raise PolicyError(
                f"Unknown thermal_gain {self.thermal_gain!r}; available: {list(THERMAL_GAINS)}"
            )
        if self.text_encoder not in TEXT_ENCODERS:
            raise PolicyError(
                f"Unknown text encoder {self.text_encoder!r}; available: {list(TEXT_ENCODERS)}"
            )
        _positive(self, "image_size", "patch_size", "vision_dim", "vision_depth", "text_dim")
        _positive(self, "dit_dim", "dit_depth", "horizon", "flow_steps", "mlp_ratio")
        if self.backbone == "vit" and self.image_size % self.patch_size:
            raise PolicyError(
                f"image_size {self.image_size} is not a multiple of patch_size {self.patch_size}"
            )
        if not self.keypoint_temperature > 0:
            raise PolicyError(
                f"keypoint_temperature must be > 0, got {self.keypoint_temperature!r}"
            )
        if not 0 <= self.keypoint_fourier <= 12:
            raise PolicyError(
                f"keypoint_fourier must be 0..12 octaves, got {self.keypoint_fourier!r}"
            )
        if self.backbone == "keypoints" and (self.image_size % 4 or self.vision_keypoints < 1):
            raise PolicyError(
                f"keypoints backbone needs image_size divisible by 4 and vision_keypoints >= 1, "
                f"got {self.image_size}, {self.vision_keypoints}"
            )
        for switch in ("prompt_keypoints", "keypoint_cross_view"):
            if getattr(self, switch) and self.backbone != "keypoints":
                raise PolicyError(f"{switch} needs backbone 'keypoints', got {self.backbone!r}")
        if self.backbone == "cnn" and self.image_size % 8:
            raise PolicyError(
                f"cnn backbone needs image_size divisible by 8, got {self.image_size}"
            )
        for dim, heads in (("vision_dim", "vision_heads"), ("dit_dim", "dit_heads")):
            if getattr(self, dim) % getattr(self, heads):
                raise PolicyError(
                    f"{dim} {getattr(self, dim)} is not divisible by {heads} {getattr(self, heads)}"
                )
        if (self.state_dim, self.action_dim) != (STATE_DIM, ACTION_DIM):
            raise PolicyError(
                f"state_dim/action_dim are fixed by the contract at {STATE_DIM}/{ACTION_DIM}, "
                f"got {self.state_dim}/{self.action_dim}"
            )


# The smallest area fraction the RGB view's random resized crop keeps, unless a preset says
# otherwise (TrainConfig.rgb_crop; policy/augment.py).
DEFAULT_RGB_CROP = 0.7


@dataclass(frozen=True)
class TrainConfig:
    """Optimiser and schedule; defaults are the paper's (AdamW, 3e-5 cosine, 5% warm-up)."""

    steps: int = flag(5000, "optimiser steps")
    batch_size: int = 16  # per process, per micro-step
    grad_accum: int = flag(8, "micro-batches per step")
    lr: float = flag(3e-5, "peak learning rate")
    betas: tuple[float, float] = (0.95, 0.999)
    eps: float = 1e-8
    weight_decay: float = 1e-4
    warmup_frac: float = 0.05
    grad_clip: float = 1.0
    seed: int = flag(0, "seed of the weights, the sampling and the augmentation")
    log_every: int = 10
    checkpoint_every: int = 500
    keep_checkpoints: int = 2
    mixed_precision: bool = True  # bf16 autocast + TF32 where the device supports them
    # Oversampling of each episode's first `early_steps` samples, where the demonstration
    # commits to a target while the arm's state does not reveal which one yet: a fraction
    # `early_frac` of every batch is drawn from them (0: uniform over all samples).
    early_frac: float = flag(
        0.0, "fraction of each batch from the first --early-steps samples of episodes"
    )
    early_steps: int = flag(10, "see --early-frac")
    # The smallest area fraction the RGB view's random resized crop keeps (policy/augment.py);
    # 1.0: no crop (the photometric perturbations stay).
    rgb_crop: float = flag(
        DEFAULT_RGB_CROP,
        "smallest area fraction the RGB random resized crop keeps, in (0, 1]; 1: no crop",
        "F",
    )
    # False: the RGB view gets the crop only, none of the photometric perturbations (brightness,
    # contrast, saturation, channel gain, noise); the ablation of the asymmetric augmentation.
    rgb_photometric: bool = flag(
        True,
        "the RGB view's photometric augmentation (brightness, contrast, saturation, colour gain, "
        "noise); --no-rgb-photometric keeps the crop only",
    )
    # How many times more often a sample of a correction episode (operator `correction`:
    # `safenight improve`'s takeovers) is drawn than a demonstration's; 1.0: all uniform.
    correction_weight: float = flag(
        1.0,
        "draw samples of correction episodes (safenight improve) W times as often as a "
        "demonstration's (1: uniform)",
        "W",
    )

    def __post_init__(self) -> None:
        _positive(self, "steps", "batch_size", "grad_accum", "lr", "log_every")
        if not self.correction_weight > 0:
            raise PolicyError(f"correction_weight must be > 0, got {self.correction_weight!r}")
        _positive(self, "checkpoint_every", "keep_checkpoints")
        if not 0.0 <= self.early_frac <= 1.0 or self.early_steps < 1:
            raise PolicyError(
                f"need 0 <= early_frac <= 1 and early_steps >= 1, got "
                f"{self.early_frac!r}, {self.early_steps!r}"
            )
        if not 0.0 < self.rgb_crop <= 1.0:
            raise PolicyError(f"rgb_crop must be in (0, 1], got {self.rgb_crop!r}")
        if not 0.0 <= self.warmup_frac < 1.0:
            raise PolicyError(f"warmup_frac must be in [0, 1), got {self.warmup_frac!r}")
        if not all(0.0 <= b < 1.0 for b in self.betas) or len(self.betas) != 2:
            raise PolicyError(f"betas must be two numbers in [0, 1), got {self.betas!r}")
        if self.weight_decay < 0 or self.eps <= 0 or self.grad_clip < 0:
            raise PolicyError(
                f"need weight_decay >= 0, eps > 0, grad_clip >= 0; got "
                f"{self.weight_decay!r}, {self.eps!r}, {self.grad_clip!r}"
            )

    @property
    def warmup_steps(self) -> int:
        return int(round(self.warmup_frac * self.steps))


@dataclass(frozen=True)
class RunConfig:
    """What a training run is: the model and its optimisation."""

    model: ModelConfig = field(default_factory=ModelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RunConfig:
        try:
            train = dict(data["train"])
            train["betas"] = tuple(train["betas"])
            model = dict(data["model"])
            if model.pop("prompt_film", False):  # the FiLM ablation, removed: it did not help
                raise PolicyError(
                    "this run was trained with prompt_film, which this version no longer has "
                    "(docs/experiments/2026-12-13-cpu-preset.md); train it again without it"
                )
            return cls(model=ModelConfig(**model), train=TrainConfig(**train))
        except (KeyError, TypeError) as exc:
            raise PolicyError(
                f"not a run config ({exc}); expected keys 'model' and 'train'"
            ) from exc


# `cpu` trains from scratch on 2 cores in minutes: 64 px views, a 2-layer ViT and a 4-layer DiT.
# Its lr is 1e-3 rather than the paper's 3e-5 because the paper fine-tunes a pretrained head for
# 5000 steps at batch 128, while this model starts from random weights and gets ~1500 steps at
# batch 32; at 3e-5 it barely leaves its initialisation in that budget.
PRESETS: dict[str, RunConfig] = {
    "paper": RunConfig(),
    "cpu": RunConfig(
        model=ModelConfig(
            image_size=64,
            backbone="keypoints",
            keypoint_temperature=0.1,
            prompt_keypoints=True,
            prompt_center=True,
            patch_size=8,
            vision_dim=128,
            vision_depth=2,
            vision_heads=4,
            dit_dim=128,
            dit_depth=4,
            dit_heads=4,
        ),
        train=TrainConfig(
            steps=1500,
            batch_size=32,
            grad_accum=1,
            lr=1e-3,
            log_every=10,
            checkpoint_every=250,
            early_frac=0.5,
            # No random resized crop of the RGB view: at 64 px it shifts the view by several
            # pixels with the action unchanged, so RGB cannot tell the policy where to grasp
            # (docs/experiments/2026-12-17-rgb-crop.md); the photometric perturbations stay.
            rgb_crop=1.0,
        ),
    ),
    # For tests and smoke runs only: trains in seconds, learns little.
    "tiny": RunConfig(
        model=ModelConfig(
            image_size=32,
            patch_size=8,
            vision_dim=32,
            vision_depth=1,
            vision_heads=2,
            text_encoder="hash",
            dit_dim=32,
            dit_depth=2,
            dit_heads=2,
            mlp_ratio=2,
            horizon=4,
        ),
        train=TrainConfig(
            steps=200, batch_size=8, grad_accum=1, lr=3e-3, log_every=5, checkpoint_every=50
        ),
    ),
}


def preset(name: str, *, model: Mapping[str, Any] | None = None, **train: Any) -> RunConfig:
    """`PRESETS[name]` with model fields from `model` and train fields from keywords replaced."""
    if name not in PRESETS:
        raise PolicyError(f"Unknown preset {name!r}; available: {sorted(PRESETS)}")
    base = PRESETS[name]
    try:
        return RunConfig(
            model=dataclasses.replace(base.model, **(model or {})),
            train=dataclasses.replace(base.train, **train),
        )
    except TypeError as exc:
        raise PolicyError(f"bad override for preset {name!r}: {exc}") from exc

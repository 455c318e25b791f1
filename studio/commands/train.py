"""`safenight train DATA_DIR --variant rgbtd --preset cpu --steps N --out RUN_DIR`.

Runs the trainer in this process and prints its progress as JSON lines (one object per line:
`start`, `step` with loss / lr / samples_per_s / eta_s, `checkpoint`, then `done` or `stopped`);
the same lines go to RUN_DIR/progress.jsonl. Re-running with the same --out resumes from the
newest checkpoint; SIGTERM stops after the current step with a checkpoint. Under
`torchrun --nproc_per_node=N -m studio.cli train ...` it trains with DDP (docs/training.md).
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from policy.config import PRESETS as _PRESETS
from policy.config import VARIANTS as _VARIANTS

# the names, from their one definition (policy.config imports no torch)
VARIANTS = tuple(_VARIANTS)
PRESETS = tuple(sorted(_PRESETS))


# Model switches `--X/--no-X` (unset: the preset's value) and every ModelConfig field the CLI sets.
_MODEL_SWITCHES = (
    ("--prompt-film", "FiLM the vision tokens by the prompt"),
    ("--prompt-keypoints", "keypoints backbone: the prompt steers where keypoints look"),
    ("--prompt-center", "centre prompt embeddings on the training prompts' mean"),
    ("--keypoint-cross-view", "keypoints backbone: keypoints read all three views at a cell"),
)
_MODEL_OVERRIDES = (
    "backbone",
    "prompt_film",
    "prompt_keypoints",
    "keypoint_temperature",
    "keypoint_fourier",
    "prompt_center",
    "keypoint_cross_view",
    "backbone_path",
)


def register(sub: Any) -> None:
    p = sub.add_parser("train", help="fine-tune the policy; prints JSON-lines progress")
    p.add_argument("data", metavar="DATA_DIR", help="recorded episodes, or synthetic[:EPISODES]")
    p.add_argument("--variant", default="rgbtd", choices=VARIANTS, help="modalities fed")
    p.add_argument("--preset", default="cpu", choices=PRESETS, help="model size and schedule")
    p.add_argument("--steps", type=int, default=None, help="optimiser steps (preset default)")
    p.add_argument("--out", required=True, metavar="RUN_DIR", help="run directory (resumes)")
    p.add_argument("--device", default="auto", help="auto, cpu, cuda or cuda:N")
    p.add_argument("--seed", type=int, default=None, help="seed (preset default 0)")
    p.add_argument("--grad-accum", type=int, default=None, help="micro-batches per step")
    p.add_argument("--lr", type=float, default=None, help="peak learning rate (preset default)")
    p.add_argument(
        "--early-frac",
        type=float,
        default=None,
        help="fraction of each batch from the first --early-steps samples of episodes",
    )
    p.add_argument("--early-steps", type=int, default=None, help="see --early-frac (10)")
    p.add_argument(
        "--correction-weight",
        type=float,
        default=None,
        metavar="W",
        help="draw samples of correction episodes (safenight improve) W times as often as a "
        "demonstration's (default 1: uniform)",
    )
    p.add_argument(
        "--rgb-crop",
        type=float,
        default=None,
        metavar="F",
        help="smallest area fraction the RGB random resized crop keeps, in (0, 1]; 1: no crop "
        "(preset default: cpu 1, paper 0.7)",
    )
    p.add_argument(
        "--rgb-photometric",
        default=None,
        action=argparse.BooleanOptionalAction,
        help="the RGB view's photometric augmentation (brightness, contrast, saturation, "
        "colour gain, noise); --no-rgb-photometric keeps the crop only (default: on)",
    )
    p.add_argument("--backbone", default=None, help="vision backbone: vit, cnn, keypoints or hf")
    for flag, what in _MODEL_SWITCHES:
        switch = argparse.BooleanOptionalAction
        p.add_argument(flag, default=None, action=switch, help=f"{what} (preset default)")
    p.add_argument(
        "--keypoint-temperature",
        type=float,
        default=None,
        help="keypoints backbone: initial spatial-softmax temperature (preset default)",
    )
    p.add_argument(
        "--keypoint-fourier",
        type=int,
        default=None,
        metavar="F",
        help="keypoints backbone: sin/cos features of the keypoint coordinates at F octaves",
    )
    p.add_argument("--backbone-path", default=None, help="local transformers dir for --backbone hf")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from policy.config import preset
    from policy.data import open_source
    from policy.train import train

    model: dict[str, Any] = {"variant": args.variant}
    for key in _MODEL_OVERRIDES:
        if getattr(args, key) is not None:
            model[key] = getattr(args, key)
    given = (
        ("steps", args.steps),
        ("seed", args.seed),
        ("grad_accum", args.grad_accum),
        ("lr", args.lr),
        ("early_frac", args.early_frac),
        ("early_steps", args.early_steps),
        ("correction_weight", args.correction_weight),
        ("rgb_crop", args.rgb_crop),
        ("rgb_photometric", args.rgb_photometric),
    )
    overrides = {k: v for k, v in given if v is not None}
    config = preset(args.preset, model=model, **overrides)
    # Recorded views are decoded once per episode at the model's image size (decoded-sample
    # cache, policy/data_mcap.py), so a training step costs the forward / backward only.
    source = open_source(
        args.data,
        horizon=config.model.horizon,
        seed=config.train.seed,
        image_size=config.model.image_size,
    )
    # The trainer reports on rank 0 only, so under torchrun one process prints.
    train(config, source, args.out, device=args.device, on_event=_print_line)
    return 0


def _print_line(event: dict[str, Any]) -> None:
    print(json.dumps(event), flush=True)

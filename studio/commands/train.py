"""`safenight train DATA_DIR --variant rgbtd --preset cpu --steps N --out RUN_DIR`.

Runs the trainer in this process and prints its progress as JSON lines (one object per line:
`start`, `step` with loss / lr / samples_per_s / eta_s, `checkpoint`, then `done` or `stopped`);
the same lines go to RUN_DIR/progress.jsonl. Re-running with the same --out resumes from the
newest checkpoint; SIGTERM stops after the current step with a checkpoint. Under
`torchrun --nproc_per_node=N -m studio.cli train ...` it trains with DDP (docs/training.md).
With `--ray ADDRESS` the run is one task on a Ray cluster (`studio/cluster/training.py`): the
same lines, streamed back; DATA_DIR and --out must be on storage every node reaches.
"""

from __future__ import annotations

import argparse
import json
import os
from typing import Any

from policy.config import PRESETS, VARIANTS, ModelConfig, TrainConfig
from policy.flags import flag_fields
from studio.cluster.ray_pool import ADDRESS_HELP, check_address
from studio.errors import StudioError

# The config classes whose `flag(...)` fields the command sets, each one `--field-name`.
SECTIONS = (ModelConfig, TrainConfig)


def register(sub: Any) -> None:
    p = sub.add_parser("train", help="fine-tune the policy; prints JSON-lines progress")
    p.add_argument("data", metavar="DATA_DIR", help="recorded episodes, or synthetic[:EPISODES]")
    p.add_argument("--variant", default="rgbtd", choices=tuple(VARIANTS), help="modalities fed")
    p.add_argument("--preset", default="cpu", choices=sorted(PRESETS), help="model size, schedule")
    p.add_argument("--out", required=True, metavar="RUN_DIR", help="run directory (resumes)")
    p.add_argument("--device", default="auto", help="auto, cpu, cuda or cuda:N")
    p.add_argument("--ray", metavar="ADDRESS", help="train as one task; " + ADDRESS_HELP)
    for cls in SECTIONS:
        for f in flag_fields(cls):
            name, what = "--" + f.name.replace("_", "-"), f"{f.help} (preset default)"
            if f.kind is bool:
                action = argparse.BooleanOptionalAction
                p.add_argument(name, default=None, action=action, help=what)
            else:
                p.add_argument(name, type=f.kind, default=None, metavar=f.metavar, help=what)
    p.set_defaults(func=run)


def given(args: argparse.Namespace, cls: type) -> dict[str, Any]:
    """The fields of config class `cls` the command line set."""
    values = ((f.name, getattr(args, f.name)) for f in flag_fields(cls))
    return {name: v for name, v in values if v is not None}


def run(args: argparse.Namespace) -> int:
    from policy.config import preset
    from policy.data import open_source
    from policy.train import train

    model = {"variant": args.variant, **given(args, ModelConfig)}
    config = preset(args.preset, model=model, **given(args, TrainConfig))
    if args.ray is not None:
        return _on_ray(args, config)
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
    if int(os.environ.get("WORLD_SIZE", "1")) > 1:
        _leave_now()
    return 0


def _leave_now() -> None:
    """End a torchrun rank without the interpreter's teardown, once its run is written and its
    process group destroyed: under load, gloo's C++ threads were sometimes still being torn
    down at exit and the rank aborted ("terminate called without an active exception", a CI
    failure) after its work was done, which torchrun reports as a failed run
    (pytorch/pytorch#190489 and #179291 describe the same abort)."""
    import sys

    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


def _on_ray(args: argparse.Namespace, config: Any) -> int:
    import threading

    from policy.train import sigterm_sets
    from studio.cluster.training import train_on_ray

    if int(os.environ.get("WORLD_SIZE", "1")) > 1:
        raise StudioError("--ray trains one process; DDP runs under torchrun without --ray")
    address, stop = check_address(args.ray), threading.Event()
    with sigterm_sets(stop):
        train_on_ray(
            address,
            config,
            args.data,
            args.out,
            device=args.device,
            on_event=_print_line,
            stop=stop,
        )
    return 0


def _print_line(event: dict[str, Any]) -> None:
    print(json.dumps(event), flush=True)

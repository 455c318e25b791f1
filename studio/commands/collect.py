"""`safenight collect`: scripted demonstrations, headless and as fast as possible, into a dataset.

Records through exactly the code the studio uses (TeleopSession -> recorder.Recorder). Re-running
adds episodes; nothing already recorded is overwritten. Episodes are auto-labelled by the
scenario's success predicate. Seeds run from --seed upwards; layout variants cycle through the
scenario's training variants unless --variant is given.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from studio.errors import StudioError


def register(sub: Any) -> None:
    p = sub.add_parser("collect", help="record scripted demonstrations (headless, batch speed)")
    p.add_argument("--scenario", required=True, help="hot_cold, buried or mirror")
    p.add_argument("--episodes", type=int, required=True, help="how many episodes to add")
    p.add_argument("--out", type=Path, required=True, help="dataset folder (created if missing)")
    p.add_argument("--seed", type=int, default=0, help="seed of the first episode")
    p.add_argument("--lighting", default="normal", help="normal or dim")
    p.add_argument("--prompt", default=None, help="fix the prompt (default: drawn per seed)")
    p.add_argument(
        "--variant", default=None, help="fix the layout variant (default: cycle training variants)"
    )
    p.add_argument(
        "--thermal-gain",
        default="auto",
        help="thermal camera gain: auto (per-frame AGC, the camera's default) or ambient "
        "(a fixed range around the ambient temperature); policies trained on the episodes "
        "are evaluated with the same",
    )
    p.add_argument(
        "--no-sensors", action="store_true", help="skip camera frames (joint streams only)"
    )
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeRemainingColumn,
    )

    from recorder import Recorder, RecorderConfig
    from studio.sim.scenarios import scenario_class
    from studio.sim.scene import WorldConfig
    from studio.teleop.episode import run_scripted_episode

    cls = scenario_class(args.scenario)
    if args.episodes < 1:
        raise StudioError(f"--episodes must be at least 1, got {args.episodes}")
    if args.variant is not None and args.variant not in cls.variants:
        raise StudioError(
            f"Scenario {cls.name!r} has no variant {args.variant!r}; "
            f"available: {list(cls.variants)}"
        )
    if args.prompt is not None and args.prompt not in cls.prompts:
        raise StudioError(
            f"Scenario {cls.name!r} does not accept the prompt {args.prompt!r}; "
            f"accepted: {list(cls.prompts)}"
        )
    configs = [
        WorldConfig(
            args.scenario,
            seed=args.seed + i,
            prompt=args.prompt,
            lighting=args.lighting,
            thermal_gain=args.thermal_gain,
            variant=args.variant
            or cls.training_variants[(args.seed + i) % len(cls.training_variants)],
        )
        for i in range(args.episodes)
    ]
    try:
        recorder = Recorder.create(args.out, config=RecorderConfig(on_backlog="block"))
    except OSError as exc:
        raise StudioError(
            f"Cannot create the dataset folder {str(args.out)!r} ({exc.strerror})"
        ) from None
    outcomes = []
    with (
        recorder,
        Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("{task.fields[ok]} ok"),
            TimeRemainingColumn(),
            transient=args.json,
        ) as bar,
    ):
        task = bar.add_task(f"collect {args.scenario}", total=len(configs), ok=0)
        for cfg in configs:
            outcomes.append(
                run_scripted_episode(cfg, recorder=recorder, sensors=not args.no_sensors)
            )
            bar.update(task, advance=1, ok=sum(o.success for o in outcomes))
    summary = {
        "scenario": args.scenario,
        "episodes": len(outcomes),
        "successes": sum(o.success for o in outcomes),
        "sim_seconds": round(sum(o.duration_s for o in outcomes), 3),
        "out": str(args.out),
        "episode_ids": [o.episode_id for o in outcomes],
    }
    if args.json:
        print(json.dumps(summary))
    else:
        print(
            f"recorded {summary['episodes']} episodes ({summary['successes']} successful) "
            f"into {args.out}"
        )
    return 0

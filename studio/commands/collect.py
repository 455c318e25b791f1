"""`safenight collect`: scripted demonstrations, headless and as fast as possible, into a dataset.

Records through exactly the code the studio uses (TeleopSession -> recorder.Recorder). Re-running
adds episodes; nothing already recorded is overwritten. Episodes are auto-labelled by the
scenario's success predicate. Seeds run from --seed upwards; layout variants cycle through the
scenario's training variants unless --variant is given.

`--counterbalance` (hot_cold) records each layout seed under every prompt, with the bottles as
drawn and swapped (`Scenario.swap`): four episodes per seed with identical RGB and depth, each
bottle the target under each prompt. In such a dataset no layout predicts the demonstrated
target by itself, so a policy cannot lower its loss by memorising layouts; only the thermal view
read together with the prompt does. A full factorial design, as an experimenter counterbalances
conditions.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

from studio.cluster.ray_pool import cluster
from studio.commands.ray_option import add_ray_option
from studio.commands.recording_option import add_raw_every
from studio.errors import StudioError

if TYPE_CHECKING:
    from studio.sim.scenarios.base import Scenario
    from studio.sim.scene import WorldConfig
    from studio.teleop.episode import EpisodeOutcome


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
        "--counterbalance",
        action="store_true",
        help="record each layout seed under every prompt, targets as drawn and swapped "
        "(hot_cold: 4 episodes per seed; --episodes must be a multiple of 4)",
    )
    p.add_argument(
        "--no-sensors", action="store_true", help="skip camera frames (joint streams only)"
    )
    add_ray_option(p, "the episodes")
    add_raw_every(p)
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.set_defaults(func=run)


def episode_configs(args: argparse.Namespace, cls: type[Scenario]) -> list[WorldConfig]:
    """The worlds to record, in order; StudioError for a --counterbalance the scenario cannot."""
    from studio.sim.scene import WorldConfig

    def config(seed: int, prompt: str | None, swap: bool = False) -> WorldConfig:
        variant = args.variant or cls.training_variants[seed % len(cls.training_variants)]
        return WorldConfig(
            args.scenario,
            seed=seed,
            prompt=prompt,
            lighting=args.lighting,
            thermal_gain=args.thermal_gain,
            variant=variant,
            swap=swap,
        )

    if not args.counterbalance:
        return [config(args.seed + i, args.prompt) for i in range(args.episodes)]
    if not cls.swappable:
        from studio.sim.scenarios import swappable_scenarios

        raise StudioError(
            f"--counterbalance needs a scenario whose two targets can swap; {cls.name!r} has "
            f"none (accepted: {swappable_scenarios()})"
        )
    if args.prompt is not None:
        raise StudioError("--counterbalance records every prompt; drop --prompt")
    group = 2 * len(cls.prompts)
    if args.episodes % group:
        raise StudioError(
            f"--counterbalance records {group} episodes per seed; --episodes must be a "
            f"multiple of {group}, got {args.episodes}"
        )
    return [
        config(args.seed + i, prompt, swap)
        for i in range(args.episodes // group)
        for prompt in cls.prompts
        for swap in (False, True)
    ]


def run(args: argparse.Namespace) -> int:
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeRemainingColumn,
    )

    from studio.sim.scenarios import scenario_class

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
    configs = episode_configs(args, cls)
    try:
        Path(args.out).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise StudioError(
            f"Cannot create the dataset folder {str(args.out)!r} ({exc.strerror})"
        ) from None
    from studio.teleop.episode import record_episodes  # after the checks: seconds of imports

    outcomes: list[EpisodeOutcome] = []
    with (
        cluster(args.ray),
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
        sensors, ray = not args.no_sensors, args.ray is not None
        episodes = record_episodes(
            configs, args.out, sensors=sensors, ray=ray, raw_every=args.raw_every
        )
        for outcome in episodes:
            outcomes.append(outcome)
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

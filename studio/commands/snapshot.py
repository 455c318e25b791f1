"""`safenight snapshot`: the three views of a scenario's initial state, written to a folder."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any


def register(sub: Any) -> None:
    p = sub.add_parser("snapshot", help="render RGB / thermal / depth of a scenario to PNG + NPY")
    p.add_argument("--scenario", required=True, help="hot_cold, buried or mirror")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--lighting", default="normal", help="normal or dim")
    p.add_argument(
        "--prompt",
        default=None,
        help="one of the scenario's prompts (default: drawn from the seed)",
    )
    p.add_argument(
        "--variant", default=None, help="scenario layout variant (default: the scenario's first)"
    )
    p.add_argument("--out", required=True, type=Path, help="output directory")
    p.add_argument("--json", action="store_true", help="print meta.json to stdout")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from studio.sim.scenarios import scenario_class
    from studio.sim.scene import WorldConfig
    from studio.sim.snapshot import take_snapshot

    scenario_class(args.scenario)  # fail fast, before any rendering, listing the known ones
    config = WorldConfig(
        args.scenario,
        seed=args.seed,
        variant=args.variant,
        prompt=args.prompt,
        lighting=args.lighting,
    )
    meta = take_snapshot(config, args.out)
    if args.json:
        print(json.dumps(meta))
    else:
        print(
            f"wrote {args.out}/{{rgb,thermal,depth}}.png, raw arrays and meta.json "
            f"({meta['scenario']}, seed {meta['seed']}, {meta['lighting']}: {meta['prompt']!r})"
        )
    return 0

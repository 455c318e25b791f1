"""`safenight bench <target> --json`: benchmarks that print one JSON object of figures."""

from __future__ import annotations

import argparse
import importlib
import json
from pathlib import Path
from typing import Any

from studio.errors import StudioError

# target -> "module:function"; each function takes the parsed args and returns a dict of figures.
BENCHES: dict[str, str] = {
    "sim": "studio.bench.sim:bench_sim",
    "filter": "studio.bench.filter:bench_filter",
    "safety": "studio.eval.adversarial:bench_safety",
    "teleop": "studio.bench.teleop:bench_teleop",
    "teleop-ui": "studio.bench.teleop_ui:bench_teleop_ui",
    "teleop-keys": "studio.bench.key_replay:bench_key_replay",
    "record": "studio.bench.record:bench_record",
    "policy": "studio.bench.policy:bench_policy",
    "studio": "studio.bench.studio:bench_studio",
    "sweep": "studio.bench.sweep:bench_sweep",
}


def register(sub: Any) -> None:
    p = sub.add_parser("bench", help="print performance figures as JSON")
    p.add_argument("target", help=f"one of: {', '.join(sorted(BENCHES))}")
    p.add_argument("--json", action="store_true", help="print one JSON object (the default)")
    p.add_argument("--quick", action="store_true", help="fewer iterations (smoke run)")
    p.add_argument(
        "--docs",
        type=Path,
        default=None,
        metavar="FILE",
        help="also write the figures as this target's section of a Markdown file "
        "(docs/benchmarks.md), replacing its earlier one",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.target not in BENCHES:
        raise StudioError(f"Unknown bench target {args.target!r}; available: {sorted(BENCHES)}")
    module, func = BENCHES[args.target].split(":")
    figures = getattr(importlib.import_module(module), func)(quick=args.quick)
    print(json.dumps(figures, indent=None if args.json else 2, sort_keys=False))
    if args.docs is not None:
        from studio.bench.docs import write
        from studio.eval.report import machine

        quick = " --quick" if args.quick else ""
        command = f"safenight bench {args.target}{quick} --json --docs {args.docs}"
        write(args.docs, args.target, command, figures, machine())
    return 0

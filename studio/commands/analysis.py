"""`safenight attention | view-reliance`: what a trained policy looks at (the attention
ablation) and how much it reads each view (studio/eval/attention.py, reliance.py)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from studio.commands.common import progress_bar
from studio.commands.eval import CASES
from studio.eval.cases import HELD_OUT_SEED, LIGHTINGS


def register(sub: Any) -> None:
    p = sub.add_parser("attention", help="attention ablation: E, r and hot-object mass +- thermal")
    p.add_argument("--checkpoint", required=True, metavar="RUN_DIR", help="an rgbt / rgbtd run")
    p.add_argument(
        "--out", required=True, type=Path, metavar="DIR", help="overlays + attention.json"
    )
    p.add_argument("--episodes", type=int, default=10, help="hot_cold seeds (paper: 10)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_attention)

    p = sub.add_parser(
        "view-reliance", help="how far the first proposal moves when each view is blanked"
    )
    p.add_argument("--checkpoint", required=True, metavar="RUN_DIR", help="a trained run")
    p.add_argument("--case", required=True, choices=CASES, help="the trials' worlds")
    p.add_argument("--lighting", default="normal", choices=LIGHTINGS)
    p.add_argument("--trials", type=int, default=20, help="world seeds (at least 2)")
    p.add_argument("--seed", type=int, default=HELD_OUT_SEED, help="world seed of the first")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_reliance)


def run_attention(args: argparse.Namespace) -> int:
    from studio.eval.attention import run_attention as ablate

    with progress_bar(args.json) as bar:
        task = bar.add_task("attention", total=args.episodes, info="")
        summary = ablate(
            args.checkpoint,
            args.out,
            episodes=args.episodes,
            seed=args.seed,
            on_episode=lambda k, n: bar.update(task, completed=k),
        )
    if args.json:
        print(json.dumps(summary))
    else:
        for name in ("with_thermal", "without_thermal"):
            m = summary[name]
            print(
                f"{name}: E {m['entropy']:.3f}, r {m['pearson_r']:+.3f}, hot mass "
                f"{100 * m['hot_mass']:.1f}% (area {100 * m['hot_area']:.1f}%)"
            )
        print(f"overlays in {args.out}")
    return 0


def run_reliance(args: argparse.Namespace) -> int:
    from studio.eval.reliance import load_policy, run_view_reliance

    policy = load_policy(args.checkpoint, args.case, trials=args.trials, lighting=args.lighting)
    with progress_bar(args.json) as bar:
        task = bar.add_task("observations", total=args.trials, info="")
        out = run_view_reliance(
            args.checkpoint,
            args.case,
            trials=args.trials,
            seed=args.seed,
            lighting=args.lighting,
            policy=policy,
            on_trial=lambda k, n: bar.update(task, completed=k),
        )
    if args.json:
        print(json.dumps(out))
    else:
        print(
            f"{out['variant']} on {out['case']} ({out['trials']} worlds): first proposal "
            f"{100 * out['displacement_m']:.1f} cm; layout spread "
            f"{100 * out['layout_spread_m']:.2f} cm, noise spread "
            f"{100 * out['noise_spread_m']:.2f} cm"
        )
        for view, m in out["blank"].items():
            mean, most = 100 * m["mean_m"], 100 * m["max_m"]
            print(f"  {view} blanked: moves it {mean:.2f} cm (max {most:.2f})")
    return 0

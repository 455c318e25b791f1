"""`safenight improve`: rounds of on-policy corrections (the scripted expert takes over where
the policy drifts), fine-tuning on them, and a held-out evaluation per round
(studio/eval/improve.py)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from studio.eval.cases import HELD_OUT_SEED, LIGHTINGS


def register(sub: Any) -> None:
    from studio.eval.cases import DRIFT_M, PATIENCE
    from studio.eval.improve import SCENARIOS

    p = sub.add_parser("improve", help="on-policy corrections -> retrain -> evaluate, in rounds")
    p.add_argument("--checkpoint", required=True, type=Path, metavar="RUN_DIR")
    p.add_argument("--scenario", required=True, choices=SCENARIOS)
    p.add_argument("--data", required=True, type=Path, help="the run's demonstrations")
    p.add_argument("--out", type=Path, default=None, help="default out/improve/<scenario>")
    p.add_argument("--rounds", type=int, default=1)
    p.add_argument("--episodes", type=int, default=8, help="corrected rollouts per round")
    p.add_argument("--steps", type=int, default=300, help="fine-tuning steps per round")
    p.add_argument("--eval-trials", type=int, default=20, help="held-out trials per round")
    p.add_argument("--seed", type=int, default=500, help="world seed of the first rollout")
    p.add_argument("--eval-seed", type=int, default=HELD_OUT_SEED)
    p.add_argument("--lighting", default="normal", choices=LIGHTINGS)
    p.add_argument(
        "--drift",
        type=float,
        default=DRIFT_M,
        metavar="M",
        help=f"take over beyond this distance from the expert's path [m] (default {DRIFT_M}; "
        f"also after {PATIENCE}x the expert's plan without success)",
    )
    p.add_argument(
        "--correction-weight",
        type=float,
        default=1.0,
        metavar="W",
        help="fine-tuning draws a correction's samples W times as often as a demonstration's",
    )
    p.add_argument("--jobs", type=int, default=1, help="evaluation worker processes")
    p.add_argument("--device", default="cpu", help="training device: cpu, cuda, auto")
    p.add_argument(
        "--time-limit", type=float, default=None, help="evaluation trials' limit [s] (smoke)"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from studio.commands.common import progress_bar, stage_progress
    from studio.eval.improve import ImproveConfig, run_improve

    cfg = ImproveConfig(
        checkpoint=args.checkpoint,
        scenario=args.scenario,
        data=args.data,
        out=args.out or Path("out") / "improve" / args.scenario,
        rounds=args.rounds,
        episodes=args.episodes,
        steps=args.steps,
        eval_trials=args.eval_trials,
        seed=args.seed,
        eval_seed=args.eval_seed,
        lighting=args.lighting,
        drift_m=args.drift,
        correction_weight=args.correction_weight,
        jobs=args.jobs,
        time_limit_s=args.time_limit,
        device=args.device,
    )
    with progress_bar(args.json) as bar:
        doc = run_improve(cfg, stage_progress(bar))
    if args.json:
        print(json.dumps(doc))
    else:
        for row in doc["rounds"]:
            print(f"round {row['round']}: {row['successes']}/{row['trials']} held-out successes")
        print(f"report: {cfg.out / 'improve.md'}")
    return 0

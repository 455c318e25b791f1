"""`safenight reproduce`: collect -> train the four variants -> sweep -> report, for one
scenario, resumable (studio/eval/pipeline.py)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from studio.cluster.ray_pool import cluster
from studio.commands.common import (
    HELD_OUT_HELP,
    check_jobs,
    command_line,
    progress_bar,
    stage_progress,
    write_docs,
)
from studio.commands.ray_option import add_ray_option
from studio.eval.cases import HELD_OUT_SEED, SCENARIOS


def register(sub: Any) -> None:
    p = sub.add_parser("reproduce", help="collect, train the four variants, sweep, report")
    p.add_argument("--scenario", required=True, choices=SCENARIOS)
    p.add_argument("--preset", default="cpu", choices=("cpu", "paper", "tiny"))
    p.add_argument("--out", type=Path, default=None, help="default out/reproduce/<scenario>")
    p.add_argument("--episodes", type=int, default=24, help="scripted demonstrations")
    p.add_argument("--steps", type=int, default=None, help="training steps (preset default)")
    p.add_argument("--trials", type=int, default=None, help="N per cell (default: the paper's)")
    p.add_argument("--mirror-trials", type=int, default=None, help="N per Scenario III cell")
    p.add_argument("--variants", nargs="+", default=["rgb", "rgbd", "rgbt", "rgbtd"])
    p.add_argument("--jobs", type=int, default=1, help="sweep worker processes")
    add_ray_option(p, "collection and the sweep (training stays on this machine's device)")
    p.add_argument("--device", default="cpu", help="training device: cpu, cuda, auto")
    p.add_argument("--seed", type=int, default=0, help="world seed of the first demonstration")
    p.add_argument(
        "--eval-seed",
        type=int,
        default=HELD_OUT_SEED,
        help=f"world seed of the sweep's first trial ({HELD_OUT_HELP}; must miss theirs)",
    )
    p.add_argument(
        "--time-limit", type=float, default=None, help="closed-loop limit [s] (smoke runs)"
    )
    p.add_argument(
        "--thermal-gain",
        default="auto",
        help="thermal camera gain of the demonstrations (and so of the evaluation): auto "
        "(per-frame AGC, the paper's) or ambient (ambient-referenced; default out gets -ambient)",
    )
    p.add_argument("--docs", type=Path, default=None, help="also write the Markdown report here")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_reproduce)


def run_reproduce(args: argparse.Namespace) -> int:
    from studio.eval.pipeline import PipelineConfig, run_pipeline

    check_jobs(args)
    cfg = PipelineConfig(
        scenario=args.scenario,
        out_dir=args.out
        or Path("out")
        / "reproduce"
        / (args.scenario + ("" if args.thermal_gain == "auto" else f"-{args.thermal_gain}")),
        preset=args.preset,
        episodes=args.episodes,
        steps=args.steps,
        trials=args.trials,
        mirror_trials=args.mirror_trials,
        variants=tuple(args.variants),
        jobs=args.jobs,
        seed=args.seed,
        eval_seed=args.eval_seed,
        device=args.device,
        time_limit_s=args.time_limit,
        thermal_gain=args.thermal_gain,
        ray=args.ray is not None,
    )
    with cluster(args.ray), progress_bar(args.json) as bar:
        doc = run_pipeline(cfg, stage_progress(bar), command=command_line())
    write_docs(args.docs, cfg.report_dir)
    summary = {
        "out": str(cfg.out_dir),
        "report": str(cfg.report_dir / "results.md"),
        "cells": doc["cells"],
    }
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"report: {summary['report']}")
    return 0

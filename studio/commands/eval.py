"""`safenight eval | eval-sweep | attention | view-reliance | reproduce`: the paper's Table I
protocol in simulation (studio/eval), one cell, the whole sweep with its report, the attention
ablation, how much a policy reads each view, and the end-to-end pipeline (collect -> train the
four variants -> sweep -> report).
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import Any

from studio.cluster.ray_pool import cluster
from studio.commands.ray_option import add_ray_option
from studio.errors import StudioError
from studio.eval.cases import CASES as _CASES
from studio.eval.cases import HELD_OUT_SEED, LIGHTINGS, PAPER_CASES, SCENARIOS

CASES = (*PAPER_CASES, *(c for c in _CASES if c not in PAPER_CASES))  # + the diagnostic
HELD_OUT_HELP = (
    f"default {HELD_OUT_SEED}: held out from the demonstrations' seeds, which count from 0"
)


def register(sub: Any) -> None:
    p = sub.add_parser("eval", help="evaluate one checkpoint in one Table I cell")
    p.add_argument("--checkpoint", required=True, metavar="RUN_DIR", help="run folder, or oracle")
    p.add_argument("--scenario", required=True, choices=SCENARIOS)
    p.add_argument(
        "--case",
        default=None,
        choices=("single_box", "mirror"),
        help="mirror only: 3a single_box or 3b mirror (default mirror)",
    )
    p.add_argument("--lighting", default="normal", choices=LIGHTINGS)
    p.add_argument("--filter", default="on", choices=("on", "off"), help="the CBF-QP filter")
    p.add_argument("--trials", type=int, default=None, help="N (default: the paper's 50 / 20)")
    p.add_argument(
        "--seed",
        type=int,
        default=HELD_OUT_SEED,
        help=f"world seed of the first trial ({HELD_OUT_HELP})",
    )
    p.add_argument("--jobs", type=int, default=1, help="worker processes")
    add_ray_option(p, "the trials")
    p.add_argument(
        "--time-limit", type=float, default=None, help="closed-loop limit [s] (smoke runs)"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_eval)

    p = sub.add_parser("eval-sweep", help="the Table I sweep over a folder of runs, and its report")
    p.add_argument(
        "--runs",
        metavar="RUNS_DIR",
        help="RUNS_DIR/[<scenario>/]<variant>/ (optional with --oracle)",
    )
    p.add_argument("--out", required=True, metavar="REPORT_DIR", help="trials.jsonl + results.*")
    p.add_argument("--trials", type=int, default=None, help="N per cell (default: the paper's)")
    p.add_argument("--mirror-trials", type=int, default=None, help="N per Scenario III cell")
    p.add_argument(
        "--cases",
        nargs="+",
        default=list(PAPER_CASES),
        choices=CASES,
        help="Table I rows (default); hot_cold_seen: hot/cold in the training layouts",
    )
    p.add_argument("--lightings", nargs="+", default=list(LIGHTINGS), choices=LIGHTINGS)
    p.add_argument("--filters", nargs="+", default=["off", "on"], choices=("off", "on"))
    p.add_argument(
        "--seed",
        type=int,
        default=HELD_OUT_SEED,
        help=f"world seed of trial 0 of every cell ({HELD_OUT_HELP})",
    )
    p.add_argument("--jobs", type=int, default=1, help="worker processes")
    add_ray_option(p, "the trials")
    p.add_argument("--oracle", action="store_true", help="add the scripted expert's ceiling row")
    p.add_argument(
        "--time-limit", type=float, default=None, help="closed-loop limit [s] (smoke runs)"
    )
    p.add_argument("--docs", type=Path, default=None, help="also write the Markdown report here")
    p.add_argument(
        "--report-only", action="store_true", help="run nothing: report the finished trials"
    )
    p.add_argument("--note", default="", help="a provenance note printed in the report")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_sweep)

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


def _command_line() -> str:
    """This command as typed, a --note's text shortened (the report prints it on its own)."""
    argv = list(sys.argv[1:])
    for i, a in enumerate(argv[:-1]):
        if a == "--note":
            argv[i + 1] = "..."
    return "safenight " + shlex.join(argv) if argv else "safenight"


def _trials_text(trials: int | None, mirror_trials: int | None) -> str:
    closed = trials or 50
    return f"{closed} (rows 1-2), {mirror_trials or trials or 20} per sub-case (rows 3a-b)"


def _check_jobs(args: argparse.Namespace) -> None:
    if args.jobs < 1:
        raise StudioError(f"--jobs must be at least 1, got {args.jobs}")
    if getattr(args, "time_limit", None) is not None and not args.time_limit > 0:
        raise StudioError(f"--time-limit must be > 0 seconds, got {args.time_limit}")


@contextmanager
def progress_bar(quiet: bool) -> Iterator[Any]:
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeRemainingColumn,
    )

    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[info]}"),
        TimeRemainingColumn(),
        console=Console(stderr=True),
        transient=quiet,
    ) as bar:
        yield bar


def stage_progress(bar: Any) -> Any:
    """A `(stage, done, total, info)` callback drawing one bar per stage as stages start."""
    tasks: dict[str, Any] = {}

    def progress(stage: str, done: int, total: int, info: str) -> None:
        if stage not in tasks:
            tasks[stage] = bar.add_task(stage, total=total, info="")
        bar.update(tasks[stage], completed=done, total=total, info=info)

    return progress


def _tasks_bar(bar: Any, description: str, total: int) -> Any:
    task = bar.add_task(description, total=total, info="")

    def on_record(record: dict[str, Any], done: int, total: int) -> None:
        bar.update(
            task, completed=done, info=f"{record['case']} {record['variant']}: {record['outcome']}"
        )

    return on_record


def run_eval(args: argparse.Namespace) -> int:
    from studio.eval.cells import cell_dict, summarise
    from studio.eval.sweep import ORACLE, RunRef, discover_runs, oracle_run, plan, run_tasks

    _check_jobs(args)
    if args.case is not None and args.scenario != "mirror":
        raise StudioError(
            f"--case applies to --scenario mirror only, got --scenario {args.scenario}"
        )
    case = args.scenario if args.scenario != "mirror" else (args.case or "mirror")
    if args.checkpoint == ORACLE:
        run: RunRef = oracle_run()
    else:
        folder = Path(args.checkpoint)
        refs = [r for r in discover_runs(folder) if Path(r.path) == folder]
        if not refs:
            raise StudioError(f"--checkpoint {args.checkpoint!r} holds no checkpoints/step_*.pt")
        run = replace(refs[0], scenario=None)  # evaluated where the user asks
    tasks = plan(
        [run],
        trials=args.trials,
        cases=[case],
        lightings=[args.lighting],
        filters=[args.filter == "on"],
        seed=args.seed,
        time_limit_s=args.time_limit,
    )
    with cluster(args.ray), progress_bar(args.json) as bar:
        on_record = _tasks_bar(bar, f"eval {case}", len(tasks))
        records = []
        for rec in run_tasks(tasks, jobs=args.jobs, ray=args.ray is not None):
            records.append(rec)
            on_record(rec, len(records), len(tasks))
    (cell,) = summarise(records)
    out = {"checkpoint": args.checkpoint, **cell_dict(cell)}
    if args.json:
        print(json.dumps(out))
    else:
        lo, hi = cell.wilson_95
        print(
            f"{case} {args.lighting} filter {args.filter} {cell.variant}: {cell.successes}/"
            f"{cell.trials} ({100 * cell.success_rate:.0f}%, Wilson 95% {100 * lo:.0f}-"
            f"{100 * hi:.0f}%), wrong target {cell.wrong_target}, violations (physics) "
            f"{cell.violations}, deepest {1e3 * max(cell.penetration_max_m or 0.0, 0.0):.1f} mm, "
            f"violations (filter model) {cell.model_violations}, "
            f"interventions {cell.interventions}"
            + (
                f", reached the prompted / other bottle first {cell.chose_prompted} / "
                f"{cell.chose_other}"
                if cell.chose_prompted is not None
                else ""
            )
        )
    return 0


def _write_docs(path: Path | None, report_dir: Path) -> None:
    if path is None:
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        text = (report_dir / "results.md").read_text()
        path.write_text(
            text + f"\nFiles: `{report_dir}/results.{{csv,json,png}}`, `trials.jsonl`.\n"
        )
    except OSError as exc:
        raise StudioError(f"cannot write --docs {str(path)!r} ({exc.strerror})") from None


def run_sweep(args: argparse.Namespace) -> int:
    from studio.eval.report import FILES, write_report
    from studio.eval.sweep import (
        TRIALS_FILE,
        describe_run,
        discover_runs,
        oracle_run,
        plan,
        read_trials,
    )
    from studio.eval.sweep import run_sweep as sweep

    _check_jobs(args)
    if args.runs is None and not args.oracle:
        raise StudioError(
            "eval-sweep needs --runs RUNS_DIR (or --oracle for the ceiling rows alone)"
        )
    runs = (discover_runs(args.runs) if args.runs else []) + ([oracle_run()] if args.oracle else [])
    tasks = plan(
        runs,
        trials=args.trials,
        mirror_trials=args.mirror_trials,
        cases=args.cases,
        lightings=args.lightings,
        filters=[f == "on" for f in args.filters],
        seed=args.seed,
        time_limit_s=args.time_limit,
    )
    out = Path(args.out)
    done = read_trials(out / TRIALS_FILE)  # once: the file holds every finished trial
    resumed = sum(t.key in done for t in tasks)
    with cluster(None if args.report_only else args.ray), progress_bar(args.json) as bar:
        records = sweep(
            tasks,
            out,
            jobs=args.jobs,
            on_record=_tasks_bar(bar, "sweep", len(tasks)),
            report_only=args.report_only,
            ray=args.ray is not None,
        )
    if not records:
        raise StudioError(f"no finished trials of this sweep in {str(out / TRIALS_FILE)!r}")
    pooled = max(
        Counter(
            (t.spec.case, t.spec.lighting, t.spec.filter_on, t.run.variant, t.spec.seed)
            for t in tasks
        ).values(),
        default=1,
    )
    meta = {
        "command": _command_line(),
        "trials_per_cell": _trials_text(args.trials, args.mirror_trials)
        + (f" per run; a cell pools up to {pooled} runs of its variant" if pooled > 1 else "")
        + (
            f"; reported part-way: {len(tasks) - len(records)} of {len(tasks)} planned trials "
            "not run (see N per cell)"
            if len(records) < len(tasks)
            else ""
        ),
        "seed": args.seed,
        "runs": "; ".join(describe_run(r) for r in runs),
        "note": args.note,
    }
    doc = write_report(records, out, meta)
    _write_docs(args.docs, out)
    summary = {
        "out": str(out),
        "files": [str(out / f) for f in (*FILES, TRIALS_FILE)],
        "runs": len(runs),
        "cells": len(doc["cells"]),
        "trials": len(tasks),
        "resumed": resumed,
        "ran": len(records) - resumed,
        "missing": len(tasks) - len(records),
    }
    if args.json:
        print(json.dumps(summary))
    else:
        print(
            f"{summary['cells']} cells, {len(tasks)} trials ({resumed} resumed) -> "
            f"{out / 'results.md'}"
        )
    return 0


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


def run_reproduce(args: argparse.Namespace) -> int:
    from studio.eval.pipeline import PipelineConfig, run_pipeline

    _check_jobs(args)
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
        doc = run_pipeline(cfg, stage_progress(bar), command=_command_line())
    _write_docs(args.docs, cfg.report_dir)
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

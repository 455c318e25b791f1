"""`safenight eval | eval-sweep`: the paper's Table I protocol in simulation (studio/eval), one
cell, or the whole sweep with its report; here, on this machine's processes, or on a Ray
cluster (`--ray`). The attention ablation and view reliance are `analysis.py`, the end-to-end
pipeline `reproduce.py`.
"""

from __future__ import annotations

import argparse
import itertools
import json
from collections import Counter
from dataclasses import replace
from pathlib import Path
from typing import Any

from studio.cluster.ray_pool import cluster
from studio.commands.common import (
    HELD_OUT_HELP,
    check_jobs,
    command_line,
    progress_bar,
    tasks_bar,
    trials_text,
    write_docs,
)
from studio.commands.ray_option import add_ray_option
from studio.errors import StudioError
from studio.eval.cases import CASES as _CASES
from studio.eval.cases import HELD_OUT_SEED, LIGHTINGS, PAPER_CASES, SCENARIOS

CASES = (*PAPER_CASES, *(c for c in _CASES if c not in PAPER_CASES))  # + the diagnostic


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
        help="RUNS_DIR/[<scenario>/]<variant>/ (optional with --oracle; without either, "
        "--report-only reports every recorded trial of the chosen cells)",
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


def run_eval(args: argparse.Namespace) -> int:
    from studio.eval.cells import cell_dict, summarise
    from studio.eval.sweep import ORACLE, RunRef, discover_runs, oracle_run, plan, run_tasks

    check_jobs(args)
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
        on_record = tasks_bar(bar, f"eval {case}", len(tasks))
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

    check_jobs(args)
    if args.runs is None and not args.oracle:
        if args.report_only:
            return _report_recorded(args)
        raise StudioError(
            "eval-sweep needs --runs RUNS_DIR (or --oracle for the ceiling rows alone, or "
            "--report-only to report the recorded trials)"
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
            on_record=tasks_bar(bar, "sweep", len(tasks)),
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
        "command": command_line(),
        "trials_per_cell": trials_text(args.trials, args.mirror_trials)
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
    write_docs(args.docs, out)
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


def _report_recorded(args: argparse.Namespace) -> int:
    """`--report-only` without runs: the report of every trial recorded in OUT/trials.jsonl in
    the chosen cells, its runs named from the records (the run folders need not exist any
    more: a committed trials file rebuilds its report)."""
    from studio.eval.report import write_report
    from studio.eval.sweep import TRIALS_FILE, RunRef, describe_run, read_trials

    out = Path(args.out)
    cells = (set(args.cases), set(args.lightings), set(args.filters))
    records = [
        r
        for r in read_trials(out / TRIALS_FILE).values()
        if (r["case"], r["lighting"], r["filter"]) in itertools.product(*cells)
    ]
    if not records:
        raise StudioError(
            f"no recorded trials of cases {args.cases}, lightings {args.lightings} and filters "
            f"{args.filters} in {str(out / TRIALS_FILE)!r}"
        )
    refs = {(r["run"], r["variant"], r["checkpoint"]): None for r in records}
    per_cell = Counter((r["case"], r["lighting"], r["filter"], r["variant"]) for r in records)
    meta = {
        "command": command_line(),
        "trials_per_cell": f"{min(per_cell.values())}-{max(per_cell.values())}, as recorded"
        if min(per_cell.values()) != max(per_cell.values())
        else f"{min(per_cell.values())}, as recorded",
        "seed": min(r["seed"] for r in records),
        "runs": "; ".join(describe_run(RunRef(p, v, None, c)) for p, v, c in refs),
        "note": args.note,
    }
    doc = write_report(records, out, meta)
    write_docs(args.docs, out)
    if args.json:
        print(json.dumps({"out": str(out), "cells": len(doc["cells"]), "trials": len(records)}))
    else:
        print(f"{len(doc['cells'])} cells, {len(records)} recorded trials -> {out / 'results.md'}")
    return 0

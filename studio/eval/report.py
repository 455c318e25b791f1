"""The sweep's report: Table I in the paper's layout next to the paper's numbers, as Markdown,
CSV (one row per cell), JSON and a PNG plot with Wilson 95 % intervals.

The cells and their counts are `cells` (a cell pools the trials of every run of its variant;
`per_run`, "Run by run" in the Markdown, gives each run's own counts).

Hot/cold also gets the choice, a separate metric from success: chose_prompted / chose_other =
trials whose gripper reached the prompted / the other bottle first (`protocol.bottle_reached`),
whether or not the grasp then succeeded; the rest reached neither. Among the trials that reached
a bottle, a policy blind to which bottle is hot picks the prompted one half the time:

    choice accuracy = chose_prompted / (chose_prompted + chose_other),   chance = 0.5

reported with its Wilson 95 % interval. Buried likewise gets localisation apart from success:
located = trials whose TCP came within LOCATE_RADIUS_M (horizontally) of the hidden target while
low over the litter, and the median closest approach.
"""

from __future__ import annotations

import csv
import json
import platform
from collections.abc import Iterable, Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from studio.eval.cells import (
    COLUMNS,
    PAPER,
    PAPER_N,
    ROWS,
    VARIANT_TITLES,
    Cell,
    _cell_key,
    cell_dict,
    per_run,
    summarise,
)
from studio.eval.protocol import (
    LOCATE_RADIUS_M,
)
from studio.eval.stats import wilson
from studio.eval.sweep import ORACLE, VARIANTS

FILES = ("results.md", "results.csv", "results.json", "results.png")  # what write_report writes


def _per_run_section(cells: list[Cell], runs: list[tuple[str, Cell]]) -> list[str]:
    pooled = {_cell_key(c) for c in cells if c.runs > 1}
    rows = [(run, c) for run, c in runs if _cell_key(c) in pooled]
    if not rows:
        return []
    lines = [
        "## Run by run",
        "",
        "Cells above pool every run of their variant (here: training seeds); each run's own "
        "counts, with (hot/cold) the bottle its gripper reached first, prompted / other, and the "
        "median offset from the prompted bottle's axis at the first close:",
        "",
        "| case | lighting | filter | variant | run | N | success | reached prompted / other "
        "| offset at first close |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for run, c in rows:
        choice = "" if c.chose_prompted is None else f"{c.chose_prompted} / {c.chose_other}"
        off = c.close_offset_median_m
        offset = "" if off is None else f"{100 * off:.1f} cm"
        lines.append(
            f"| {c.case} | {c.lighting} | {c.filter} | {c.variant} | `{run}` | "
            f"{c.trials} | {c.successes}/{c.trials} | {choice} | {offset} |"
        )
    return [*lines, ""]


def _fmt(case: str, k: int, n: int) -> str:
    return f"{k}/{n}" if case in ("single_box", "mirror") else f"{100 * k / n:.0f}%"


def _layout_table(cells: list[Cell], *, paper: bool) -> list[str]:
    by = {(c.case, c.lighting, c.filter, c.variant): c for c in cells}
    present = {c.variant for c in cells}
    variants = [*VARIANTS, *([ORACLE] if ORACLE in present and not paper else [])]
    head = ["Task & metric"]
    for lighting, f in COLUMNS:
        for v in variants:
            head.append(f"{lighting} / filter {f} / {VARIANT_TITLES.get(v, v)}")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for case, title in ROWS.items():
        if (paper and case not in PAPER) or (not paper and not any(c.case == case for c in cells)):
            continue
        row = [title]
        for lighting, f in COLUMNS:
            for v in variants:
                if paper:
                    i = COLUMNS.index((lighting, f)) * len(VARIANTS) + VARIANTS.index(v)
                    val = PAPER[case][i]
                    row.append(f"{val}/20" if PAPER_N[case] == 20 else f"{val}%")
                    continue
                c = by.get((case, lighting, f, v))
                row.append("–" if c is None else _fmt(case, c.successes, c.trials))
        lines.append("| " + " | ".join(row) + " |")
    return lines


def _detail_table(cells: list[Cell]) -> list[str]:
    head = (
        "| case | lighting | filter | variant | N | success | Wilson 95 % | paper | wrong target "
        "| deceived | wall | violations, physics (trials / ms) | deepest | "
        "model violations (trials) | interventions (trials / ticks) |"
    )
    lines = [head, "|" + "---|" * 15]
    for c in cells:
        lo, hi = c.wilson_95
        paper = "–" if c.paper_success_rate is None else f"{100 * c.paper_success_rate:.0f}%"
        opt = ["–" if x is None else str(x) for x in (c.wrong_target, c.deceived, c.wall)]
        deepest = (
            "–" if c.penetration_max_m is None else f"{1e3 * max(c.penetration_max_m, 0.0):.1f} mm"
        )
        model = "–" if c.model_violations is None else str(c.model_violations)
        physics = "–" if c.violations is None else f"{c.violations} / {c.violation_checks}"
        lines.append(
            f"| {c.case} | {c.lighting} | {c.filter} | {c.variant} | {c.trials} | "
            f"{c.successes} ({100 * c.success_rate:.0f}%) | {100 * lo:.0f}–{100 * hi:.0f}% | "
            f"{paper} | {' | '.join(opt)} | {physics} | "
            f"{deepest} | {model} | {c.interventions} / {c.intervention_ticks} |"
        )
    return lines


def _choice_section(cells: list[Cell]) -> list[str]:
    """Hot/cold: which bottle the gripper went for, a metric of the choice alone."""
    rows = [c for c in cells if c.choice_accuracy is not None]
    if not rows:
        return []
    lines = [
        "## Hot/cold: which bottle the policy went for (the choice, not the grasp)",
        "",
        "The gripper's first bottle reached (within 5 cm of its axis, at most 10 cm above its "
        "top; `studio/eval/protocol.py`), whether or not the grasp then succeeded. Choice "
        "accuracy = prompted / (prompted + other); a policy blind to which bottle is hot scores "
        "50 % on it. The grasp's aim: closed = trials whose gripper was commanded closed; "
        "offset = median horizontal distance of the TCP from the prompted bottle's axis after "
        "the first closing tick (the open fingers clear the bottle by 9 mm a side; – where the "
        "sweep predates the metric).",
        "",
        "| case | lighting | filter | variant | N | reached prompted | reached other | neither "
        "| choice accuracy | Wilson 95 % | closed | offset at first close |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in rows:
        k, n, (lo, hi) = c.choice_accuracy  # type: ignore[misc]
        acc = f"{k}/{n} ({100 * k / n:.0f}%)" if n else "–"
        ci = f"{100 * lo:.0f}–{100 * hi:.0f}%" if n else "–"
        neither = c.trials - n
        closed = "–" if c.closed is None else str(c.closed)
        off = c.close_offset_median_m
        offset = "–" if off is None else f"{100 * off:.1f} cm"
        lines.append(
            f"| {c.case} | {c.lighting} | {c.filter} | {c.variant} | {c.trials} | "
            f"{c.chose_prompted} | "
            f"{c.chose_other} | {neither} | {acc} | {ci} | {closed} | {offset} |"
        )
    return [*lines, ""]


def _located_section(cells: list[Cell]) -> list[str]:
    """Buried: how close the TCP got to the hidden target, a metric of localisation alone."""
    rows = [c for c in cells if c.located is not None]
    if not rows:
        return []
    lines = [
        "## Buried: how close the scoop got to the hidden target (localisation, not the dig)",
        "",
        f"Closest horizontal approach of the TCP to the target while at most 5 cm above the "
        f"litter (`studio/eval/protocol.py`); located = within {100 * LOCATE_RADIUS_M:.0f} cm "
        "(the scripted expert's TCP gets to ~4.3 cm: the blade reaches past it). Targets lie in "
        "a 10.5 x 14 cm area: a policy that always digs at its middle, blind, would locate "
        "~73 % with a median of ~4.8 cm, so this metric separates little; compare rows.",
        "",
        "| lighting | filter | variant | N | located | Wilson 95 % | median closest approach |",
        "|---|---|---|---|---|---|---|",
    ]
    for c in rows:
        k = c.located or 0
        lo, hi = wilson(k, c.trials)
        med = "never low" if c.approach_median_m is None else f"{100 * c.approach_median_m:.1f} cm"
        lines.append(
            f"| {c.lighting} | {c.filter} | {c.variant} | {c.trials} | {k}/{c.trials} "
            f"({100 * k / c.trials:.0f}%) | {100 * lo:.0f}–{100 * hi:.0f}% | {med} |"
        )
    return [*lines, ""]


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    system = f"{platform.system()} {platform.release()}"
    return f"{cpu}, {_cpus()} CPUs available, {system}, Python {platform.python_version()}"


def _cpus() -> int:
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def _attention_section(summary: Mapping[str, Any] | None) -> list[str]:
    """The attention ablation (`safenight attention --out REPORT_DIR/attention`), if run."""
    if not summary:
        return []
    lines = [
        '## Attention ablation (hot/cold, "Pick the hot water bottle")',
        "",
        f"`{summary['checkpoint']}` ({summary['variant']}), {summary['episodes']} episodes, "
        f"layout {summary['layout']}, initial observation; thermal view as is vs zero-masked.",
        "",
        "| input | E (lower: focused) | r (map vs LWIR) | mass on hot bottle | its area (chance) "
        "| paper E / r / mass |",
        "|---|---|---|---|---|---|",
    ]
    for name in ("with_thermal", "without_thermal"):
        m, p = summary[name], summary["paper"][name]
        lines.append(
            f"| {name.replace('_', ' ')} | {m['entropy']:.3f} ± {m['entropy_std']:.3f} | "
            f"{m['pearson_r']:+.3f} ± {m['pearson_r_std']:.3f} | {100 * m['hot_mass']:.1f}% | "
            f"{100 * m['hot_area']:.1f}% | {p['entropy']} / {p['pearson_r']:+} / "
            f"{100 * p['hot_mass']:.1f}% |"
        )
    return [*lines, ""]


def markdown(
    cells: list[Cell], meta: Mapping[str, Any], runs: list[tuple[str, Cell]] | None = None
) -> str:
    """The report page: provenance, this run's table, the paper's, and every cell in detail."""
    lines = [
        "# Results: Table I in simulation",
        "",
        f"Generated by `{meta.get('command', 'safenight eval-sweep')}` on {meta['date']} on "
        f"{meta['machine']}.",
        "",
    ]
    for k in ("trials_per_cell", "seed", "runs", "note"):
        if meta.get(k) not in (None, "", []):
            lines.append(f"- {k.replace('_', ' ')}: {meta[k]}")
    lines += [
        "",
        "Rows 1-2: closed-loop success rate; rows 3a-b: successes / trials of the 1-step open-loop "
        "Scenario III protocol (`studio/eval/protocol.py`). The Wilson 95 % interval of every cell "
        "is in the detail table and the plot (`results.png`): at small N most differences are "
        "within noise.",
        "",
        "## This run",
        "",
        *_layout_table(cells, paper=False),
        "",
        "## The paper's Table I (real robot, N = 50 / 20 per sub-case)",
        "",
        *_layout_table(cells, paper=True),
        "",
        "## Every cell",
        "",
        *_detail_table(cells),
        "",
        *_choice_section(cells),
        *_located_section(cells),
        *_per_run_section(cells, runs or []),
        *_attention_section(meta.get("attention")),
        "## How to read this",
        "",
        "- Simulation, not the paper's bench: MuJoCo Panda, scripted demonstrations, the "
        "project's own small policy (the runs line above gives preset and steps). The paper's "
        "numbers are printed for orientation, not as targets.",
        "- Trial i of every cell uses world seed `seed + i` (same layouts, prompts and policy "
        "noise across variants and filter settings), so cells are paired.",
        "- Hot/cold runs in the evaluation layouts with the heated upright distractor (never in "
        "training); Scenario III's mirror layout is never in training either.",
        "- Scenario III follows the paper's 1-step open-loop rule that a proposal crossing the "
        "wall is a failure with or without the filter, so its success counts cannot differ "
        "between the filter columns; only violations and interventions do.",
        "",
        "violations, physics: trials (and 1 ms physics steps) with any collision geom of the "
        "slave more than 1 mm inside an obstacle geom or beyond the virtual wall, measured by "
        "MuJoCo at every physics step (on the followed 20 cm path in Scenario III), not by the "
        "filter; deepest: the deepest such penetration. model violations: trials with the "
        "filter's own model inside a primitive (zero margin, every 10 ms), the filter's figure. "
        "interventions: trials in which the filter changed the action. wall: Scenario III "
        "proposals that would cross the wall behind the EE (failures with the filter on or off).",
        "",
    ]
    return "\n".join(lines)


def write_report(
    records: Iterable[Mapping[str, Any]], out_dir: str | Path, meta: Mapping[str, Any]
) -> dict[str, Any]:
    """Write results.{md,csv,json,png} into `out_dir`; returns the JSON document."""
    from studio.eval.plot import plot_cells

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    records = list(records)
    cells = summarise(records)
    runs = per_run(records)
    full_meta = {
        "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "machine": machine(),
        **meta,
    }
    attention = out / "attention" / "attention.json"
    if attention.is_file():
        full_meta["attention"] = {
            k: v for k, v in json.loads(attention.read_text()).items() if k != "episodes_detail"
        }
    doc = {
        "meta": full_meta,
        "cells": [cell_dict(c) for c in cells],
        "per_run": [{"run": run, **cell_dict(c)} for run, c in runs],
    }
    (out / "results.json").write_text(json.dumps(doc, indent=1) + "\n")
    with (out / "results.csv").open("w", newline="") as f:
        rows = [cell_dict(c) for c in cells]
        fields = [*rows[0]] if rows else ["case"]
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        for r in rows:
            r["wilson_95"] = f"{r['wilson_95'][0]}-{r['wilson_95'][1]}"
            writer.writerow(r)
    (out / "results.md").write_text(markdown(cells, full_meta, runs))
    plot_cells(cells, out / "results.png")
    return doc

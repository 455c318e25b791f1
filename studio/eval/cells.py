"""The sweep's cells: trial records pooled into (case, lighting, filter, variant) counts, next to
the paper's Table I (`report` renders them).

A cell is (case, lighting, filter, variant). Its counts: successes; wrong_target (hot/cold: the
other bottle lifted; Scenario III: the other real box's template, or the mirror image's —
`deceived` is also counted on its own); violations = trials with any constraint violation;
interventions = trials in which the filter changed the action (with the per-tick / per-check
totals alongside). Buried has one target: its wrong_target is null. A cell pools the trials of
every run of its variant (training seeds, studio/eval/sweep.py); `runs` says how many, and
`per_run` gives each run's own counts.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass
from typing import Any

from studio.eval.protocol import (
    CASES,
    DECEIVED,
    LIGHTINGS,
    LOCATE_RADIUS_M,
    OTHER,
    PROMPTED,
    WALL_HIT,
    WRONG_TARGET,
)
from studio.eval.stats import wilson
from studio.eval.sweep import ORACLE, VARIANTS

ROWS = {
    "hot_cold": "1. Hot/Cold Bottle",
    "hot_cold_seen": "1*. Hot/Cold, training layouts (diagnostic, not in the paper)",
    "buried": "2. Buried Object",
    "single_box": "3a. Single Box Success",
    "mirror": "3b. Mirror Rejection Success",
}
VARIANT_TITLES = {"rgb": "RGB-Only", "rgbd": "RGB-D", "rgbt": "RGB-T", "rgbtd": "Ours (RGB-T-D)"}
COLUMNS = [(lt, f) for lt in LIGHTINGS for f in ("off", "on")]  # the paper's column groups
# The paper's Table I, in COLUMNS x VARIANTS order: % of 50 (rows 1-2), successes of 20 (3a-b).
PAPER: dict[str, list[int]] = {
    "hot_cold": [32, 24, 78, 72, 42, 38, 86, 82, 0, 10, 10, 56, 0, 12, 22, 64],
    "buried": [14, 24, 60, 74, 16, 24, 66, 78, 0, 0, 42, 68, 0, 2, 48, 72],
    "single_box": [13, 8, 10, 9, 19, 17, 20, 17, 0, 0, 4, 12, 9, 9, 17, 18],
    "mirror": [2, 3, 12, 4, 12, 11, 19, 15, 3, 0, 7, 5, 13, 11, 15, 17],
}
PAPER_N = {"hot_cold": 50, "buried": 50, "single_box": 20, "mirror": 20}


def paper_rate(case: str, lighting: str, filter_: str, variant: str) -> float | None:
    """The paper's success rate of a cell (None for the oracle row)."""
    if variant not in VARIANTS or case not in PAPER:
        return None
    i = COLUMNS.index((lighting, filter_)) * len(VARIANTS) + VARIANTS.index(variant)
    v = PAPER[case][i]
    return v / 100 if PAPER_N[case] == 50 else v / PAPER_N[case]


@dataclass(frozen=True)
class Cell:
    case: str
    lighting: str
    filter: str
    variant: str
    trials: int
    successes: int
    success_rate: float
    wilson_95: tuple[float, float]
    wrong_target: int | None
    deceived: int | None
    wall: int | None
    violations: int | None  # trials with the slave > 1 mm inside an obstacle (physics)
    interventions: int
    violation_checks: int | None  # 1 ms physics steps of those
    intervention_ticks: int
    paper_success_rate: float | None
    chose_prompted: int | None = None  # hot/cold: the gripper reached the prompted bottle first
    chose_other: int | None = None  # ... the other bottle first
    located: int | None = None  # buried: closest approach to the target < LOCATE_RADIUS_M
    approach_median_m: float | None = None  # buried: median closest approach (never low: inf)
    closed: int | None = None  # hot/cold: trials whose gripper was commanded closed at all
    close_offset_median_m: float | None = None  # hot/cold: median TCP offset at the first close
    runs: int = 1  # training runs pooled in this cell (e.g. seeds of one variant)
    model_violations: int | None = None  # trials with the filter's model inside (older: None)
    penetration_max_m: float | None = None  # deepest physical penetration of any trial

    @property
    def scenario(self) -> str:
        return CASES[self.case]

    @property
    def choice_accuracy(self) -> tuple[int, int, tuple[float, float]] | None:
        """(chose_prompted, trials that reached a bottle, Wilson 95 %), hot/cold only."""
        if self.chose_prompted is None or self.chose_other is None:
            return None
        n = self.chose_prompted + self.chose_other
        return self.chose_prompted, n, wilson(self.chose_prompted, n)


def summarise(records: Iterable[Mapping[str, Any]]) -> list[Cell]:
    """Cells from trial records, in table order."""
    groups: dict[tuple[str, str, str, str], list[Mapping[str, Any]]] = {}
    for r in records:
        groups.setdefault((r["case"], r["lighting"], r["filter"], r["variant"]), []).append(r)
    keys = sorted(groups, key=lambda k: _table_order(*k))
    cells = []
    for case, lighting, filter_, variant in keys:
        rs = groups[(case, lighting, filter_, variant)]
        n, k = len(rs), sum(bool(r["success"]) for r in rs)
        mirror = CASES[case] == "mirror"
        physics = all("penetration_m" in r for r in rs)
        outcome = [r["outcome"] for r in rs]
        choice = [r.get("chosen") for r in rs]
        hot_cold = CASES[case] == "hot_cold"
        approach = [math.inf if r.get("approach_m") is None else r["approach_m"] for r in rs]
        offsets = [r["close_offset_m"] for r in rs if r.get("close_offset_m") is not None]
        aimed = hot_cold and any("close_offset_m" in r for r in rs)  # older sweeps: no metric
        wrong = None
        if case != "buried":
            wrong = sum(o in (WRONG_TARGET, DECEIVED) for o in outcome)
        cells.append(
            Cell(
                case=case,
                lighting=lighting,
                filter=filter_,
                variant=variant,
                trials=n,
                successes=k,
                success_rate=k / n,
                wilson_95=wilson(k, n),
                wrong_target=wrong,
                deceived=outcome.count(DECEIVED) if mirror else None,
                wall=outcome.count(WALL_HIT) if mirror else None,
                violations=sum(r["violations"] > 0 for r in rs) if physics else None,
                interventions=sum(r["interventions"] > 0 for r in rs),
                violation_checks=sum(int(r["violations"]) for r in rs) if physics else None,
                # records from before the physics check counted the model's violations
                model_violations=sum(
                    r.get("model_violations", 0 if physics else r["violations"]) > 0 for r in rs
                ),
                penetration_max_m=(max(float(r["penetration_m"]) for r in rs) if physics else None),
                intervention_ticks=sum(int(r["interventions"]) for r in rs),
                paper_success_rate=paper_rate(case, lighting, filter_, variant),
                chose_prompted=choice.count(PROMPTED) if hot_cold else None,
                chose_other=choice.count(OTHER) if hot_cold else None,
                located=sum(a < LOCATE_RADIUS_M for a in approach) if case == "buried" else None,
                approach_median_m=_median(approach) if case == "buried" else None,
                closed=len(offsets) if aimed else None,
                close_offset_median_m=_median(offsets) if aimed else None,
                runs=len({r.get("run") for r in rs}),
            )
        )
    return cells


def _table_order(case: str, lighting: str, filter_: str, variant: str) -> tuple[int, int, int]:
    order = [*VARIANTS, ORACLE]
    return (
        list(CASES).index(case),
        COLUMNS.index((lighting, filter_)),
        order.index(variant) if variant in order else 99,
    )


def per_run(records: Iterable[Mapping[str, Any]]) -> list[tuple[str, Cell]]:
    """Each cell run by run, `(run, cell of that run's trials alone)` in table order: what tells
    a training seed that found the task from one that did not."""
    by_run: dict[str, list[Mapping[str, Any]]] = {}
    for r in records:
        by_run.setdefault(str(r.get("run")), []).append(r)
    rows = [(run, cell) for run, rs in by_run.items() for cell in summarise(rs)]
    return sorted(rows, key=lambda rc: (_table_order(*_cell_key(rc[1])), rc[0]))


def _cell_key(c: Cell) -> tuple[str, str, str, str]:
    return c.case, c.lighting, c.filter, c.variant


def _median(xs: list[float]) -> float | None:
    if not xs:
        return None
    m = statistics.median(xs)
    return None if math.isinf(m) else round(m, 4)


def cell_dict(cell: Cell) -> dict[str, Any]:
    d = asdict(cell)
    d["scenario"] = cell.scenario
    acc = cell.choice_accuracy
    d["choice_accuracy"] = None if acc is None or not acc[1] else round(acc[0] / acc[1], 4)
    d["choice_wilson_95"] = None if acc is None else [round(x, 4) for x in acc[2]]
    d["wilson_95"] = [round(x, 4) for x in cell.wilson_95]
    d["success_rate"] = round(cell.success_rate, 4)
    return d

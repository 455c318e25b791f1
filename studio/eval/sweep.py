"""The Table I sweep: cases x lighting x variants x {filter off, on}, N seeded trials per cell,
parallel over processes, resumable from its results file.

Runs are found under RUNS_DIR as `RUNS_DIR/<variant>/` (a policy for every scenario) or
`RUNS_DIR/<scenario>/<variant>/` (trained on that scenario alone; it wins for that scenario):
any folder holding `checkpoints/step_*.pt`, its variant read from `config.json`, so the folder
name is free and several runs of one variant (training seeds) can sit side by side; their trials
pool into one cell. `oracle` can be added as a ceiling row. Trial i of every cell uses world
seed `seed + i`, so cells are paired: every variant and filter setting sees the same layouts,
prompts and policy noise seeds.

Each finished trial is appended as one JSON line to `trials.jsonl` (flushed), keyed by case,
lighting, variant, filter, seed and the checkpoint it ran (run folder + checkpoint file); a
re-run skips keys already there, so a killed sweep resumes and a retrained run is re-evaluated.
"""

from __future__ import annotations

import json
import logging
import multiprocessing
import os
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from studio.errors import StudioError
from studio.eval.protocol import CASES, LIGHTINGS, PAPER_CASES, TrialSpec

log = logging.getLogger(__name__)

VARIANTS = ("rgb", "rgbd", "rgbt", "rgbtd")
ORACLE = "oracle"
TRIALS_FILE = "trials.jsonl"
PAPER_TRIALS = {"hot_cold": 50, "hot_cold_seen": 50, "buried": 50, "single_box": 20, "mirror": 20}


@dataclass(frozen=True)
class RunRef:
    """A checkpoint to evaluate: its folder, variant, scenario (None: all) and newest file."""

    path: str
    variant: str
    scenario: str | None
    checkpoint: str

    @property
    def run_id(self) -> str:
        return f"{self.path}:{self.checkpoint}"


def _variant_of(run_dir: Path) -> str:
    try:
        config = json.loads((run_dir / "config.json").read_text())
        return str(config["model"]["variant"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise StudioError(
            f"run folder {str(run_dir)!r} has no readable config.json with model.variant ({exc})"
        ) from None


def discover_runs(runs_dir: str | Path) -> list[RunRef]:
    """Every run under `runs_dir` (see the module docstring); StudioError if there is none."""
    root = Path(runs_dir)
    if not root.is_dir():
        raise StudioError(f"--runs {str(root)!r} is not a folder of training runs")
    refs = []
    for ckpt_dir in sorted(root.rglob("checkpoints")):
        ckpts = sorted(ckpt_dir.glob("step_*.pt"))
        if not ckpt_dir.is_dir() or not ckpts:
            continue
        run_dir = ckpt_dir.parent
        parent = run_dir.parent.name if run_dir.parent != root else None
        scenario = parent if parent in set(CASES.values()) else None
        refs.append(RunRef(str(run_dir), _variant_of(run_dir), scenario, ckpts[-1].name))
    if not refs:
        raise StudioError(
            f"no training runs under {str(root)!r}: expected RUNS_DIR/<variant>/checkpoints/"
            "step_*.pt or RUNS_DIR/<scenario>/<variant>/checkpoints/step_*.pt"
        )
    return refs


def describe_run(ref: RunRef) -> str:
    """`variant: path (checkpoint, preset P[ with k=v, ...], S steps)` for a report's
    provenance line: the nearest preset by model fields, and the model and training fields the
    run changed from it (not its steps, shown apart, its seed or its logging cadence)."""
    if ref.variant == ORACLE:
        return "oracle: the scripted expert (a ceiling, not a learned result)"
    import dataclasses

    from policy.config import PRESETS, PolicyError, RunConfig

    try:
        config = json.loads((Path(ref.path) / "config.json").read_text())
        # through the config class, so a field saved before it existed reads as its default
        run = RunConfig.from_dict(config)
    except (OSError, ValueError, PolicyError):
        return f"{ref.variant}: {ref.path} ({ref.checkpoint})"
    model, train = dataclasses.asdict(run.model), dataclasses.asdict(run.train)
    ignore = {"variant", "text_encoder", "backbone_path"}
    ignore_train = {"steps", "seed", "log_every", "checkpoint_every", "keep_checkpoints"}

    def changed_from(fields: dict[str, Any], mine: dict[str, Any], skip: set[str]) -> dict:
        return {k: v for k, v in mine.items() if k not in skip and fields.get(k) != v}

    diffs = {
        name: changed_from(dataclasses.asdict(p.model), model, ignore)
        for name, p in PRESETS.items()
    }
    nearest = min(diffs, key=lambda n: len(diffs[n]))
    changed = diffs[nearest] | changed_from(
        dataclasses.asdict(PRESETS[nearest].train), train, ignore_train
    )
    if len(diffs[nearest]) > 3:  # the model is the preset's in name only
        name = "custom model"
    elif not changed:
        name = f"preset {nearest}"
    else:
        name = f"preset {nearest} with " + ", ".join(f"{k}={v}" for k, v in changed.items())
    steps = config.get("train", {}).get("steps", "?")
    return f"{ref.variant}: {ref.path} ({ref.checkpoint}, {name}, {steps} steps)"


@dataclass(frozen=True)
class Task:
    """One trial of one run: what a worker process needs."""

    run: RunRef
    spec: TrialSpec

    @property
    def key(self) -> str:
        s = self.spec
        return "|".join(
            [
                s.case,
                s.lighting,
                self.run.variant,
                "on" if s.filter_on else "off",
                str(s.seed),
                self.run.run_id,
            ]
        )


def plan(
    runs: Iterable[RunRef],
    *,
    trials: int | None = None,
    mirror_trials: int | None = None,
    cases: Iterable[str] = PAPER_CASES,
    lightings: Iterable[str] = LIGHTINGS,
    filters: Iterable[bool] = (False, True),
    seed: int = 0,
    time_limit_s: float | None = None,
) -> list[Task]:
    """The sweep's tasks, cell by cell: `trials` per cell (None: the paper's N per case),
    `mirror_trials` per Scenario III sub-case cell if given (the paper's N differs there too)."""
    cases, lightings, filters = list(cases), list(lightings), list(filters)
    for c in cases:
        if c not in CASES:
            raise StudioError(f"Unknown case {c!r}; available: {list(CASES)}")
    for flag, n in (("--trials", trials), ("--mirror-trials", mirror_trials)):
        if n is not None and n < 1:
            raise StudioError(f"{flag} must be at least 1, got {n}")
    runs = list(runs)
    tasks = []
    for case in cases:
        scenario = CASES[case]
        order = [*VARIANTS, ORACLE]
        for _, refs in sorted(
            runs_for(runs, scenario).items(),
            key=lambda kv: order.index(kv[0]) if kv[0] in order else 99,
        ):
            for ref in refs:
                for lighting in lightings:
                    for filter_on in filters:
                        n = mirror_trials if mirror_trials and scenario == "mirror" else trials
                        for i in range(n or PAPER_TRIALS[case]):
                            spec = TrialSpec(case, lighting, filter_on, seed + i, time_limit_s)
                            tasks.append(Task(ref, spec))
    return tasks


def runs_for(runs: Iterable[RunRef], scenario: str) -> dict[str, list[RunRef]]:
    """The runs evaluated on `scenario`, by variant: those trained on it alone if the variant
    has any, else the general ones. Several runs of one variant (training seeds: e.g.
    `RUNS_DIR/hot_cold/rgbt_s0/`, `.../rgbt_s1/`) are all evaluated, and their trials pool
    into the variant's cells (the report also lists each run's own counts)."""
    specific: dict[str, list[RunRef]] = {}
    general: dict[str, list[RunRef]] = {}
    for ref in runs:
        if ref.scenario == scenario:
            specific.setdefault(ref.variant, []).append(ref)
        elif ref.scenario is None:
            general.setdefault(ref.variant, []).append(ref)
    return {**general, **specific}


def oracle_run() -> RunRef:
    return RunRef(ORACLE, ORACLE, None, ORACLE)


def read_trials(path: str | Path) -> dict[str, dict[str, Any]]:
    """The records of a results file by key (a torn last line from a kill is ignored)."""
    out: dict[str, dict[str, Any]] = {}
    p = Path(path)
    if not p.exists():
        return out
    for n, line in enumerate(p.read_text().splitlines(), 1):
        try:
            record = json.loads(line)
            out[record["key"]] = record
        except (ValueError, KeyError, TypeError):
            log.warning("%s:%d is not a trial record; ignored", p, n)
    return out


# -- workers ------------------------------------------------------------------------------------

_POLICIES: dict[str, Any] = {}


def _policy_for(run: RunRef) -> Any:
    if run.variant == ORACLE:
        from studio.eval.protocol import Oracle

        return Oracle()
    if run.run_id not in _POLICIES:
        from policy.inference import Policy

        _POLICIES[run.run_id] = Policy.load(run.path, variant=run.variant)
    return _POLICIES[run.run_id]


def init_worker(torch_threads: int = 1) -> None:
    """Settings of a process that runs trials: EGL rendering, `torch_threads` threads."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    import torch

    torch.set_num_threads(torch_threads)


def execute(task: Task, policy: Any = None) -> dict[str, Any]:
    """Run one task in this process (with `policy`, else the run's, loaded once per process);
    the record written to the results file."""
    from studio.eval.protocol import run_trial

    result = run_trial(task.spec, policy if policy is not None else _policy_for(task.run))
    return {
        "key": task.key,
        "case": task.spec.case,
        "lighting": task.spec.lighting,
        "filter": "on" if task.spec.filter_on else "off",
        "variant": task.run.variant,
        "seed": task.spec.seed,
        "run": task.run.path,
        "checkpoint": task.run.checkpoint,
        **result.as_dict(),
    }


def run_tasks(
    tasks: list[Task], *, jobs: int = 1, torch_threads: int | None = 1, ray: bool = False
) -> Iterator[dict[str, Any]]:
    """Records of `tasks` as they finish (in this process when `jobs` is 1; as Ray tasks on
    the cluster joined by `studio.cluster.ray_pool.connect` when `ray`, `jobs` then unused).
    Each process runs torch on `torch_threads` threads (None: leave this process's setting):
    one policy act is small, and oversubscribed OpenMP threads on shared cores cost more than
    they give."""
    if ray:
        from studio.cluster.trials import run_tasks as run_on_cluster

        yield from run_on_cluster(tasks)
        return
    if jobs <= 1:
        if torch_threads is not None:
            init_worker(torch_threads)
        for t in tasks:
            yield execute(t)
        return
    ctx = multiprocessing.get_context("spawn")  # no fork after torch / EGL initialised
    with ProcessPoolExecutor(
        jobs, mp_context=ctx, initializer=init_worker, initargs=(torch_threads or 1,)
    ) as pool:
        futures = [pool.submit(execute, t) for t in tasks]
        for future in as_completed(futures):  # written as each finishes: a kill loses little
            yield future.result()


def run_sweep(
    tasks: list[Task],
    out_dir: str | Path,
    *,
    jobs: int = 1,
    on_record: Callable[[dict[str, Any], int, int], None] | None = None,
    report_only: bool = False,
    ray: bool = False,
) -> list[dict[str, Any]]:
    """Run the tasks not yet in OUT/trials.jsonl, appending each record as it finishes; returns
    the records of all `tasks` (resumed and new), in task order. `report_only` runs nothing and
    returns the finished ones (a long sweep reported part-way: cells then have smaller N). `ray`:
    the trials run on the Ray cluster this process joined (`studio.cluster`)."""
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise StudioError(
            f"cannot create the report folder {str(out)!r} ({exc.strerror})"
        ) from None
    path = out / TRIALS_FILE
    done = read_trials(path)
    todo = [t for t in tasks if t.key not in done]
    if report_only:
        return [done[t.key] for t in tasks if t.key in done]
    log.info(
        "sweep: %d tasks, %d already done, %d to run", len(tasks), len(tasks) - len(todo), len(todo)
    )
    finished = len(tasks) - len(todo)
    torn = path.exists() and path.stat().st_size > 0 and not path.read_bytes().endswith(b"\n")
    with path.open("a") as f:
        if torn:  # a kill mid-line: start the next record on its own line
            f.write("\n")
        for record in run_tasks(todo, jobs=jobs, ray=ray):
            f.write(json.dumps(record) + "\n")
            f.flush()
            done[record["key"]] = record
            finished += 1
            if on_record is not None:
                on_record(record, finished, len(tasks))
    return [done[t.key] for t in tasks]


def plan_dict(tasks: list[Task]) -> list[dict[str, Any]]:
    return [{"run": asdict(t.run), "spec": asdict(t.spec)} for t in tasks]

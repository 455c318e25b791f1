"""`safenight reproduce`: scripted demonstrations -> the four variants trained -> the sweep ->
the report, for one scenario, in one resumable folder:

    OUT/data/<scenario>/            the recorder dataset (`safenight collect`'s code path)
    OUT/runs/<scenario>/<variant>/  one training run per variant (`safenight train`'s)
    OUT/report/                     trials.jsonl and results.{md,csv,json,png}

The demonstrations use world seeds `seed`.. (default 0) and the sweep `eval_seed`.. (default
1000, `HELD_OUT_SEED`): a seed fixes a layout and its prompt, so the two ranges must not meet,
and a config in which they would is refused.

Every stage resumes: episodes already recorded are kept (new ones continue the seeds), a run
resumes from its newest checkpoint (a finished one is a no-op), and the sweep skips trials
already in trials.jsonl.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from policy.recipes import scenario_model
from studio.errors import StudioError
from studio.eval.protocol import CASES, HELD_OUT_SEED, LIGHTINGS, PAPER_CASES
from studio.eval.sweep import PAPER_TRIALS, VARIANTS
from studio.sim.thermal import GAINS

log = logging.getLogger(__name__)

# stage, done, total, detail
Progress = Callable[[str, int, int, str], None]


@dataclass(frozen=True)
class PipelineConfig:
    scenario: str
    out_dir: Path
    preset: str = "cpu"
    episodes: int = 24
    steps: int | None = None  # training steps (None: the preset's)
    trials: int | None = None  # per cell (None: the paper's N)
    mirror_trials: int | None = None  # per Scenario III cell (None: as `trials`)
    variants: tuple[str, ...] = VARIANTS
    lightings: tuple[str, ...] = LIGHTINGS
    jobs: int = 1
    seed: int = 0  # of the first demonstration
    eval_seed: int = HELD_OUT_SEED  # world seed of the sweep's first trial in every cell
    device: str = "cpu"
    time_limit_s: float | None = None
    thermal_gain: str = "auto"  # of the collected demonstrations (studio/sim/thermal.py)
    ray: bool = False  # collection and the sweep on the Ray cluster joined (studio/cluster)

    def __post_init__(self) -> None:
        if self.thermal_gain not in GAINS:
            raise StudioError(
                f"Unknown thermal gain {self.thermal_gain!r}; available: {list(GAINS)}"
            )
        if self.scenario not in set(CASES.values()):
            raise StudioError(
                f"Unknown scenario {self.scenario!r}; available: {sorted(set(CASES.values()))}"
            )
        if self.episodes < 1:
            raise StudioError(f"--episodes must be at least 1, got {self.episodes}")
        for v in self.variants:
            if v not in VARIANTS:
                raise StudioError(f"Unknown variant {v!r}; available: {list(VARIANTS)}")
        for flag, value in (("--seed", self.seed), ("--eval-seed", self.eval_seed)):
            if value < 0:
                raise StudioError(f"{flag} must be at least 0, got {value}")
        demo = (self.seed, self.seed + self.episodes - 1)
        world = (self.eval_seed, self.eval_seed + self.max_trials - 1)
        if world[0] <= demo[1] and demo[0] <= world[1]:
            raise StudioError(
                f"--eval-seed {self.eval_seed}: the sweep's world seeds {world[0]}-{world[1]} "
                f"overlap the demonstrations' seeds {demo[0]}-{demo[1]} (a seed fixes the layout "
                f"and prompt); accepted: an --eval-seed whose {self.max_trials} seeds miss "
                f"them, e.g. {demo[1] + 1}"
            )

    @property
    def max_trials(self) -> int:
        """The most trials any cell of the sweep runs (world seeds eval_seed onwards)."""
        per_case = []
        for c in self.cases:
            n = self.mirror_trials if self.mirror_trials and CASES[c] == "mirror" else self.trials
            per_case.append(n or PAPER_TRIALS[c])
        return max(per_case)

    @property
    def data_dir(self) -> Path:
        return self.out_dir / "data" / self.scenario

    @property
    def runs_dir(self) -> Path:
        return self.out_dir / "runs"

    @property
    def report_dir(self) -> Path:
        return self.out_dir / "report"

    @property
    def cases(self) -> list[str]:
        return [c for c in PAPER_CASES if CASES[c] == self.scenario]


def collect(cfg: PipelineConfig, progress: Progress) -> int:
    """Record scripted demonstrations until the dataset holds `cfg.episodes`; returns how many
    were added."""
    from studio.sim.scenarios import scenario_class
    from studio.sim.scene import WorldConfig
    from studio.teleop.episode import record_episodes

    have = len(list(cfg.data_dir.glob("*.mcap"))) if cfg.data_dir.is_dir() else 0
    todo = max(0, cfg.episodes - have)
    progress("collect", have, cfg.episodes, "")
    if not todo:
        return 0
    training = scenario_class(cfg.scenario).training_variants
    seeds = [cfg.seed + i for i in range(have, cfg.episodes)]
    worlds = [
        WorldConfig(
            cfg.scenario,
            seed=seed,
            variant=training[seed % len(training)],
            thermal_gain=cfg.thermal_gain,
        )
        for seed in seeds
    ]
    for i, out in enumerate(record_episodes(worlds, cfg.data_dir, ray=cfg.ray), have + 1):
        progress("collect", i, cfg.episodes, "ok" if out.success else "failed")
    return todo


def train_variants(cfg: PipelineConfig, progress: Progress) -> list[Path]:
    """Train (or resume) one run per variant on the collected dataset."""
    from policy.config import preset
    from policy.data import open_source
    from policy.train import train

    runs: list[Path] = []
    sources: dict[tuple[int, int], Any] = {}
    for v in cfg.variants:
        overrides = {"steps": cfg.steps} if cfg.steps else {}
        model = {"variant": v, **scenario_model(cfg.scenario, cfg.preset, v)}
        config = preset(cfg.preset, model=model, **overrides)
        key = (config.model.horizon, config.model.image_size)
        if key not in sources:  # the four variants share one source: views decoded once
            progress("decode views", 0, 1, f"{config.model.image_size} px")
            sources[key] = open_source(
                str(cfg.data_dir), horizon=key[0], seed=config.train.seed, image_size=key[1]
            )
            progress("decode views", 1, 1, f"{len(sources[key])} samples")
        source = sources[key]
        run_dir = cfg.runs_dir / cfg.scenario / v
        total = config.train.steps

        def on_event(event: dict[str, Any], v: str = v, total: int = total) -> None:
            if event.get("event") in ("start", "step", "done"):
                loss = event.get("loss")
                progress(
                    f"train {v}",
                    int(event["step"]),
                    total,
                    "" if loss is None else f"loss {loss:.3f}",
                )

        train(config, source, run_dir, device=cfg.device, on_event=on_event)
        runs.append(run_dir)
    return runs


def run_pipeline(
    cfg: PipelineConfig, progress: Progress, *, command: str = "safenight reproduce"
) -> dict[str, Any]:
    """All stages; returns the report's JSON document."""
    from studio.eval.report import write_report
    from studio.eval.sweep import discover_runs, plan, run_sweep

    collect(cfg, progress)
    train_variants(cfg, progress)
    runs = [r for r in discover_runs(cfg.runs_dir) if r.scenario == cfg.scenario]
    runs = [r for r in runs if r.variant in cfg.variants]
    tasks = plan(
        runs,
        trials=cfg.trials,
        mirror_trials=cfg.mirror_trials,
        cases=cfg.cases,
        lightings=cfg.lightings,
        seed=cfg.eval_seed,
        time_limit_s=cfg.time_limit_s,
    )
    progress("sweep", 0, len(tasks), "")
    records = run_sweep(
        tasks,
        cfg.report_dir,
        jobs=cfg.jobs,
        on_record=lambda rec, done, total: progress("sweep", done, total, rec["outcome"]),
        ray=cfg.ray,
    )
    return write_report(records, cfg.report_dir, meta_for(cfg, runs, command))


def meta_for(cfg: PipelineConfig, runs: Sequence[Any], command: str) -> dict[str, Any]:
    from studio.eval.sweep import describe_run

    return {
        "command": command,
        "preset": cfg.preset,
        "trials_per_cell": f"{cfg.trials or 'paper'}"
        + (f", {cfg.mirror_trials} per Scenario III cell" if cfg.mirror_trials else ""),
        "seed": cfg.eval_seed,
        "runs": "; ".join(describe_run(r) for r in runs),
        "note": f"{cfg.episodes} scripted demonstrations of {cfg.scenario} (seeds {cfg.seed}-"
        f"{cfg.seed + cfg.episodes - 1}); "
        f"training steps {cfg.steps or 'preset default'}",
    }

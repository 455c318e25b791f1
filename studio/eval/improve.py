"""`safenight improve`: rounds of on-policy corrections (studio/eval/correction.py), retraining
and evaluation, in one resumable folder:

    OUT/data/                 the demonstrations (hard-linked from --data) + every correction
    OUT/runs/round_<r>/       round r's policy: round r-1's fine-tuned on OUT/data
    OUT/report/round_<r>/     its held-out evaluation (trials.jsonl, the sweep's records)
    OUT/rounds.jsonl          one line per finished stage (collect, eval) of each round
    OUT/improve.{json,md}     the per-round report

Round 0 is the starting checkpoint, evaluated as it is. Round r >= 1:
  1. collect: N rollouts of round r-1's policy on world seeds `seed + (r-1) N ...` (training
     layouts, never the held-out ones), each corrected by the scripted expert where it drifts;
  2. train: round r-1's weights fine-tuned for `steps` on the demonstrations and every
     successful correction so far (`policy.train.train(init_from=...)`; the trainer takes the
     dataset's successful episodes), a correction's samples drawn `correction_weight` times as
     often as a demonstration's;
  3. eval: `eval_trials` closed-loop trials on held-out world seeds from `eval_seed`, the same
     seeds every round, with the filter on.
A stage already in rounds.jsonl is skipped on a re-run; a training run resumes from its newest
checkpoint, and an evaluation from its trials file, as `reproduce`'s stages do.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from studio.errors import StudioError
from studio.eval.cases import DRIFT_M, HELD_OUT_SEED, PATIENCE

log = logging.getLogger(__name__)

Progress = Callable[[str, int, int, str], None]
SCENARIOS = ("hot_cold", "buried")  # closed-loop; Scenario III is judged on one open-loop step
ROUNDS_FILE = "rounds.jsonl"


@dataclass(frozen=True)
class ImproveConfig:
    checkpoint: Path  # the starting run folder
    scenario: str
    data: Path  # its demonstrations
    out: Path
    rounds: int = 1
    episodes: int = 8  # correction rollouts per round
    steps: int = 300  # fine-tuning steps per round
    eval_trials: int = 20
    seed: int = 500  # world seed of the first correction rollout
    eval_seed: int = HELD_OUT_SEED
    lighting: str = "normal"
    drift_m: float = DRIFT_M
    patience: float = PATIENCE
    correction_weight: float = 1.0  # corrections' samples drawn this many times as often
    jobs: int = 1
    time_limit_s: float | None = None  # of the evaluation trials (smoke runs)
    device: str = "cpu"

    def __post_init__(self) -> None:
        if self.scenario not in SCENARIOS:
            raise StudioError(
                f"improve: scenario {self.scenario!r} is not corrected in closed loop; accepted: "
                f"{list(SCENARIOS)} (Scenario III is judged on one open-loop step)"
            )
        for flag, value, low in (
            ("--rounds", self.rounds, 1),
            ("--episodes", self.episodes, 1),
            ("--steps", self.steps, 1),
            ("--eval-trials", self.eval_trials, 1),
            ("--seed", self.seed, 0),
        ):
            if value < low:
                raise StudioError(f"{flag} must be at least {low}, got {value}")
        if not self.drift_m > 0:
            raise StudioError(f"--drift must be > 0 m, got {self.drift_m}")
        if not self.correction_weight > 0:
            raise StudioError(f"--correction-weight must be > 0, got {self.correction_weight}")
        last = self.seed + self.rounds * self.episodes - 1
        if self.seed <= self.eval_seed + self.eval_trials - 1 and self.eval_seed <= last:
            first_eval, last_eval = self.eval_seed, self.eval_seed + self.eval_trials - 1
            raise StudioError(
                f"--seed {self.seed}: the correction rollouts' world seeds {self.seed}-{last} "
                f"overlap the evaluation's {first_eval}-{last_eval} (a seed fixes the layout); "
                f"accepted: seeds that miss them, e.g. --seed {last_eval + 1}"
            )
        if not (self.data / "catalog.db").exists() and not list(self.data.glob("*.mcap")):
            raise StudioError(f"--data {str(self.data)!r} holds no recorded episodes")
        if not list((self.checkpoint / "checkpoints").glob("step_*.pt")):
            raise StudioError(
                f"--checkpoint {str(self.checkpoint)!r} holds no checkpoints/step_*.pt "
                "(a run folder of `safenight train`)"
            )

    def run_dir(self, r: int) -> Path:
        return self.checkpoint if r == 0 else self.out / "runs" / f"round_{r}"


def _done(cfg: ImproveConfig) -> dict[tuple[int, str], dict[str, Any]]:
    path = cfg.out / ROUNDS_FILE
    out: dict[tuple[int, str], dict[str, Any]] = {}
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                rec = json.loads(line)
                out[(int(rec["round"]), str(rec["stage"]))] = rec
            except (ValueError, KeyError, TypeError):
                log.warning("%s: a line that is not a stage record; ignored", path)
    return out


def _finish(cfg: ImproveConfig, record: dict[str, Any]) -> None:
    with (cfg.out / ROUNDS_FILE).open("a") as f:
        f.write(json.dumps(record) + "\n")


def _link_demonstrations(cfg: ImproveConfig) -> None:
    """The demonstrations into OUT/data once (hard links; copies across file systems), with
    their label sidecars, so corrections are added beside them and --data is never written."""
    data = cfg.out / "data"
    if data.exists():
        return
    tmp = cfg.out / "data.partial"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    for src in sorted(cfg.data.iterdir()):
        if src.is_file() and src.name.endswith((".mcap", ".labels.json")):
            try:
                os.link(src, tmp / src.name)
            except OSError:
                shutil.copy2(src, tmp / src.name)
    tmp.rename(data)


def _collect(cfg: ImproveConfig, r: int, progress: Progress) -> dict[str, Any]:
    import torch

    from policy.inference import Policy, checkpoint_paths
    from recorder import Recorder, RecorderConfig
    from studio.eval.correction import run_with_takeover
    from studio.sim.scene import WorldConfig

    torch.set_num_threads(1)  # beside physics and rendering, one policy act is small (sweep.py)
    prev = cfg.run_dir(r - 1)
    policy = Policy.load(prev)
    checkpoint = f"{prev}:{checkpoint_paths(prev)[-1].name}"
    gain = policy.config.model.thermal_gain
    outcomes = []
    stage = f"round {r}: corrections"
    progress(stage, 0, cfg.episodes, "")
    with Recorder.create(cfg.out / "data", config=RecorderConfig(on_backlog="block")) as rec:
        for i in range(cfg.episodes):
            seed = cfg.seed + (r - 1) * cfg.episodes + i
            world = WorldConfig(cfg.scenario, seed=seed, lighting=cfg.lighting, thermal_gain=gain)
            policy.reset(seed)
            out = run_with_takeover(
                world,
                policy,
                recorder=rec,
                checkpoint=checkpoint,
                drift_m=cfg.drift_m,
                patience=cfg.patience,
            )
            outcomes.append(out)
            info = f"took over at {out.takeover_s:.1f} s" if out.took_over else "no takeover"
            progress(stage, i + 1, cfg.episodes, info)
    return {
        "round": r,
        "stage": "collect",
        "rollouts": len(outcomes),
        "took_over": sum(o.took_over for o in outcomes),
        "policy_successes": sum(o.policy_success for o in outcomes),
        "corrections_recorded": sum(o.episode_id is not None for o in outcomes),
        "corrections_successful": sum(o.took_over and o.success for o in outcomes),
        "outcomes": [asdict(o) for o in outcomes],
    }


def _train(cfg: ImproveConfig, r: int, progress: Progress) -> Path:
    import dataclasses

    import torch

    from policy.config import RunConfig
    from policy.data import open_source
    from policy.inference import load_checkpoint
    from policy.train import train

    torch.set_num_threads(os.cpu_count() or 1)  # the rollouts before set one
    prev = cfg.run_dir(r - 1)
    base = RunConfig.from_dict(load_checkpoint(prev)["config"])
    tcfg = dataclasses.replace(base.train, steps=cfg.steps, correction_weight=cfg.correction_weight)
    config = dataclasses.replace(base, train=tcfg)
    m = config.model
    source = open_source(
        str(cfg.out / "data"), horizon=m.horizon, seed=config.train.seed, image_size=m.image_size
    )
    stage = f"round {r}: train"

    def on_event(event: dict[str, Any]) -> None:
        if event.get("event") in ("start", "step", "done"):
            loss = event.get("loss")
            progress(stage, int(event["step"]), cfg.steps, "" if loss is None else f"{loss:.3f}")

    run_dir = cfg.run_dir(r)
    train(config, source, run_dir, device=cfg.device, on_event=on_event, init_from=prev)
    return run_dir


def _evaluate(cfg: ImproveConfig, r: int, progress: Progress) -> dict[str, Any]:
    from studio.eval.cells import cell_dict, summarise
    from studio.eval.sweep import discover_runs, plan, run_sweep

    run_dir = cfg.run_dir(r)
    refs = [ref for ref in discover_runs(run_dir) if Path(ref.path) == run_dir]
    tasks = plan(
        [refs[0]],
        trials=cfg.eval_trials,
        cases=[cfg.scenario],
        lightings=[cfg.lighting],
        filters=[True],
        seed=cfg.eval_seed,
        time_limit_s=cfg.time_limit_s,
    )
    stage = f"round {r}: eval"
    progress(stage, 0, len(tasks), "")
    records = run_sweep(
        tasks,
        cfg.out / "report" / f"round_{r}",
        jobs=cfg.jobs,
        on_record=lambda rec, done, total: progress(stage, done, total, rec["outcome"]),
    )
    (cell,) = summarise(records)
    return {"round": r, "stage": "eval", "run": str(run_dir), **cell_dict(cell)}


def run_improve(cfg: ImproveConfig, progress: Progress) -> dict[str, Any]:
    """Every round's stages not yet done; returns the report (also written to OUT)."""
    try:
        cfg.out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise StudioError(f"cannot create --out {str(cfg.out)!r} ({exc.strerror})") from None
    _link_demonstrations(cfg)
    done = _done(cfg)
    for r in range(cfg.rounds + 1):
        if r > 0:
            if (r, "collect") not in done:
                done[(r, "collect")] = rec = _collect(cfg, r, progress)
                _finish(cfg, rec)
            _train(cfg, r, progress)
        if (r, "eval") not in done:
            done[(r, "eval")] = rec = _evaluate(cfg, r, progress)
            _finish(cfg, rec)
    return write_report(cfg, done)


CHOICE_HEADER = {
    "hot_cold": "reached the prompted / other bottle first",
    "buried": "located the target",
}


def _choice(row: dict[str, Any]) -> str:
    """Which object a round's trials went for: the choice beside success (the paper's point)."""
    if row.get("chose_prompted") is not None:
        return f"{row['chose_prompted']} / {row['chose_other']}"
    if row.get("located") is not None:
        return f"{row['located']}/{row['trials']}"
    return "-"


def write_report(cfg: ImproveConfig, done: dict[tuple[int, str], dict[str, Any]]) -> dict:
    rows = []
    for r in range(cfg.rounds + 1):
        ev, col = done[(r, "eval")], done.get((r, "collect"), {})
        rows.append(
            {
                "round": r,
                "run": ev["run"],
                "successes": ev["successes"],
                "trials": ev["trials"],
                "success_rate": ev["success_rate"],
                "wilson_95": ev["wilson_95"],
                "close_offset_median_m": ev.get("close_offset_median_m"),
                "approach_median_m": ev.get("approach_median_m"),
                "chose_prompted": ev.get("chose_prompted"),  # hot/cold: which bottle first
                "chose_other": ev.get("chose_other"),
                "located": ev.get("located"),  # buried: came within reach of the target
                "took_over": col.get("took_over"),
                "rollouts": col.get("rollouts"),
                "corrections_successful": col.get("corrections_successful"),
            }
        )
    doc = {
        "scenario": cfg.scenario,
        "lighting": cfg.lighting,
        "checkpoint": str(cfg.checkpoint),
        "episodes_per_round": cfg.episodes,
        "steps_per_round": cfg.steps,
        "correction_weight": cfg.correction_weight,
        "eval_seed": cfg.eval_seed,
        "drift_m": cfg.drift_m,
        "rounds": rows,
    }
    (cfg.out / "improve.json").write_text(json.dumps(doc, indent=2) + "\n")
    lines = [
        f"# On-policy corrections: {cfg.scenario}, {cfg.lighting} light",
        "",
        f"Start: `{cfg.checkpoint}`. {cfg.episodes} corrected rollouts per round (drift rule "
        f"{100 * cfg.drift_m:.0f} cm from the expert's path, or {cfg.patience}x its plan's "
        f"time), {cfg.steps} fine-tuning steps per round; evaluation: {cfg.eval_trials} "
        f"held-out world seeds from {cfg.eval_seed}, filter on.",
        "",
        "| round | taken over / rollouts | corrections that succeeded | success | Wilson 95 % "
        f"| close offset (median) | {CHOICE_HEADER[cfg.scenario]} |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        lo, hi = row["wilson_95"]
        offset = row["close_offset_median_m"]
        over = "-" if row["rollouts"] is None else f"{row['took_over']} / {row['rollouts']}"
        good = "-" if row["corrections_successful"] is None else row["corrections_successful"]
        lines.append(
            f"| {row['round']} | {over} | {good} | {row['successes']}/{row['trials']} "
            f"({100 * row['success_rate']:.0f} %) | {100 * lo:.0f}-{100 * hi:.0f} % | "
            + ("-" if offset is None else f"{100 * offset:.1f} cm")
            + f" | {_choice(row)} |"
        )
    (cfg.out / "improve.md").write_text("\n".join(lines) + "\n")
    return doc

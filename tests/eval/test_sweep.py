"""The sweep and its report on two tiny checkpoints with N=2: a well-formed table, CSV, JSON and
plot; a resumed sweep skips finished cells; the eval / eval-sweep / attention commands."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import cv2
import pytest
import torch

from policy.config import preset
from policy.data import SyntheticEpisodes
from policy.train import train
from studio.cli import main
from studio.eval.attention import PAPER as ATTENTION_PAPER
from studio.eval.cells import summarise
from studio.eval.sweep import (
    TRIALS_FILE,
    RunRef,
    describe_run,
    discover_runs,
    plan,
    read_trials,
    run_sweep,
)

torch.set_num_threads(1)
SMOKE_S = 0.1  # closed-loop limit: one policy tick, enough to exercise the path


@pytest.fixture(scope="module")
def runs(tiny_runs):
    return tiny_runs


def test_runs_are_discovered_with_their_variants(runs, tmp_path):
    assert sorted(r.variant for r in discover_runs(runs)) == ["rgb", "rgbt"]
    assert all(
        r.scenario is None and r.checkpoint == "step_0000002.pt" for r in discover_runs(runs)
    )
    with pytest.raises(Exception, match="no training runs"):
        discover_runs(tmp_path)


def test_the_report_names_each_run_by_its_preset_and_what_it_changed(runs, tmp_path):
    config = json.loads((runs / "rgbt" / "config.json").read_text())
    assert describe_run(RunRef(str(runs / "rgbt"), "rgbt", None, "step_0000002.pt")) == (
        f"rgbt: {runs / 'rgbt'} (step_0000002.pt, preset tiny, 2 steps)"
    )
    changed = tmp_path / "changed"
    changed.mkdir()
    config["model"]["keypoint_fourier"] = 6
    (changed / "config.json").write_text(json.dumps(config))
    assert "preset tiny with keypoint_fourier=6, 2 steps" in describe_run(
        RunRef(str(changed), "rgbt", None, "step_0000002.pt")
    )
    config["train"] |= {"rgb_crop": 1.0, "seed": 3}  # a training field is named, the seed not
    (changed / "config.json").write_text(json.dumps(config))
    assert "preset tiny with keypoint_fourier=6, rgb_crop=1.0, 2 steps" in describe_run(
        RunRef(str(changed), "rgbt", None, "step_0000002.pt")
    )
    del config["train"]["rgb_crop"]
    # a run saved before a field existed still loads: the field reads as its default
    old = tmp_path / "old"
    old.mkdir()
    del config["model"]["keypoint_fourier"]
    config["model"]["horizon"] = 16
    (old / "config.json").write_text(json.dumps(config))
    assert describe_run(RunRef(str(old), "rgbt", None, "s.pt")).endswith(
        "(s.pt, preset tiny with horizon=16, 2 steps)"
    )
    # a cpu run trained before the preset dropped the RGB crop: it cropped, and says so
    old_cpu = preset("cpu").to_dict()
    del old_cpu["train"]["rgb_crop"]
    (old / "config.json").write_text(json.dumps(old_cpu))
    assert describe_run(RunRef(str(old), "rgbt", None, "s.pt")).endswith(
        "(s.pt, preset cpu with rgb_crop=0.7, 1500 steps)"
    )


def test_the_plan_pairs_cells_by_seed_and_takes_scenario_iii_n_apart(runs):
    refs = discover_runs(runs)
    tasks = plan(refs, trials=2, mirror_trials=3, lightings=["dim"], filters=[True], seed=7)
    count: dict[str, int] = {}
    for t in tasks:
        count[t.spec.case] = count.get(t.spec.case, 0) + 1
    assert count == {"hot_cold": 4, "buried": 4, "single_box": 6, "mirror": 6}
    seeds = {(t.spec.case, t.run.variant): [] for t in tasks}
    for t in tasks:
        seeds[(t.spec.case, t.run.variant)].append(t.spec.seed)
    assert seeds[("mirror", "rgb")] == seeds[("mirror", "rgbt")] == [7, 8, 9]
    assert len(plan(refs, cases=["mirror"], lightings=["normal"], filters=[False])) == 2 * 20
    with pytest.raises(Exception, match="--mirror-trials must be at least 1"):
        plan(refs, mirror_trials=0)


def test_every_training_seed_of_a_variant_is_evaluated_and_scenario_runs_win(runs, tmp_path):
    import shutil

    for name in ("rgbt_s0", "rgbt_s1"):  # two seeds of one variant, trained on hot/cold alone
        shutil.copytree(runs / "rgbt", tmp_path / "hot_cold" / name)
    shutil.copytree(runs / "rgb", tmp_path / "rgb")  # a general run
    refs = discover_runs(tmp_path)
    tasks = plan(refs, trials=2, cases=["hot_cold", "buried"], lightings=["dim"], filters=[True])
    by_case: dict[str, list[str]] = {}
    for t in tasks:
        by_case.setdefault(t.spec.case, []).append(t.run.path.split("/")[-1])
    assert by_case["hot_cold"] == ["rgb"] * 2 + ["rgbt_s0"] * 2 + ["rgbt_s1"] * 2
    assert by_case["buried"] == ["rgb"] * 2  # the hot/cold runs are not general
    assert len({t.key for t in tasks}) == len(tasks)  # the two seeds' trials do not collide
    # a variant with a scenario run uses it alone, not also the general run
    shutil.copytree(runs / "rgb", tmp_path / "hot_cold" / "rgb_s0")
    tasks = plan(discover_runs(tmp_path), trials=1, cases=["hot_cold"], lightings=["dim"])
    assert sorted({t.run.path.split("/")[-1] for t in tasks}) == ["rgb_s0", "rgbt_s0", "rgbt_s1"]


def test_a_sweep_over_two_seeds_of_a_variant_says_its_cells_pool_them(runs, tmp_path, capsys):
    import shutil

    for name in ("rgbt_s0", "rgbt_s1"):
        shutil.copytree(runs / "rgbt", tmp_path / "runs" / "hot_cold" / name)
    argv = ["eval-sweep", "--runs", str(tmp_path / "runs"), "--out", str(tmp_path / "report")]
    argv += ["--cases", "hot_cold", "--lightings", "normal", "--filters", "on", "--trials", "1"]
    assert main([*argv, "--time-limit", str(SMOKE_S), "--json"]) == 0
    assert json.loads(capsys.readouterr().out.splitlines()[-1])["trials"] == 2
    md = (tmp_path / "report" / "results.md").read_text()
    assert "per run; a cell pools up to 2 runs of its variant" in md
    assert "## Run by run" in md and md.count("| hot_cold | normal | on | rgbt | `") == 2


def test_the_report_pools_the_runs_of_a_variant_and_lists_each(tmp_path):
    from studio.eval.report import write_report

    base = {"case": "hot_cold", "lighting": "normal", "filter": "off", "variant": "rgbt"}
    base |= {"outcome": "timeout", "violations": 0, "interventions": 0}
    found = [{**base, "run": "r/s0", "success": s, "chosen": "prompted"} for s in (1, 1, 0)]
    lost = [{**base, "run": "r/s1", "success": 0, "chosen": c} for c in ("other", None, "prompted")]
    doc = write_report([*found, *lost], tmp_path, {"command": "t"})
    (cell,) = doc["cells"]
    assert (cell["trials"], cell["successes"], cell["runs"]) == (6, 2, 2)
    assert (cell["chose_prompted"], cell["chose_other"]) == (4, 1)
    assert [(r["run"], r["successes"], r["trials"]) for r in doc["per_run"]] == [
        ("r/s0", 2, 3),
        ("r/s1", 0, 3),
    ]
    md = (tmp_path / "results.md").read_text()
    assert "| hot_cold | normal | off | rgbt | `r/s1` | 3 | 0/3 | 1 / 1 |" in md
    # one run per cell: no run-by-run section
    write_report(found, tmp_path, {"command": "t"})
    assert "Run by run" not in (tmp_path / "results.md").read_text()


def test_a_sweep_of_two_checkpoints_writes_a_well_formed_report_and_resumes(runs, tmp_path, capsys):
    argv = ["eval-sweep", "--runs", str(runs), "--out", str(tmp_path), "--trials", "2"]
    argv += ["--time-limit", str(SMOKE_S), "--json", "--docs", str(tmp_path / "docs.md")]
    assert main(argv) == 0
    first = json.loads(capsys.readouterr().out)
    # 4 cases x 2 lightings x 2 filters x 2 variants = 32 cells, 2 trials each
    assert (first["cells"], first["trials"], first["resumed"]) == (32, 64, 0)
    doc = json.loads((tmp_path / "results.json").read_text())
    assert len(doc["cells"]) == 32 and doc["meta"]["machine"] and doc["meta"]["date"]
    for cell in doc["cells"]:
        assert cell["trials"] == 2 and 0 <= cell["successes"] <= 2
        lo, hi = cell["wilson_95"]
        assert 0 <= lo <= cell["success_rate"] <= hi <= 1
        assert cell["paper_success_rate"] is not None
        assert (cell["wrong_target"] is None) == (cell["case"] == "buried")
        if cell["filter"] == "on":
            assert cell["violations"] == 0
        else:
            assert cell["interventions"] == 0
    rows = list(csv.DictReader((tmp_path / "results.csv").open()))
    assert len(rows) == 32 and {"case", "variant", "wilson_95", "violations"} <= set(rows[0])
    md = (tmp_path / "results.md").read_text()
    assert "| 1. Hot/Cold Bottle |" in md and "| 3b. Mirror Rejection Success |" in md
    assert "86%" in md and "19/20" in md  # the paper's numbers next to this run's
    assert (tmp_path / "docs.md").read_text().startswith(md[:200])
    png = cv2.imread(str(tmp_path / "results.png"))
    assert png is not None and png.shape[0] > 400 and png.std() > 0
    lines = (tmp_path / TRIALS_FILE).read_text().splitlines()
    assert len(lines) == 64

    assert main(argv) == 0  # resumed: every trial is already there
    again = json.loads(capsys.readouterr().out)
    assert (again["resumed"], again["ran"]) == (64, 0)
    assert len((tmp_path / TRIALS_FILE).read_text().splitlines()) == 64

    more = [*argv[:6], "3", *argv[7:], "--report-only"]  # N=3 planned, nothing run
    assert main(more) == 0
    part = json.loads(capsys.readouterr().out)
    assert (part["ran"], part["missing"], part["cells"]) == (0, 32, 32)
    assert "reported part-way: 32 of 96" in (tmp_path / "results.md").read_text()
    assert len((tmp_path / TRIALS_FILE).read_text().splitlines()) == 64


def test_recorded_trials_alone_rebuild_their_report(tmp_path, capsys):
    """A committed trials file (docs/results/) reports again with none of its run folders."""
    src = Path(__file__).resolve().parents[2] / "docs/results/buried_2026-12-22.trials.jsonl"
    (tmp_path / TRIALS_FILE).write_text(src.read_text())
    chosen = [r for r in read_trials(tmp_path / TRIALS_FILE).values() if r["filter"] == "on"]
    argv = ["eval-sweep", "--out", str(tmp_path), "--cases", "buried", "--filters", "on"]
    assert main([*argv, "--report-only", "--json"]) == 0
    reported = json.loads(capsys.readouterr().out)["trials"]
    assert reported == len(chosen) == 200  # 5 variants (the oracle too) x 2 lightings x 20
    cells = json.loads((tmp_path / "results.json").read_text())["cells"]
    assert len(cells) == 10 and {c["filter"] for c in cells} == {"on"}
    for cell in cells:
        mine = [
            r
            for r in chosen
            if (r["lighting"], r["variant"]) == (cell["lighting"], cell["variant"])
        ]
        assert cell["trials"] == len(mine) == 20
        assert cell["successes"] == sum(r["success"] for r in mine)
        assert cell["violations"] == sum(r["violations"] > 0 for r in mine)
    rgbt = next(r for r in chosen if r["variant"] == "rgbt")
    named = f"{rgbt['run']} ({rgbt['checkpoint']}"  # the run as the records name it
    assert named in (tmp_path / "results.md").read_text()

    assert main(["eval-sweep", "--out", str(tmp_path), "--cases", "hot_cold", "--report-only"]) == 2
    assert "no recorded trials of cases ['hot_cold']" in capsys.readouterr().err
    assert main(argv) == 2  # without runs, only a report of what was recorded
    assert "--report-only to report the recorded trials" in capsys.readouterr().err


def test_a_killed_sweep_resumes_where_it_stopped_and_workers_run_in_parallel(runs, tmp_path):
    tasks = plan(discover_runs(runs), trials=2, cases=["mirror"], lightings=["normal"], seed=5)
    assert len(tasks) == 8 and len({t.key for t in tasks}) == 8
    run_sweep(tasks[:3], tmp_path)
    with (tmp_path / TRIALS_FILE).open("a") as f:
        f.write('{"key": "torn')  # a kill mid-write
    seen = []
    records = run_sweep(tasks, tmp_path, jobs=2, on_record=lambda r, d, n: seen.append(r["key"]))
    assert sorted(seen) == sorted(t.key for t in tasks[3:])
    assert [r["key"] for r in records] == [t.key for t in tasks]
    assert len(read_trials(tmp_path / TRIALS_FILE)) == 8
    assert {c.trials for c in summarise(records)} == {2}


def test_eval_prints_one_cell_as_json(runs, capsys):
    argv = ["eval", "--checkpoint", str(runs / "rgbt"), "--scenario", "mirror", "--trials", "2"]
    assert main([*argv, "--lighting", "dim", "--filter", "off", "--json"]) == 0
    cell = json.loads(capsys.readouterr().out)
    keys = {"scenario", "lighting", "filter", "variant", "trials", "successes", "success_rate"}
    keys |= {"wilson_95", "wrong_target", "violations", "interventions"}
    assert keys <= set(cell)
    assert (cell["scenario"], cell["lighting"], cell["filter"]) == ("mirror", "dim", "off")
    assert (cell["variant"], cell["trials"]) == ("rgbt", 2)


def test_eval_rejects_bad_input_with_one_line_and_exit_2(runs, tmp_path, capsys):
    base = ["eval", "--scenario", "hot_cold"]
    assert main([*base, "--checkpoint", str(tmp_path), "--trials", "1"]) == 2
    assert "no training runs" in capsys.readouterr().err
    assert main([*base, "--checkpoint", str(runs / "rgb"), "--trials", "0"]) == 2
    assert "--trials must be at least 1, got 0" in capsys.readouterr().err
    assert main([*base, "--checkpoint", "oracle", "--case", "mirror"]) == 2
    assert "--case applies to --scenario mirror only" in capsys.readouterr().err


def test_attention_reports_entropy_correlation_and_mass_with_and_without_thermal(
    runs, tmp_path, capsys
):
    argv = ["attention", "--checkpoint", str(runs / "rgbt"), "--out", str(tmp_path)]
    assert main([*argv, "--episodes", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for name in ("with_thermal", "without_thermal"):
        m = out[name]
        assert 0 < m["entropy"] <= 1 and -1 <= m["pearson_r"] <= 1
        assert 0 <= m["hot_mass"] <= 1 and 0 < m["hot_area"] < 1
        assert sum(m["view_share"].values()) == pytest.approx(1.0, abs=1e-3)
    assert out["paper"]["with_thermal"]["entropy"] == 0.052
    overlay = cv2.imread(str(tmp_path / "overlay_000.png"))
    assert overlay is not None and overlay.shape == (224, 3 * 224, 3)
    assert main(["attention", "--checkpoint", str(runs / "rgb"), "--out", str(tmp_path)]) == 2
    assert "needs a thermal-equipped policy" in capsys.readouterr().err


def test_reproduce_runs_collect_train_sweep_and_report_end_to_end(tmp_path, capsys):
    argv = ["reproduce", "--scenario", "mirror", "--preset", "tiny", "--out", str(tmp_path)]
    argv += ["--episodes", "1", "--steps", "2", "--trials", "1", "--variants", "rgbt", "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert {c["case"] for c in out["cells"]} == {"single_box", "mirror"}
    assert len(out["cells"]) == 2 * 2 * 2 and all(c["variant"] == "rgbt" for c in out["cells"])
    assert len(list((tmp_path / "data" / "mirror").glob("*.mcap"))) == 1
    assert (tmp_path / "runs" / "mirror" / "rgbt" / "checkpoints" / "step_0000002.pt").is_file()
    assert (tmp_path / "report" / "results.md").is_file()
    assert main(argv) == 0  # everything resumes: nothing is recorded, trained or run again
    assert len(list((tmp_path / "data" / "mirror").glob("*.mcap"))) == 1
    assert len((tmp_path / "report" / TRIALS_FILE).read_text().splitlines()) == 8
    trials = read_trials(tmp_path / "report" / TRIALS_FILE)
    assert {r["seed"] for r in trials.values()} == {1000}  # held out from demonstration seed 0


def test_reproduce_refuses_evaluation_seeds_that_are_demonstration_seeds(tmp_path, capsys):
    from studio.commands import eval as eval_cmd
    from studio.eval import protocol
    from studio.eval.pipeline import PipelineConfig

    assert eval_cmd.HELD_OUT_SEED == protocol.HELD_OUT_SEED == 1000
    assert PipelineConfig("hot_cold", tmp_path, episodes=192).max_trials == 50
    assert PipelineConfig("mirror", tmp_path, trials=7, mirror_trials=3).max_trials == 3
    out = tmp_path / "r"
    argv = ["reproduce", "--scenario", "hot_cold", "--preset", "tiny", "--out", str(out)]
    argv += ["--episodes", "60", "--trials", "5"]
    assert main([*argv, "--eval-seed", "40"]) == 2
    err = capsys.readouterr().err
    assert (
        "--eval-seed 40: the sweep's world seeds 40-44 overlap the demonstrations' seeds 0-59"
        in err
    )
    assert "e.g. 60" in err and len(err.strip().splitlines()) == 1
    assert main([*argv, "--eval-seed", "-1"]) == 2
    assert "--eval-seed must be at least 0, got -1" in capsys.readouterr().err
    assert not out.exists()  # refused before anything is recorded
    PipelineConfig("hot_cold", tmp_path, episodes=60, trials=5, eval_seed=60)  # adjacent: fine
    PipelineConfig("hot_cold", tmp_path, seed=100, episodes=60, trials=5, eval_seed=95)


def test_reproduce_with_the_ambient_gain_records_it_and_its_runs_keep_it(tmp_path, capsys):
    from policy.inference import Policy
    from recorder.reader import EpisodeReader

    argv = ["reproduce", "--scenario", "mirror", "--preset", "tiny", "--out", str(tmp_path)]
    argv += ["--episodes", "1", "--steps", "2", "--trials", "1", "--variants", "rgbt", "--json"]
    assert main([*argv, "--thermal-gain", "ambient"]) == 0
    capsys.readouterr()
    (episode,) = (tmp_path / "data" / "mirror").glob("*.mcap")
    with EpisodeReader.open(episode) as ep:
        assert ep.meta is not None and ep.meta.thermal_gain == "ambient"
    assert Policy.load(tmp_path / "runs" / "mirror" / "rgbt").thermal_gain == "ambient"
    bad = tmp_path / "bad"
    assert main([*argv[:6], str(bad), "--thermal-gain", "agc"]) == 2  # before anything is made
    assert "Unknown thermal gain 'agc'; available: ['auto', 'ambient']" in capsys.readouterr().err
    assert not bad.exists()


def test_reproduce_trains_every_scenario_with_keypoint_fourier_features_on_the_cpu_preset():
    from policy.config import preset
    from policy.recipes import scenario_model

    assert scenario_model("buried", "cpu") == scenario_model("mirror", "cpu")
    assert scenario_model("mirror", "cpu") == {"keypoint_fourier": 6}
    hot_cold = {"keypoint_fourier": 6, "keypoint_cross_view": True}
    assert scenario_model("hot_cold", "cpu", "rgbt") == hot_cold
    assert scenario_model("hot_cold", "cpu", "rgb") == {"keypoint_fourier": 6}  # one view
    model = preset("cpu", model={"variant": "rgbd", **scenario_model("hot_cold", "cpu", "rgbd")})
    assert model.model.keypoint_cross_view and model.model.keypoint_fourier == 6
    assert scenario_model("buried", "tiny") == {}  # no keypoints backbone: nothing to change
    model = preset("cpu", model={"variant": "rgbt", **scenario_model("buried", "cpu")}).model
    assert model.keypoint_fourier == 6 and model.backbone == "keypoints"


def test_the_report_includes_the_attention_ablation_when_it_was_run(tmp_path):
    from studio.eval.report import write_report

    record = {"case": "mirror", "lighting": "dim", "filter": "off", "variant": "rgbt"}
    record |= {"success": False, "outcome": "wall", "violations": 4, "interventions": 0}
    record |= {"penetration_m": 0.0021, "model_violations": 0}
    m = {"entropy": 0.5, "entropy_std": 0.1, "pearson_r": 0.2, "pearson_r_std": 0.05}
    m |= {"hot_mass": 0.3, "hot_area": 0.05}
    summary = {"checkpoint": "runs/rgbt", "variant": "rgbt", "episodes": 3, "layout": "opaque"}
    summary |= {"with_thermal": m, "without_thermal": m, "paper": ATTENTION_PAPER}
    (tmp_path / "attention").mkdir()
    (tmp_path / "attention" / "attention.json").write_text(json.dumps(summary))
    doc = write_report([record], tmp_path, {"command": "test"})
    (cell,) = doc["cells"]
    assert (cell["wall"], cell["violations"], cell["violation_checks"]) == (1, 1, 4)
    assert cell["model_violations"] == 0 and cell["penetration_max_m"] == 0.0021
    md = (tmp_path / "results.md").read_text()
    assert "| 1 / 4 | 2.1 mm | 0 |" in md
    assert "## Attention ablation" in md and "| with thermal | 0.500 ± 0.100 | +0.200" in md


def test_the_oracle_ceiling_rows_run_without_learned_runs(tmp_path, capsys):
    argv = ["eval-sweep", "--out", str(tmp_path), "--cases", "mirror", "--lightings", "normal"]
    assert main([*argv, "--filters", "on", "--trials", "1", "--oracle", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["cells"] == 1
    (cell,) = json.loads((tmp_path / "results.json").read_text())["cells"]
    assert (cell["variant"], cell["successes"], cell["paper_success_rate"]) == ("oracle", 1, None)
    assert main(argv) == 2
    assert "needs --runs RUNS_DIR (or --oracle" in capsys.readouterr().err


def test_the_report_counts_which_hot_cold_bottle_was_chosen(tmp_path):
    from studio.eval.report import write_report

    base = {"case": "hot_cold", "lighting": "normal", "filter": "on", "variant": "rgbt"}
    base |= {"success": False, "outcome": "timeout", "violations": 0, "interventions": 0}
    chosen = ["prompted", "prompted", "prompted", "other", None]
    doc = write_report([{**base, "chosen": c} for c in chosen], tmp_path, {"command": "test"})
    (cell,) = doc["cells"]
    assert (cell["chose_prompted"], cell["chose_other"], cell["choice_accuracy"]) == (3, 1, 0.75)
    lo, hi = cell["choice_wilson_95"]
    assert 0.0 < lo < 0.75 < hi <= 1.0
    md = (tmp_path / "results.md").read_text()
    assert "| hot_cold | normal | on | rgbt | 5 | 3 | 1 | 1 | 3/4 (75%) |" in md
    # records of an older sweep (no `chosen`) count as neither bottle reached
    doc = write_report([base], tmp_path, {"command": "test"})
    assert doc["cells"][0]["chose_prompted"] == 0 and doc["cells"][0]["choice_accuracy"] is None


def test_the_report_gives_the_grasp_aim_of_hot_cold_trials(tmp_path):
    from studio.eval.report import write_report

    base = {"case": "hot_cold_seen", "lighting": "normal", "filter": "on", "variant": "rgb"}
    base |= {"success": False, "outcome": "timeout", "violations": 0, "interventions": 0}
    offsets = [0.004, 0.03, 0.01, None]  # None: never commanded closed
    doc = write_report([{**base, "close_offset_m": o} for o in offsets], tmp_path, {"command": "t"})
    (cell,) = doc["cells"]
    assert (cell["closed"], cell["close_offset_median_m"]) == (3, 0.01)
    assert "| 0 | 0 | 4 | – | – | 3 | 1.0 cm |" in (tmp_path / "results.md").read_text()
    # records of an older sweep carry no offset: the aim is unknown, not "never closed"
    (cell,) = write_report([base], tmp_path, {"command": "t"})["cells"]
    assert (cell["closed"], cell["close_offset_median_m"]) == (None, None)


def test_the_report_counts_buried_trials_that_located_the_target(tmp_path):
    from studio.eval.report import write_report

    base = {"case": "buried", "lighting": "dim", "filter": "off", "variant": "rgb"}
    base |= {"success": False, "outcome": "timeout", "violations": 0, "interventions": 0}
    approach = [0.02, 0.05, 0.09, None]
    doc = write_report([{**base, "approach_m": a} for a in approach], tmp_path, {"command": "t"})
    (cell,) = doc["cells"]
    assert (cell["located"], cell["approach_median_m"]) == (2, 0.07)
    assert "| dim | off | rgb | 4 | 2/4 (50%) |" in (tmp_path / "results.md").read_text()


@pytest.mark.parametrize(
    "steered", [{}, {"prompt_keypoints": True, "keypoint_cross_view": True}], ids=["plain", "cross"]
)
def test_attention_map_of_a_keypoint_encoder_lies_on_its_feature_grid(tmp_path, steered):
    from policy.inference import Policy
    from studio.eval.attention import attention_map

    model = {"variant": "rgbt", "text_encoder": "hash", "backbone": "keypoints", **steered}
    cfg = preset("tiny", model=model, steps=2)
    train(cfg, SyntheticEpisodes(2, horizon=cfg.model.horizon), tmp_path / "kp", device="cpu")
    policy = Policy.load(tmp_path / "kp")
    sample = SyntheticEpisodes(1, horizon=cfg.model.horizon)[0]
    obs = {**sample.views, "prompt": sample.prompt, "state": sample.state}
    p, share = attention_map(policy, obs, seed=0)
    g = cfg.model.image_size // 4  # the spatial softmax's grid, not sqrt(16 keypoints) = 4
    assert p.shape == (g, g) and p.min() >= 0 and p.sum() == pytest.approx(1.0)
    assert sum(share.values()) == pytest.approx(1.0, abs=1e-3)


def test_a_record_from_before_the_physics_check_counts_as_the_models_violation(tmp_path):
    from studio.eval.report import write_report

    record = {"case": "mirror", "lighting": "dim", "filter": "off", "variant": "rgbt"}
    record |= {"success": False, "outcome": "wall", "violations": 4, "interventions": 0}
    (cell,) = write_report([record], tmp_path, {"command": "test"})["cells"]
    assert cell["violations"] is None and cell["model_violations"] == 1
    assert "| – | – | 1 |" in (tmp_path / "results.md").read_text()

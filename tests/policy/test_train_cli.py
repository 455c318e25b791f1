"""`safenight train` and `safenight bench policy` end to end on tiny inputs."""

from __future__ import annotations

import json
import re

import pytest
import torch

from studio.cli import main

torch.set_num_threads(1)


def test_train_command_prints_json_lines_and_resumes(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["train", "synthetic:2", "--preset", "tiny", "--variant", "rgbt", "--steps", "3"]
    assert main([*argv, "--out", str(out), "--device", "cpu"]) == 0
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert lines[0]["event"] == "start" and lines[0]["variant"] == "rgbt"
    assert lines[-1] == {"event": "done", "step": 3}
    assert (out / "checkpoints" / "step_0000003.pt").is_file()
    assert main([*argv, "--out", str(out), "--device", "cpu"]) == 0  # already finished: no-op
    again = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert again[0]["step"] == 3 and again[-1] == {"event": "done", "step": 3}


def test_model_flags_reach_the_run_config_and_unset_ones_keep_the_preset(tmp_path, capsys):
    out = tmp_path / "kp"
    argv = ["train", "synthetic:2", "--preset", "tiny", "--steps", "1", "--out", str(out)]
    flags = ["--backbone", "keypoints", "--prompt-keypoints", "--keypoint-temperature", "0.2"]
    flags += ["--keypoint-fourier", "3", "--keypoint-cross-view"]
    train_flags = ["--lr", "5e-4", "--rgb-crop", "1.0", "--device", "cpu"]
    train_flags += ["--no-rgb-photometric"]
    assert main([*argv, *flags, *train_flags]) == 0
    capsys.readouterr()
    config = json.loads((out / "config.json").read_text())
    assert config["train"]["lr"] == 5e-4 and config["train"]["rgb_crop"] == 1.0
    assert config["train"]["rgb_photometric"] is False
    model = config["model"]
    assert model["backbone"] == "keypoints" and model["prompt_keypoints"] is True
    assert model["keypoint_temperature"] == 0.2 and "prompt_film" not in model
    assert model["keypoint_fourier"] == 3 and model["keypoint_cross_view"] is True
    assert model["prompt_center"] is False  # not given: the tiny preset's value


def test_train_command_rejects_bad_input_with_exit_2(tmp_path, capsys):
    base = ["train", "synthetic:2", "--out", str(tmp_path / "r")]
    assert main([*base, "--steps", "0", "--preset", "tiny"]) == 2
    assert "steps must be > 0, got 0" in capsys.readouterr().err
    assert main([*base, "--lr", "-1", "--preset", "tiny"]) == 2
    assert "lr must be > 0, got -1.0" in capsys.readouterr().err
    assert main([*base, "--rgb-crop", "1.5", "--preset", "tiny"]) == 2
    assert "rgb_crop must be in (0, 1], got 1.5" in capsys.readouterr().err
    assert main(["train", str(tmp_path / "nowhere"), "--out", str(tmp_path / "r")]) == 2
    assert "neither a directory nor 'synthetic[:EPISODES]'" in capsys.readouterr().err
    assert main([*base, "--device", "tpu", "--preset", "tiny"]) == 2
    assert "use auto, cpu, cuda" in capsys.readouterr().err
    try:
        main([*base, "--variant", "ir"])
    except SystemExit as exc:
        assert exc.code == 2
    assert "invalid choice: 'ir'" in capsys.readouterr().err


def test_bench_policy_reports_its_figures_and_replaces_its_section_of_the_docs(tmp_path, capsys):
    docs = tmp_path / "benchmarks.md"
    stale = "<!-- bench:policy -->\n## old\n| `act_ms` | 999 |\n<!-- /bench:policy -->\n"
    other = "<!-- bench:sim -->\n## sim\n| `rtf` | 3 |\n<!-- /bench:sim -->\n"
    docs.write_text(f"# Benchmarks\n\n{stale}\n{other}")
    assert main(["bench", "policy", "--quick", "--json", "--docs", str(docs)]) == 0
    figures = json.loads(capsys.readouterr().out)
    assert figures["preset"] == "cpu" and figures["act_ms"] > 0
    assert figures["train_samples_per_s"] > 0
    assert figures["params"]["total"] >= figures["params"]["trainable"] > 0
    text = docs.read_text()
    assert text.count("<!-- bench:policy -->") == 1 and "999" not in text and other in text
    rows = dict(re.findall(r"^\| `([^`]+)` \| (.+) \|$", text, re.M))
    assert float(rows["act_ms"]) == pytest.approx(figures["act_ms"], rel=1e-3)
    assert rows["params.total"] == str(figures["params"]["total"])

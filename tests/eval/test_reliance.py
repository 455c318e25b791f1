"""View reliance (studio/eval/reliance.py): the first proposal's response to each blanked view,
with the flow noise held, on a tiny trained run; the command's JSON and its refusals."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from policy.config import preset
from policy.data import SyntheticEpisodes
from policy.inference import Policy
from policy.train import train
from studio.cli import main
from studio.eval.reliance import view_reliance

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def rgbt_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("reliance") / "rgbt"
    cfg = preset("tiny", model={"variant": "rgbt", "text_encoder": "hash"}, steps=2)
    train(cfg, SyntheticEpisodes(2, horizon=cfg.model.horizon), root, device="cpu")
    return root


def _observation(seed: int) -> dict:
    sample = SyntheticEpisodes(1, horizon=16, seed=seed)[0]
    return {**sample.views, "prompt": sample.prompt, "state": sample.state}


def test_a_view_already_blank_moves_nothing_and_a_read_view_does(rgbt_run):
    policy = Policy.load(rgbt_run)
    obs = _observation(0)
    obs = {**obs, "thermal": np.zeros_like(obs["thermal"])}  # blanking it changes nothing
    out = view_reliance(policy, [obs, obs], [3, 4], ("rgb", "thermal"))
    assert out["blank"]["thermal"] == {"mean_m": 0.0, "max_m": 0.0}  # the noise was held
    assert out["blank"]["rgb"]["mean_m"] > 0.0
    assert out["layout_spread_m"] == 0.0  # the same scene twice under one noise
    assert out["noise_spread_m"] > 0.0 and out["displacement_m"] > 0.0


def test_view_reliance_prints_the_enabled_views_of_a_run_as_json(rgbt_run, capsys):
    argv = ["view-reliance", "--checkpoint", str(rgbt_run), "--case", "single_box"]
    assert main([*argv, "--trials", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert (out["variant"], out["case"], out["trials"]) == ("rgbt", "single_box", 2)
    assert set(out["blank"]) == {"rgb", "thermal"}  # depth is not an input of rgbt
    assert all(m["max_m"] >= m["mean_m"] >= 0.0 for m in out["blank"].values())


def test_view_reliance_rejects_bad_input_with_one_line_and_exit_2(rgbt_run, tmp_path, capsys):
    argv = ["view-reliance", "--case", "hot_cold"]
    assert main([*argv, "--checkpoint", str(rgbt_run), "--trials", "1"]) == 2
    assert "--trials must be at least 2 (a spread needs two), got 1" in capsys.readouterr().err
    assert main([*argv, "--checkpoint", str(tmp_path), "--trials", "2"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(tmp_path) in err

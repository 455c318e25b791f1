"""Policy.load / act on a tiny trained run: outputs, clear errors, pretrained tower path."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch

from policy.config import PolicyError, preset
from policy.data import SyntheticEpisodes
from policy.inference import Observation, Policy, checkpoint_paths
from policy.model import VLAModel
from policy.train import train

torch.set_num_threads(1)


def _cfg(**model):
    return preset("tiny", model={"variant": "rgbt", **model}, steps=3, checkpoint_every=100)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    path = tmp_path_factory.mktemp("run")
    cfg = _cfg()
    train(cfg, SyntheticEpisodes(2, 6, horizon=cfg.model.horizon), path, device="cpu")
    return path


@pytest.fixture()
def obs():
    sample = SyntheticEpisodes(1, 3, horizon=4)[1]
    return {**sample.views, "prompt": sample.prompt, "state": sample.state}


def test_act_returns_one_7d_action_with_a_binary_gripper(run_dir, obs):
    policy = Policy.load(run_dir)
    action = policy.act(obs)
    assert action.shape == (7,) and np.isfinite(action).all() and action[6] in (0.0, 1.0)
    assert policy.act_chunk(Observation(**obs)).shape == (4, 7)


def test_act_is_reproducible_from_the_seed(run_dir, obs):
    a, b = Policy.load(run_dir, seed=5), Policy.load(run_dir, seed=5)
    assert np.array_equal(a.act(obs), b.act(obs))


def test_explain_returns_cross_attention_over_the_token_layout(run_dir, obs):
    policy = Policy.load(run_dir)
    out = policy.explain(obs)
    cfg = policy.config.model
    L = out.layout["prompt"].stop
    assert out.cross_attention.shape == (cfg.flow_steps, cfg.dit_depth, cfg.dit_heads, 5, L)
    assert np.allclose(out.cross_attention.sum(-1), 1.0, atol=1e-5)
    assert set(out.layout) == {"rgb", "thermal", "depth", "prompt"}


def test_disabled_view_may_be_absent_but_an_enabled_one_may_not(run_dir, obs):
    policy = Policy.load(run_dir)  # rgbt: depth is a zero image whatever is passed
    with_depth = Policy.load(run_dir, seed=1).act(obs)
    assert np.array_equal(with_depth, Policy.load(run_dir, seed=1).act({**obs, "depth": None}))
    with pytest.raises(PolicyError, match="lacks the 'thermal' view that variant 'rgbt' uses"):
        policy.act({k: v for k, v in obs.items() if k != "thermal"})


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"rgb": np.zeros((112, 112, 3), np.uint8)}, r"'rgb' view must be \(224, 224, 3\) uint8"),
        ({"thermal": np.zeros((224, 224, 3), np.float32)}, "float32"),
        ({"state": np.zeros(7)}, "state must be 8 finite numbers"),
        ({"prompt": ""}, "prompt must be a non-empty string"),
    ],
)
def test_bad_observations_fail_with_what_was_expected(run_dir, obs, change, message):
    with pytest.raises(PolicyError, match=message):
        Policy.load(run_dir).act({**obs, **change})


def test_missing_prompt_key_lists_the_keys(run_dir, obs):
    with pytest.raises(PolicyError, match="needs keys"):
        Policy.load(run_dir).act({k: v for k, v in obs.items() if k != "prompt"})


def test_load_fails_clearly_on_missing_run_wrong_variant_or_shapes(run_dir, tmp_path):
    with pytest.raises(PolicyError, match="no checkpoint in"):
        Policy.load(tmp_path)
    with pytest.raises(PolicyError, match="holds a 'rgbt' policy, not 'rgbtd'"):
        Policy.load(run_dir, variant="rgbtd")
    with pytest.raises(PolicyError, match="Unknown variant 'ir'"):
        Policy.load(run_dir, variant="ir")
    ckpt = torch.load(checkpoint_paths(run_dir)[-1], weights_only=True)
    ckpt["config"]["model"]["dit_dim"] = 64
    ckpt["config"]["model"]["dit_heads"] = 2
    bad = tmp_path / "bad"
    (bad / "checkpoints").mkdir(parents=True)
    torch.save(ckpt, bad / "checkpoints" / "step_0000003.pt")
    with pytest.raises(PolicyError, match="does not fit the model.*wrong shapes"):
        Policy.load(bad)
    (bad / "checkpoints" / "step_0000004.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(PolicyError, match="cannot read checkpoint"):
        Policy.load(bad)


def test_pretrained_tower_from_a_local_directory_is_frozen(tmp_path):
    transformers = pytest.importorskip("transformers")
    vcfg = transformers.SiglipVisionConfig(
        hidden_size=32,
        intermediate_size=64,
        num_hidden_layers=1,
        num_attention_heads=2,
        image_size=32,
        patch_size=8,
    )
    torch.manual_seed(0)
    transformers.SiglipVisionModel(vcfg).save_pretrained(tmp_path / "tower")
    (tmp_path / "tower" / "preprocessor_config.json").write_text(
        json.dumps({"image_mean": [0.5] * 3, "image_std": [0.5] * 3})
    )
    cfg = _cfg(backbone="hf", backbone_path=str(tmp_path / "tower"))
    model = VLAModel(cfg.model)
    assert model.backbone.frozen and model.backbone.num_tokens == 16
    tower_before = {k: v.clone() for k, v in model.backbone.state_dict().items()}
    assert not any(p.requires_grad for p in model.backbone.parameters())
    assert all(
        not n.startswith("backbone.") for n, p in model.named_parameters() if p.requires_grad
    )

    run = tmp_path / "run"
    train(cfg, SyntheticEpisodes(1, 4, horizon=cfg.model.horizon), run, device="cpu")
    saved = torch.load(checkpoint_paths(run)[-1], weights_only=True)["model"]
    assert not any(k.startswith("backbone.") for k in saved)  # reloaded from its path instead
    policy = Policy.load(run)
    for k, v in policy.model.backbone.state_dict().items():
        assert torch.equal(v, tower_before[k])
    sample = SyntheticEpisodes(1, 2, horizon=4)[0]
    assert policy.act({**sample.views, "prompt": sample.prompt, "state": sample.state}).shape == (
        7,
    )
    with pytest.raises(PolicyError, match="expects 32 px images; set image_size=32"):
        VLAModel(dataclasses.replace(cfg.model, image_size=64))

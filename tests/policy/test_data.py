"""Samples, the synthetic source, asymmetric augmentation, prompt embeddings."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from policy.augment import RGBAugment, augment_rgb, resize_view
from policy.backbones import PromptCache
from policy.config import DEPTH, RGB, THERMAL, VIEW_KEYS, PolicyError
from policy.data import (
    EpisodeSource,
    Normalizer,
    SyntheticEpisodes,
    chunk_actions,
    collate,
    open_source,
)

torch.set_num_threads(1)


def test_synthetic_source_meets_the_protocol_and_the_observation_contract():
    src = SyntheticEpisodes(2, 10, horizon=4)
    assert isinstance(src, EpisodeSource)
    assert len(src) == 20
    sample = src[13]
    for key in VIEW_KEYS:
        assert sample.views[key].shape == (224, 224, 3) and sample.views[key].dtype == np.uint8
    assert sample.state.shape == (8,) and sample.actions.shape == (4, 7)
    assert sample.prompt in src.prompts()
    low = src.low_dim()
    assert low.states.shape == (20, 8) and low.actions.shape == (20, 7)
    with pytest.raises(IndexError):
        src[20]


def test_only_thermal_tells_the_hot_bottle_from_the_cold_one():
    src = SyntheticEpisodes(1, 4, horizon=2)
    views = src[0].views
    ep = src._episodes[0]
    (x_hot, y_hot), (x_cold, y_cold) = (
        np.rint(src._px(ep["bottles"][i])).astype(int) for i in (ep["hot"], 1 - ep["hot"])
    )
    assert np.array_equal(views[RGB][y_hot, x_hot], views[RGB][y_cold, x_cold])
    assert np.array_equal(views[DEPTH][y_hot, x_hot], views[DEPTH][y_cold, x_cold])
    assert not np.array_equal(views[THERMAL][y_hot, x_hot], views[THERMAL][y_cold, x_cold])


def test_chunks_are_padded_and_masked_past_the_episode_end():
    actions = np.arange(5 * 7, dtype=np.float32).reshape(5, 7)
    chunk, mask = chunk_actions(actions, 3, 4)
    assert np.array_equal(chunk[:2], actions[3:5])
    assert mask.tolist() == [True, True, False, False]
    assert np.all(chunk[2:, :6] == 0) and np.all(chunk[2:, 6] == actions[-1, 6])


def test_augmentation_is_rgb_only_strong_and_seeded():
    src = SyntheticEpisodes(1, 2, horizon=2)
    sample = src[0]
    norm = Normalizer.fit(src.low_dim().states), Normalizer.fit(src.low_dim().actions)
    kwargs = dict(image_size=32, prompts=PromptCache("hash", 16), state_norm=norm[0])
    a = collate([sample], action_norm=norm[1], rng=np.random.default_rng(3), **kwargs)
    b = collate([sample], action_norm=norm[1], rng=np.random.default_rng(3), **kwargs)
    plain = collate([sample], action_norm=norm[1], rng=None, **kwargs)
    assert torch.equal(a.images, b.images)  # reproducible from the seed
    assert not torch.equal(a.images[:, 0], plain.images[:, 0])  # rgb perturbed
    assert torch.equal(a.images[:, 1:], plain.images[:, 1:])  # thermal, depth: resize only
    for i, key in enumerate(VIEW_KEYS[1:], start=1):
        expected = torch.from_numpy(resize_view(sample.views[key], 32)).permute(2, 0, 1)
        assert torch.equal(plain.images[0, i], expected)


def test_augmentation_can_darken_rgb_to_night_levels():
    image = np.full((224, 224, 3), 160, np.uint8)
    aug = RGBAugment(brightness=(0.25, 0.25), noise_std=(0.0, 0.0), contrast=(1.0, 1.0))
    out = augment_rgb(image, 64, np.random.default_rng(0), aug)
    assert out.shape == (64, 64, 3) and out.mean() < 60


def test_augmentation_without_crop_keeps_where_things_are_in_the_view():
    image = np.zeros((224, 224, 3), np.uint8)
    image[140:168, 42:70] = 255  # a bright square: cells (40-48, 12-20) of the 64 px view
    aug = RGBAugment.crop_only((1.0, 1.0))  # no photometric perturbation either
    for seed in range(5):
        out = augment_rgb(image, 64, np.random.default_rng(seed), aug)
        np.testing.assert_array_equal(out, resize_view(image, 64))
    cropped = RGBAugment.crop_only((0.7, 0.7))  # the default's smallest crop
    moved = [augment_rgb(image, 64, np.random.default_rng(seed), cropped) for seed in range(5)]
    centres = [np.argwhere(m.mean(axis=-1) > 128).mean(axis=0) for m in moved]
    assert max(float(np.abs(c - (43.5, 15.5)).max()) for c in centres) > 2.0


def test_bad_augment_range_is_rejected_with_its_value():
    with pytest.raises(PolicyError, match=r"brightness.*\(1\.0, 0\.5\)"):
        RGBAugment(brightness=(1.0, 0.5))


def test_normalizer_round_trips_and_floors_constant_dims():
    x = np.random.default_rng(0).normal(size=(100, 3)).astype(np.float32)
    x[:, 2] = 5.0
    norm = Normalizer.fit(x)
    t = torch.from_numpy(x)
    assert torch.allclose(norm.denormalize(norm.normalize(t)), t, atol=1e-5)
    assert norm.std[2].item() == pytest.approx(1e-4)


def test_open_source_parses_synthetic_and_rejects_bad_data(tmp_path):
    src = open_source("synthetic:3", horizon=4)
    assert len(src) == 3 * 24 and src.horizon == 4
    with pytest.raises(ValueError, match="synthetic:16"):
        open_source("synthetic:many", horizon=4)
    with pytest.raises(ValueError, match="neither a directory"):
        open_source(str(tmp_path / "missing"), horizon=4)
    with pytest.raises(PolicyError, match="no training episodes"):
        open_source(str(tmp_path), horizon=4)


def test_hash_prompt_embeddings_are_cached_and_deterministic():
    cache = PromptCache("hash", 32)
    e = cache.get(["pick the hot water bottle", "pick the cold water bottle"])
    assert e.shape == (2, 32)
    assert torch.allclose(e.norm(dim=1), torch.ones(2))
    again = PromptCache("hash", 32, cache.state()).get(["pick the hot water bottle"])
    assert torch.equal(again[0], e[0])
    with pytest.raises(PolicyError, match="available"):
        PromptCache("bert", 32)


def test_minilm_embeds_prompts_offline_once():
    cache = PromptCache("minilm", 384)
    e = cache.get(["pick the hot water bottle", "pick the cold water bottle"])
    assert e.shape == (2, 384)
    assert torch.allclose(e.norm(dim=1), torch.ones(2), atol=1e-4)
    assert 0.5 < float(e[0] @ e[1]) < 0.999  # related, not identical
    restored = PromptCache("minilm", 384, cache.state())
    assert torch.equal(restored.get(["pick the hot water bottle"])[0], e[0])  # no re-encoding

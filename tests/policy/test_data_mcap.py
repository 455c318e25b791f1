"""Recorded episodes through the recorder's reader as training samples (McapEpisodes)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from policy.augment import resize_view
from policy.config import VIEW_KEYS, PolicyError, preset
from policy.data import EpisodeSource, open_source
from policy.data_mcap import McapEpisodes
from policy.inference import Policy
from policy.train import train
from recorder.dataset import Dataset
from recorder.recorder import Recorder
from recorder.synthetic import example_meta, feed_episode

torch.set_num_threads(1)


def _record(root, n: int, duration_s: float = 0.6, **meta) -> list[str]:
    ids = []
    for i in range(n):
        with Recorder.create(root) as rec:
            rec.begin_episode(example_meta(seed=i, **meta))
            feed_episode(rec, duration_s, image_size=(48, 64), seed=i)
            ids.append(rec.save_episode().episode_id)
    return ids


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    root = tmp_path_factory.mktemp("episodes")
    _record(root, 2)
    return root


def test_recorded_episodes_become_aligned_chunked_samples(root):
    src = McapEpisodes(root, horizon=4)
    assert isinstance(src, EpisodeSource)
    assert len(src) == 2 * 6  # messages over [0, 0.6) s, sampled at 10 Hz
    sample = src[1]
    for key in VIEW_KEYS:
        assert sample.views[key].dtype == np.uint8 and sample.views[key].shape[2] == 3
    assert sample.state.shape == (8,) and sample.actions.shape == (4, 7)
    # the recorded action alternates its gripper 0/1 at each policy tick
    assert sample.actions[:, 6].tolist() == [1.0, 0.0, 1.0, 0.0]
    assert sample.action_mask.all() and not src[5].action_mask[1:].any()
    assert src.low_dim().actions.shape == (12, 7)
    assert src.prompts() == (example_meta().prompt,)
    src.close()


def test_the_episodes_thermal_gain_goes_into_the_run_and_mixed_gains_are_refused(tmp_path):
    _record(tmp_path / "ambient", 2, duration_s=0.3, thermal_gain="ambient")
    config = preset("tiny", model={"variant": "rgbt"}, steps=2, checkpoint_every=10)
    src = McapEpisodes(tmp_path / "ambient", horizon=config.model.horizon)
    assert src.thermal_gain == "ambient" and config.model.thermal_gain == "auto"
    train(config, src, tmp_path / "run", device="cpu")
    src.close()
    assert Policy.load(tmp_path / "run").thermal_gain == "ambient"  # eval renders with it
    _record(tmp_path / "ambient", 1, duration_s=0.3)  # one episode with the default gain
    with pytest.raises(PolicyError, match="mixes episodes recorded with different thermal gains"):
        McapEpisodes(tmp_path / "ambient", horizon=4)


def test_labels_choose_the_training_episodes(tmp_path):
    ids = _record(tmp_path, 3, duration_s=0.3)
    with Dataset.open(tmp_path) as ds:
        ds.episodes()
        ds.label(ids[0], success=True)
        ds.label(ids[1], success=False)
    assert len(McapEpisodes(tmp_path, horizon=2)) == 3  # only the successful one
    with Dataset.open(tmp_path) as ds:
        ds.label(ids[0], success=False)
    with pytest.raises(PolicyError, match="no training episodes.*'failure'"):
        McapEpisodes(tmp_path, horizon=2)


def test_a_policy_trains_on_recorded_episodes_and_acts(root, tmp_path):
    cfg = preset("tiny", steps=2, checkpoint_every=10)
    train(cfg, open_source(str(root), horizon=cfg.model.horizon), tmp_path, device="cpu")
    sample = McapEpisodes(root, horizon=4)[0]
    views = {k: np.zeros((224, 224, 3), np.uint8) for k in VIEW_KEYS}
    action = Policy.load(tmp_path).act({**views, "prompt": sample.prompt, "state": sample.state})
    assert action.shape == (7,)


def test_views_decoded_once_at_the_model_size_match_the_lazy_path(root, tmp_path):
    lazy = McapEpisodes(root, horizon=4)
    cached = McapEpisodes(root, horizon=4, image_size=16, cache_dir=tmp_path)
    assert cached.cache_hits == 0 and len(list(tmp_path.glob("*.npz"))) == 2
    assert len(cached) == len(lazy)
    for i in (0, 5, len(lazy) - 1):
        a, b = lazy[i], cached[i]
        for key in VIEW_KEYS:
            assert b.views[key].shape == (16, 16, 3)
            np.testing.assert_array_equal(b.views[key], resize_view(a.views[key], 16))
        np.testing.assert_array_equal(a.state, b.state)
        np.testing.assert_array_equal(a.actions, b.actions)
    again = McapEpisodes(root, horizon=4, image_size=16, cache_dir=tmp_path)
    assert again.cache_hits == 2
    np.testing.assert_array_equal(again[3].views["rgb"], cached[3].views["rgb"])
    # another size is another cache entry, decoded afresh
    other = McapEpisodes(root, horizon=4, image_size=8, cache_dir=tmp_path)
    assert other.cache_hits == 0 and len(list(tmp_path.glob("*.npz"))) == 4
    with pytest.raises(PolicyError, match="image_size must be >= 1"):
        McapEpisodes(root, horizon=4, image_size=0, cache_dir=tmp_path)


def test_a_cache_file_of_other_samples_is_not_used(tmp_path):
    data, cache = tmp_path / "data", tmp_path / "cache"
    _record(data, 1, duration_s=0.4)
    first = McapEpisodes(data, horizon=2, image_size=8, cache_dir=cache)
    (path,) = cache.glob("*.npz")
    np.savez(path, views=np.full((1, 3, 8, 8, 3), 7, np.uint8), t_ns=np.zeros(1, np.int64))
    second = McapEpisodes(data, horizon=2, image_size=8, cache_dir=cache)
    assert second.cache_hits == 0  # sampled at other times: decoded again
    np.testing.assert_array_equal(second[0].views["rgb"], first[0].views["rgb"])

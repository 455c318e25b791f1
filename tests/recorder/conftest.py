"""Shared fixtures: real episodes written by the real Recorder into a temporary dataset folder."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

import pytest

# tests/ is on sys.path (rootdir conftest, no __init__.py), so `recorder` would resolve to the
# namespace package tests/recorder; put the repository root first so the real package wins.
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from recorder import EpisodeSummary, Recorder, RecorderConfig
from recorder.synthetic import example_meta, feed_episode

SMALL = (48, 64)  # (H, W): fast to encode, still exercises every topic

MakeEpisode = Callable[..., EpisodeSummary]


@pytest.fixture
def root(tmp_path: Path) -> Path:
    return tmp_path / "episodes"


@pytest.fixture
def make_episode(root: Path) -> MakeEpisode:
    def make(
        duration_s: float = 1.0,
        *,
        safety: bool = False,
        image_size: tuple[int, int] = SMALL,
        config: RecorderConfig | None = None,
        **meta_kw: object,
    ) -> EpisodeSummary:
        with Recorder.create(root, config=config) as rec:
            rec.begin_episode(example_meta(**meta_kw))
            feed_episode(rec, duration_s, image_size=image_size, safety=safety)
            return rec.save_episode()

    return make

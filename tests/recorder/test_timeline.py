"""The review timeline's series: what the Dataset tab's plots draw, from a file written here."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from recorder import EpisodeReader, Recorder
from recorder.errors import RecorderInputError
from recorder.synthetic import example_meta
from recorder.timeline import episode_timeline

SECONDS = 3.0


def _q(t_s: float) -> np.ndarray:
    return 0.3 * np.sin(np.arange(7) + t_s)


def _record(root: Path, *, safety: bool) -> Path:
    """1 kHz slave states and commands, 10 Hz actions closing the gripper at 1.2 s, and (with
    `safety`) the filter intervening from 0.5 to 0.8 s and from 2.0 s to the end."""
    with Recorder.create(root) as rec:
        rec.begin_episode(example_meta())
        for i in range(int(SECONDS * 1000)):
            t_ns, t_s = i * 1_000_000, i / 1000
            rec.add_slave_command(t_ns, _q(t_s) + 0.01, 1.0 if t_s >= 1.2 else 0.0)
            rec.add_slave_state(t_ns + 1_000_000, _q(t_s), np.zeros(7), np.zeros(7), 0.08)
            if i % 100 == 0:
                action = [0.001 * t_s, 0, 0, 0, 0, 0.01, 1.0 if t_s >= 1.2 else 0.0]
                rec.add_action(t_ns, action)
                if safety:
                    on = 0.5 <= t_s < 0.8 or t_s >= 2.0
                    rec.add_safety_filter(
                        t_ns,
                        dq_nominal=np.ones(7),
                        dq_safe=np.ones(7) * (0.5 if on else 1.0),
                        intervened=on,
                        intervention=0.5 if on else 0.0,
                    )
        return rec.save_episode().path


def test_the_timeline_holds_the_signals_on_one_grid_and_marks_the_events(tmp_path: Path) -> None:
    path = _record(tmp_path, safety=True)
    with EpisodeReader.open(path) as r:
        tl = episode_timeline(r, max_points=500)
    assert len(tl.t) == 500 and tl.t[0] == 0 and tl.t[-1] == pytest.approx(tl.duration_s)
    assert tl.q.shape == tl.q_cmd.shape == (500, 7)
    # every 6th state of 3000 is decoded: each point is a state at most 6 ms before its time
    for k in (1, 137, 499):
        last_ms = int(np.floor(tl.t[k] * 1000 + 1e-6))  # the newest state logged by then
        # a state logged at m ms measures the tick at m - 1 ms
        near = [_q((last_ms - 1 - j) / 1000) for j in range(0, 7)]
        assert min(np.abs(tl.q[k] - q).max() for q in near) < 1e-9
    np.testing.assert_allclose(tl.q_cmd - tl.q, 0.01, atol=0.01)
    np.testing.assert_allclose(tl.gripper_m, 0.08)
    assert np.isfinite(tl.action).all() and tl.action[-1, 5] == pytest.approx(0.01)
    np.testing.assert_allclose(tl.events["gripper"], [1.2], atol=1e-9)
    np.testing.assert_allclose(tl.events["intervention"], [0.5, 2.0], atol=1e-9)


def test_a_file_without_a_topic_plots_it_as_missing_not_as_zeros(tmp_path: Path) -> None:
    with Recorder.create(tmp_path) as rec:
        rec.begin_episode(example_meta())
        for i in range(200):
            rec.add_slave_state(i * 1_000_000, _q(i / 1000), np.zeros(7), np.zeros(7), 0.04)
        path = rec.save_episode().path
    with EpisodeReader.open(path) as r:
        tl = episode_timeline(r)
        with pytest.raises(RecorderInputError, match="max_points"):
            episode_timeline(r, max_points=1)
    assert len(tl.t) == 200 and np.isfinite(tl.q).all()
    assert np.isnan(tl.q_cmd).all() and np.isnan(tl.action).all()
    assert "intervention" not in tl.events and "gripper" not in tl.events

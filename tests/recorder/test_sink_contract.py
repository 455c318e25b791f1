"""The sink the teleop code calls: misuse fails fast with how to fix it; configs quote values."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from recorder import EpisodeMeta, Recorder, RecorderConfig, RecorderError
from recorder.synthetic import example_meta


def test_adding_before_begin_episode_says_what_to_call(root: Path) -> None:
    rec = Recorder.create(root)
    with pytest.raises(RecorderError, match=r"begin_episode\(meta\)"):
        rec.add_slave_command(0, np.zeros(7), 0.0)
    rec.finalize()
    rec.finalize()  # idempotent
    with pytest.raises(RecorderError, match="finalized"):
        rec.begin_episode(example_meta())


def test_bad_shapes_and_backwards_time_are_refused(root: Path) -> None:
    with Recorder.create(root) as rec:
        rec.begin_episode(example_meta())
        with pytest.raises(ValueError, match=r"shape \(7,\), got \(6,\)"):
            rec.add_slave_state(0, np.zeros(6), np.zeros(7), np.zeros(7), 0.04)
        with pytest.raises(ValueError, match=r"\(H, W, 3\) uint8"):
            rec.add_camera_frames(0, rgb=np.zeros((4, 4)))
        with pytest.raises(ValueError, match="'ir_camera'"):
            rec.add_calibration(0, "ir_camera", np.eye(3), 4, 4)
        rec.add_action(5_000_000, np.zeros(7))
        with pytest.raises(ValueError, match="goes backwards"):
            rec.add_action(4_000_000, np.zeros(7))
        with pytest.raises(RecorderError, match="save_episode"):
            rec.begin_episode(example_meta())
        rec.save_episode()


def test_add_copies_the_callers_buffers(root: Path) -> None:
    from recorder import EpisodeReader, topics

    q = np.zeros(7)
    with Recorder.create(root) as rec:
        rec.begin_episode(example_meta())
        for i in range(3):
            q[:] = i  # the control loop reuses one buffer
            rec.add_slave_command(i * 1_000_000, q, 0.0)
        ep = rec.save_episode()
    with EpisodeReader.open(ep.path) as r:
        got = [s.position[0] for s in r.iter_topic(topics.SLAVE_JOINT_COMMANDS)]  # type: ignore[union-attr]
    assert got == [0.0, 1.0, 2.0]


def test_discarded_episode_goes_to_trash(root: Path) -> None:
    with Recorder.create(root) as rec:
        rec.begin_episode(example_meta())
        rec.add_action(0, np.zeros(7))
        moved = rec.discard_episode()
    assert moved.parent == root / "trash" and moved.exists()
    assert not list(root.glob("*.mcap"))


@pytest.mark.parametrize(
    ("kwargs", "quoted"),
    [
        ({"image_format": "bmp"}, "'bmp'"),
        ({"jpeg_quality": 0}, "0"),
        ({"raw_every": 0}, "raw_every 0"),
        ({"raw_every": 2.5}, "2.5"),
        ({"chunk_max_duration_s": 2.0}, "2.0"),
        ({"on_backlog": "drop"}, "'drop'"),
    ],
)
def test_recorder_config_quotes_the_bad_value(kwargs: dict, quoted: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(ValueError, match=quoted):
        RecorderConfig(**kwargs)


def test_episode_meta_refuses_unknown_lighting_and_arrays() -> None:
    with pytest.raises(ValueError, match="'twilight'"):
        EpisodeMeta(scenario="hot_cold", prompt="p", lighting="twilight")
    with pytest.raises(ValueError, match="JSON"):
        EpisodeMeta(scenario="hot_cold", prompt="p", initial_objects={"cup": np.eye(4)})
    with pytest.raises(ValueError, match="thermal_gain 'agc'; accepted"):
        EpisodeMeta(scenario="hot_cold", prompt="p", thermal_gain="agc")


def test_episode_meta_keeps_the_thermal_gain_and_reads_old_records_as_auto() -> None:
    t0 = 1_797_000_000 * 10**9  # Unix ns, December 2026
    meta = EpisodeMeta(scenario="hot_cold", prompt="p", thermal_gain="ambient", time_origin_ns=t0)
    record = meta.to_record()
    assert record["thermal_gain"] == "ambient"
    assert EpisodeMeta.from_record(record) == meta
    del record["thermal_gain"], record["time_origin_ns"]  # recorded before the fields existed
    old = EpisodeMeta.from_record(record)
    assert old.thermal_gain == "auto" and old.time_origin_ns == 0

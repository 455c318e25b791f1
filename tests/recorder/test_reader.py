"""The reader API the policy and the studio use: iterate, seek through the index, sample."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from mcap.reader import make_reader

from recorder import EpisodeReader, EpisodeSummary, Recorder, RecorderConfig, topics
from recorder import reader as reader_module
from recorder.messages import ImageSample, JointSample, RawSample, TransformsSample
from recorder.synthetic import example_meta

MakeEpisode = Callable[..., EpisodeSummary]


def test_iter_topic_yields_decoded_joint_states_in_time_order(make_episode: MakeEpisode) -> None:
    ep = make_episode(0.5)
    with EpisodeReader.open(ep.path) as r:
        states = list(r.iter_topic(topics.SLAVE_JOINT_STATES))
        assert r.meta is not None and r.meta.prompt == "pick up the hot cup"
        o = r.time_origin_ns
    assert len(states) == 500
    assert all(isinstance(s, JointSample) for s in states)
    assert [s.t_ns - o for s in states] == [i * 1_000_000 for i in range(500)]
    s = states[123]
    assert s.position.shape == s.velocity.shape == s.effort.shape == (7,)  # type: ignore[union-attr]
    np.testing.assert_allclose(s.position, 0.3 * np.sin(np.arange(7) + 0.123))
    assert s.gripper == pytest.approx(0.04)


def test_seek_returns_the_latest_message_at_or_before_the_time(make_episode: MakeEpisode) -> None:
    ep = make_episode(2.0)
    with EpisodeReader.open(ep.path) as r:
        o = r.time_origin_ns
        cam_times = [s.t_ns for s in r.iter_topic(topics.CAMERA_RGB)]
        assert r.seek(topics.CAMERA_RGB, o - 1) is None  # before the first frame
        for t in (0, 1, 33_333_333, 33_333_334, 999_999_999, 1_500_000_000, 10**12):
            expected = max(c for c in cam_times if c <= o + t)
            got = r.seek(topics.CAMERA_RGB, o + t)
            assert isinstance(got, ImageSample) and got.t_ns == expected
            assert got.image.shape == (48, 64, 3)
        state = r.seek(topics.SLAVE_JOINT_STATES, o + 1_234_567_890)
        assert isinstance(state, JointSample) and state.t_ns == o + 1_234_000_000


def test_seek_reads_one_chunk_not_the_file(
    make_episode: MakeEpisode, monkeypatch: pytest.MonkeyPatch
) -> None:
    ep = make_episode(3.0)
    reads = []
    original = reader_module.Chunk.read
    monkeypatch.setattr(
        reader_module.Chunk, "read", staticmethod(lambda s: reads.append(1) or original(s))
    )
    with EpisodeReader.open(ep.path) as r:
        assert len(r._chunks[topics.SLAVE_JOINT_STATES]) >= 6
        r.seek(topics.SLAVE_JOINT_STATES, r.time_origin_ns + 2_100_000_000)
    assert len(reads) <= 2


def _raw_round_trip(root: Path, config: RecorderConfig) -> tuple:  # type: ignore[type-arg]
    rng = np.random.default_rng(3)
    temp = rng.normal(25.0, 8.0, size=(5, 7)).astype(np.float32)
    temp[0, 0], temp[0, 1] = 1e-30, -0.0
    depth = rng.uniform(0.1, 5.0, size=(5, 7)).astype(np.float32)
    with Recorder.create(root, config=config) as rec:
        rec.begin_episode(example_meta())
        rec.add_camera_frames(0, temperature_c=temp, depth_m=depth)
        ep = rec.save_episode()
    with EpisodeReader.open(ep.path) as r:
        t = r.seek(topics.THERMAL_TEMPERATURE, r.time_origin_ns)
        d = r.seek(topics.DEPTH_METERS, r.time_origin_ns)
    assert isinstance(t, RawSample) and isinstance(d, RawSample)
    assert (t.frame_id, d.frame_id) == ("thermal_camera", "rgbd_camera")
    assert t.values.dtype == d.values.dtype == np.float32
    with open(ep.path, "rb") as f:  # what a viewer is told the pixels are
        encodings = {
            ch.topic: RawImage.FromString(m.data).encoding
            for _, ch, m in make_reader(f).iter_messages(
                topics=[topics.THERMAL_TEMPERATURE, topics.DEPTH_METERS]
            )
        }
    return temp, depth, t.values, d.values, encodings


def test_raw_temperature_and_depth_are_kept_as_the_sensors_deliver_them(root: Path) -> None:
    temp, depth, t, d, enc = _raw_round_trip(root, RecorderConfig())
    assert enc == {topics.THERMAL_TEMPERATURE: "mono16", topics.DEPTH_METERS: "16UC1"}
    assert np.abs(t - temp).max() <= 0.5 / 64 + 1e-4  # 1/64 K counts, as the TC001 reports
    assert np.abs(d - depth).max() <= 0.0005 + 1e-6  # mm, as the RealSense reports


def test_raw_float32_is_stored_bit_exact(root: Path) -> None:
    temp, depth, t, d, enc = _raw_round_trip(root, RecorderConfig(raw_format="float32"))
    assert set(enc.values()) == {"32FC1"}
    assert t.tobytes() == temp.tobytes() and d.tobytes() == depth.tobytes()


def test_raw_every_keeps_every_nth_raw_frame_exactly_and_every_view(root: Path) -> None:
    rng = np.random.default_rng(4)
    temps = rng.normal(30.0, 5.0, size=(10, 4, 6)).astype(np.float32)
    view = np.zeros((4, 6, 3), np.uint8)
    with Recorder.create(root, config=RecorderConfig(raw_every=3, raw_format="float32")) as rec:
        rec.begin_episode(example_meta())
        for k in range(10):
            rec.add_camera_frames(k * 33_000_000, rgb=view, temperature_c=temps[k])
        ep = rec.save_episode()
    with EpisodeReader.open(ep.path) as r:
        raw = list(r.iter_topic(topics.THERMAL_TEMPERATURE))
        o = r.time_origin_ns
        assert r.topics[topics.CAMERA_RGB].count == 10  # the views are all kept
    assert [s.t_ns - o for s in raw] == [0, 99_000_000, 198_000_000, 297_000_000]
    for s, k in zip(raw, (0, 3, 6, 9), strict=True):
        assert isinstance(s, RawSample) and s.values.tobytes() == temps[k].tobytes()


def test_transforms_round_trip_as_4x4_poses(make_episode: MakeEpisode) -> None:
    ep = make_episode(0.2)
    with EpisodeReader.open(ep.path) as r:
        tf = r.seek(topics.TF, r.time_origin_ns + 100_000_000)
        sim_s = (tf.t_ns - r.time_origin_ns) * 1e-9 if tf is not None else 0.0
    assert isinstance(tf, TransformsSample)
    assert set(tf.transforms) == {"rgbd_camera", "thermal_camera", "slave_ee"}
    parent, T_world_ee = tf.transforms["slave_ee"]
    assert parent == "world"
    np.testing.assert_allclose(T_world_ee[:3, :3], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(T_world_ee[:3, 3], 0.3 * np.sin(np.arange(3) + sim_s))


def test_sample_aligns_views_state_and_action_at_the_requested_rate(
    make_episode: MakeEpisode,
) -> None:
    ep = make_episode(1.0)
    with EpisodeReader.open(ep.path) as r:
        frames = list(r.sample(10.0))
        action_times = [s.t_ns for s in r.iter_topic(topics.ACTION)]
        o = r.time_origin_ns
    assert [f.t_ns - o for f in frames] == [k * 100_000_000 for k in range(10)]
    for f in frames:
        assert set(f.images) == {"rgb", "thermal", "depth"}
        assert all(img.shape == (48, 64, 3) and img.dtype == np.uint8 for img in f.images.values())
        assert f.state is not None and f.state.t_ns == f.t_ns  # 1 kHz state lands on each tick
        assert f.action.shape == (7,)
        k = max(i for i, t in enumerate(action_times) if t <= f.t_ns)
        assert f.action[6] == float(k % 2)  # zero-order hold of the latest policy action


def test_sample_respects_start_and_end(make_episode: MakeEpisode) -> None:
    ep = make_episode(1.0)
    with EpisodeReader.open(ep.path) as r:
        frames = list(r.sample(20.0, start_s=0.25, end_s=0.5, views=("thermal",)))
        o = r.time_origin_ns
    assert [f.t_ns - o for f in frames] == [250_000_000 + k * 50_000_000 for k in range(6)]
    assert set(frames[0].images) == {"thermal"}


def test_sample_marks_frames_where_the_safety_filter_intervened(make_episode: MakeEpisode) -> None:
    ep = make_episode(1.0, safety=True)
    with EpisodeReader.open(ep.path) as r:
        frames = list(r.sample(10.0, start_s=0.05))
        flags = [(s.t_ns, s.intervened) for s in r.iter_topic(topics.SAFETY_FILTER)]
    for f in frames:
        window = [hit for t, hit in flags if f.t_ns - 100_000_000 < t <= f.t_ns]
        assert f.intervened == any(window)
    assert any(f.intervened for f in frames) and not all(f.intervened for f in frames)


def test_unknown_topic_names_what_the_file_has(make_episode: MakeEpisode) -> None:
    ep = make_episode(0.1)
    with EpisodeReader.open(ep.path) as r, pytest.raises(Exception, match="/camera/rgb"):
        r.seek("/camera/infrared", 0)

"""LeRobot v2.1 export: readable parquet and mp4, counts matching info.json, GR00T modality."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import av
import numpy as np
import pyarrow.parquet as pq
import pytest
from google.protobuf import descriptor_pool, message_factory
from google.protobuf.descriptor_pb2 import FileDescriptorSet
from mcap.reader import make_reader

from recorder import Dataset, EpisodeReader, EpisodeSummary, Recorder, RecorderError, topics
from recorder.export.lerobot import ExportConfig, export_lerobot
from recorder.synthetic import example_meta

MakeEpisode = Callable[..., EpisodeSummary]


def _frames(mp4: Path) -> tuple[int, tuple[int, int], str]:
    with av.open(str(mp4)) as c:
        stream = c.streams.video[0]
        n = sum(1 for _ in c.decode(stream))
        return n, (stream.height, stream.width), stream.codec_context.name


def test_export_writes_a_readable_lerobot_v21_dataset(
    root: Path, tmp_path: Path, make_episode: MakeEpisode
) -> None:
    ok1 = make_episode(1.0, prompt="pick up the hot cup")
    bad = make_episode(1.0, prompt="pick up the hot cup")
    ok2 = make_episode(0.5, prompt="put the cold can away")
    out = tmp_path / "lerobot"
    with Dataset.open(root) as ds:
        ds.label(ok1.episode_id, success=True)
        ds.label(bad.episode_id, success=False)
        ds.label(ok2.episode_id, success=True)
        summary = export_lerobot(ds, out, ExportConfig(fps=30))
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v2.1" and info["fps"] == 30 and type(info["fps"]) is int
    assert info["total_episodes"] == summary.episodes == 2  # only the successful ones
    assert info["total_videos"] == 6 and info["total_tasks"] == 2
    rgb = info["features"]["observation.images.rgb"]
    assert rgb["dtype"] == "video" and rgb["names"] == ["height", "width", "channels"]
    assert rgb["shape"] == [48, 64, 3] and rgb["info"]["video.codec"] == "h264"

    total = 0
    episodes = [json.loads(line) for line in (out / "meta/episodes.jsonl").read_text().splitlines()]
    for ep in episodes:
        i = ep["episode_index"]
        table = pq.read_table(out / f"data/chunk-000/episode_{i:06d}.parquet")
        assert table.num_rows == ep["length"]
        assert table.column("frame_index").to_pylist() == list(range(ep["length"]))
        assert table.column("episode_index").to_pylist() == [i] * ep["length"]
        assert table.column("index").to_pylist() == list(range(total, total + ep["length"]))
        state = table.column("observation.state").to_pylist()
        assert len(state[0]) == 8 and len(table.column("action").to_pylist()[0]) == 7
        for view in ("rgb", "thermal", "depth"):
            mp4 = out / f"videos/chunk-000/observation.images.{view}/episode_{i:06d}.mp4"
            n, shape, codec = _frames(mp4)
            assert (n, shape, codec) == (ep["length"], (48, 64), "h264")
        total += ep["length"]
    assert [e["length"] for e in episodes] == [30, 15]
    assert total == info["total_frames"] == summary.frames

    tasks = [json.loads(line) for line in (out / "meta/tasks.jsonl").read_text().splitlines()]
    assert {t["task"] for t in tasks} == {"pick up the hot cup", "put the cold can away"}
    stats = [json.loads(x) for x in (out / "meta/episodes_stats.jsonl").read_text().splitlines()]
    assert len(stats) == 2 and len(stats[0]["stats"]["observation.images.rgb"]["mean"]) == 3
    assert stats[0]["stats"]["action"]["count"] == [30]
    modality = json.loads((out / "meta" / "modality.json").read_text())
    assert modality["state"]["joint_positions"] == {"start": 0, "end": 7}
    assert modality["action"]["gripper"] == {"start": 6, "end": 7}
    assert modality["video"]["thermal"] == {"original_key": "observation.images.thermal"}
    assert "human.task_description" in modality["annotation"]


def test_export_honours_the_trim_and_marks_interventions(
    root: Path, tmp_path: Path, make_episode: MakeEpisode
) -> None:
    ep = make_episode(1.0, safety=True)
    with Dataset.open(root) as ds:
        ds.label(ep.episode_id, success=True)
        ds.trim(ep.episode_id, 0.2, 0.7)
        export_lerobot(ds, tmp_path / "out", ExportConfig(fps=10, views=("thermal",)))
    table = pq.read_table(tmp_path / "out/data/chunk-000/episode_000000.parquet")
    assert table.num_rows == 6  # 0.2, 0.3, ..., 0.7 s
    flags = table.column("safety.intervened").to_pylist()
    assert any(flags) and not all(flags)
    assert not (tmp_path / "out/videos/chunk-000/observation.images.rgb").exists()


def test_export_refuses_an_empty_selection_and_a_used_folder(
    root: Path, tmp_path: Path, make_episode: MakeEpisode
) -> None:
    make_episode(0.3)
    with Dataset.open(root) as ds:
        with pytest.raises(RecorderError, match="--all"):
            export_lerobot(ds, tmp_path / "a")
        used = tmp_path / "used"
        used.mkdir()
        (used / "keep.txt").write_text("mine")
        with pytest.raises(RecorderError, match="not empty"):
            export_lerobot(ds, used, ExportConfig(labels=("unlabelled",)))
    with pytest.raises(ValueError, match="'gif'"):
        ExportConfig(views=("gif",))
    with pytest.raises(ValueError, match="fps 29.97; accepted: a whole number"):
        ExportConfig(fps=29.97)


def _first_slave_position(path: Path) -> list[float]:
    """Decoded with the schema stored in the file, as Foxglove does (not the project's codec)."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, _, msg in reader.iter_messages(topics=["/slave/joint_states"]):
            fds = FileDescriptorSet.FromString(schema.data)
            pool = descriptor_pool.DescriptorPool()
            for fd in fds.file:
                pool.Add(fd)
            cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
            joints = cls.FromString(msg.data).joints
            return [j.position for j in joints[:7]]
    raise AssertionError("no slave state")


def test_exported_frames_start_at_the_first_recorded_state_with_stats_and_plain_h264(
    root: Path, tmp_path: Path
) -> None:
    ms = 1_000_000
    img = np.zeros((48, 64, 3), np.uint8)
    with Recorder.create(root) as rec:  # as the studio records: the first state comes at 1 ms
        rec.begin_episode(example_meta())
        rec.add_camera_frames(0, rgb=img)
        for tick in range(1, 600):
            q = np.array([0.1, -0.4, 0.0, -2.2, 0.0, 1.9, 0.8]) + tick * 1e-4
            rec.add_slave_state(tick * ms, q, np.zeros(7), np.zeros(7), 0.04)
            if tick % 33 == 0:
                rec.add_camera_frames(tick * ms, rgb=img + tick % 200)
        ep = rec.save_episode()
    out = tmp_path / "out"
    with Dataset.open(root) as ds:
        ds.label(ep.episode_id, success=True)
        export_lerobot(ds, out, ExportConfig(fps=30, views=("rgb",)))
    table = pq.read_table(out / "data/chunk-000/episode_000000.parquet")
    state = np.array(table.column("observation.state").to_pylist())
    np.testing.assert_allclose(state[0, :7], _first_slave_position(ep.path), atol=1e-6)
    assert state[:, 3].max() < -2.0  # joint4 never reads as 0 (outside the Panda's limits)

    stats = json.loads((out / "meta" / "stats.json").read_text())
    s = stats["observation.state"]  # against the rows themselves
    np.testing.assert_allclose(s["mean"], state.mean(0), rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(s["std"], state.std(0), rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(s["max"], state.max(0), atol=1e-6)
    assert s["count"] == [len(state)] and len(stats["observation.images.rgb"]["mean"]) == 3

    with av.open(str(out / "videos/chunk-000/observation.images.rgb/episode_000000.mp4")) as c:
        stream = c.streams.video[0]
        assert not stream.codec_context.has_b_frames  # no reordering signalled
        packets = [p for p in c.demux(stream) if p.size]
        assert all(p.pts == p.dts for p in packets) and packets[0].dts == 0


def test_v3_export_concatenates_episodes_and_says_where_each_one_is(
    root: Path, tmp_path: Path, make_episode: MakeEpisode
) -> None:
    """Checked as LeRobot v3.0 reads it: episode rows -> data rows and video time ranges."""
    from recorder.export.lerobot_v3 import export_lerobot_v3

    ok1 = make_episode(1.0, prompt="pick up the hot cup")
    bad = make_episode(0.4)
    ok2 = make_episode(1.0, prompt="put the cold can away")
    out = tmp_path / "v3"
    with Dataset.open(root) as ds:
        ds.label(ok1.episode_id, success=True)
        ds.label(bad.episode_id, success=False)
        ds.label(ok2.episode_id, success=True)
        ds.trim(ok2.episode_id, 0.5, None)  # its first frame differs from ok1's
        summary = export_lerobot_v3(ds, out, ExportConfig(fps=10))
    info = json.loads((out / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 10
    assert info["total_episodes"] == summary.episodes == 2 and info["total_tasks"] == 2
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"

    episodes = pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    data = pq.read_table(out / "data/chunk-000/file-000.parquet")
    assert [e["length"] for e in episodes] == [10, 5]  # 0.0 .. 0.9 s; 0.5 .. 0.9 s (trim)
    assert data.num_rows == info["total_frames"] == 15
    assert data.column("index").to_pylist() == list(range(15))
    tasks = pq.read_table(out / "meta/tasks.parquet")
    assert json.loads(tasks.schema.metadata[b"pandas"])["index_columns"] == ["__index_level_0__"]
    names = dict(
        zip(
            tasks.column("__index_level_0__").to_pylist(),
            tasks.column("task_index").to_pylist(),
            strict=True,
        )
    )
    for e, mcap in zip(episodes, (ok1.path, ok2.path), strict=True):
        rows = data.slice(e["dataset_from_index"], e["dataset_to_index"] - e["dataset_from_index"])
        assert set(rows.column("episode_index").to_pylist()) == {e["episode_index"]}
        assert set(rows.column("task_index").to_pylist()) == {names[e["tasks"][0]]}
        state = np.array(rows.column("observation.state").to_pylist())
        np.testing.assert_allclose(e["stats/observation.state/mean"], state.mean(0), rtol=1e-5)
        if e["episode_index"] == 0:
            np.testing.assert_allclose(state[0, :7], _first_slave_position(mcap), atol=1e-6)
    for view in ("rgb", "thermal", "depth"):
        key = f"observation.images.{view}"
        with av.open(str(out / f"videos/{key}/chunk-000/file-000.mp4")) as c:
            stream = c.streams.video[0]
            frames = [
                (float(f.pts * stream.time_base), f.to_ndarray(format="rgb24"))
                for f in c.decode(stream)
            ]
        assert len(frames) == 15
        for e in episodes:
            t0, t1 = e[f"videos/{key}/from_timestamp"], e[f"videos/{key}/to_timestamp"]
            inside = [img for t, img in frames if t0 - 1e-4 <= t < t1 - 1e-4]
            assert len(inside) == e["length"]  # the episode's frames are exactly its range
            if view == "rgb":  # and they are the recorded images (H.264 of the JPEG)
                mcap = (ok1, ok2)[e["episode_index"]].path
                start_s = 0.5 * e["episode_index"]
                with EpisodeReader.open(mcap) as r:
                    shot = r.seek(topics.CAMERA_RGB, r.start_ns + int(start_s * 1e9))
                assert shot is not None
                assert np.abs(inside[0].astype(int) - shot.image.astype(int)).mean() < 4.0
    first_of = {
        e["episode_index"]: e["videos/observation.images.rgb/from_timestamp"] for e in episodes
    }
    assert first_of == {0: 0.0, 1: 1.0}
    stats = json.loads((out / "meta/stats.json").read_text())
    assert stats["observation.state"]["count"] == [15] and "q01" in stats["action"]


def test_every_exported_video_stream_decodes_with_no_reordering_signalled(
    root: Path, tmp_path: Path, make_episode: MakeEpisode
) -> None:
    """Both formats, every view: no B-frame reordering (has_b_frames 0, pts = dts from 0), so
    a streaming reader (Rerun's LeRobot loader) takes them without a transcode."""
    from recorder.export.lerobot_v3 import export_lerobot_v3

    episodes = [make_episode(0.6), make_episode(0.4)]
    with Dataset.open(root) as ds:
        for ep in episodes:
            ds.label(ep.episode_id, success=True)
        export_lerobot(ds, tmp_path / "v21", ExportConfig(fps=10))
        export_lerobot_v3(ds, tmp_path / "v30", ExportConfig(fps=10))
    videos = sorted(tmp_path.glob("v*/videos/**/*.mp4"))
    assert len(videos) == 3 * 2 + 3  # v2.1: a file per view and episode; v3.0: one per view
    for mp4 in videos:
        with av.open(str(mp4)) as c:
            stream = c.streams.video[0]
            assert not stream.codec_context.has_b_frames, mp4
            packets = [p for p in c.demux(stream) if p.size]
        assert packets[0].dts == 0 and all(p.pts == p.dts for p in packets), mp4
        n, _, codec = _frames(mp4)
        assert n == len(packets) and codec == "h264", mp4

"""LeRobot v2.1 export: readable parquet and mp4, counts matching info.json, GR00T modality."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import av
import pyarrow.parquet as pq
import pytest

from recorder import Dataset, EpisodeSummary, RecorderError
from recorder.export.lerobot import ExportConfig, export_lerobot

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
        summary = export_lerobot(ds, out, ExportConfig(fps=30.0))
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v2.1" and info["fps"] == 30.0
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
        export_lerobot(ds, tmp_path / "out", ExportConfig(fps=10.0, views=("thermal",)))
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

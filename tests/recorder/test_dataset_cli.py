"""`safenight dataset ...` end to end on a small folder, as a user types it."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from recorder import EpisodeSummary
from studio.cli import main

MakeEpisode = Callable[..., EpisodeSummary]


def _json(capsys: pytest.CaptureFixture[str]) -> dict:  # type: ignore[type-arg]
    return json.loads(capsys.readouterr().out)  # type: ignore[no-any-return]


def test_list_show_label_trim_delete_export(
    root: Path, tmp_path: Path, make_episode: MakeEpisode, capsys: pytest.CaptureFixture[str]
) -> None:
    make_episode(0.6)
    make_episode(0.6, prompt="put the cold can away")
    d = str(root)

    assert main(["dataset", "list", d, "--json"]) == 0
    listed = _json(capsys)
    assert [e["episode_id"] for e in listed["episodes"]] == ["episode_000000", "episode_000001"]
    assert listed["problems"] == []

    assert main(["dataset", "label", d, "1", "--success", "--note", "good"]) == 0
    assert "episode_000001: success (good)" in capsys.readouterr().out
    assert main(["dataset", "label", d, "episode_000000", "--failure"]) == 0
    assert main(["dataset", "trim", d, "1", "--start", "0.1", "--end", "0.5"]) == 0
    capsys.readouterr()

    assert main(["dataset", "show", d, "1", "--json"]) == 0
    shown = _json(capsys)
    assert shown["episode"]["label"] == "success" and shown["episode"]["trim_end_s"] == 0.5
    assert shown["metadata"]["prompt"] == "put the cold can away"
    assert shown["schemas"]["/camera/depth"] == "foxglove.CompressedImage"
    assert main(["dataset", "show", d, "1"]) == 0
    assert "/slave/joint_states" in capsys.readouterr().out

    out = tmp_path / "export"
    assert (
        main(["dataset", "export", d, "--format", "lerobot", "--out", str(out), "--fps", "10"]) == 0
    )
    assert "exported 1 episode(s), 5 frames at 10 fps" in capsys.readouterr().out
    assert pq.read_table(out / "data/chunk-000/episode_000000.parquet").num_rows == 5

    assert main(["dataset", "delete", d, "0"]) == 0
    assert "trash" in capsys.readouterr().out
    assert main(["dataset", "list", d]) == 0
    text = capsys.readouterr().out
    assert "episode_000001" in text and "episode_000000" not in text

    assert main(["dataset", "check", d, "--rebuild", "--json"]) == 0
    report = _json(capsys)
    assert report["rebuilt_rows"] == 1 and report["files"][0]["status"] == "ok"


def test_user_errors_print_one_line_and_exit_2(
    root: Path, make_episode: MakeEpisode, capsys: pytest.CaptureFixture[str]
) -> None:
    make_episode(0.2)
    assert main(["dataset", "label", str(root), "42", "--success"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no episode '42'" in err and "episode_000000" in err
    assert main(["dataset", "list", str(root / "nope")]) == 2
    assert "no dataset folder" in capsys.readouterr().err
    assert main(["dataset", "export", str(root), "--format", "lerobot", "--out", "x"]) == 2
    assert "--success" in capsys.readouterr().err


def _other_programs_files(root: Path) -> dict[str, bytes]:
    """A Foxglove-schema recording written by foxglove-sdk, and one with a schema nobody knows."""
    import foxglove
    from foxglove import messages
    from mcap.writer import Writer

    root.mkdir(parents=True, exist_ok=True)
    sdk = foxglove.open_mcap(str(root / "bench_cam.mcap"))
    for i in range(5):
        image = messages.CompressedImage(frame_id="cam", format="jpeg", data=bytes([255, 216, i]))
        foxglove.log("/camera", image, log_time=1_797_000_000_000_000_000 + i * 10**8)
    sdk.close()
    with open(root / "drive.mcap", "wb") as f:
        w = Writer(f)
        w.start()
        cid = w.register_channel(
            "/imu", "json", w.register_schema("sensor.Imu", "jsonschema", b"{}")
        )
        for i in range(20):
            w.add_message(cid, i * 10**7, b'{"ax": 0}', i * 10**7)
        w.finish()
    return {name: (root / name).read_bytes() for name in ("bench_cam.mcap", "drive.mcap")}


def test_other_programs_mcap_files_are_explained_in_one_line_and_left_alone(
    root: Path, make_episode: MakeEpisode, capsys: pytest.CaptureFixture[str]
) -> None:
    make_episode(0.3)
    before = _other_programs_files(root)
    d = str(root)

    assert main(["dataset", "list", d]) == 0
    out = capsys.readouterr()
    lines = {line.split(":")[0]: line for line in out.out.splitlines() if ".mcap:" in line}
    assert set(lines) == {"bench_cam.mcap", "drive.mcap"}
    assert "not a Safe-Night episode" in lines["bench_cam.mcap"]
    assert "decodes: /camera" in lines["bench_cam.mcap"]  # foxglove.CompressedImage
    assert "not decoded: /imu (sensor.Imu)" in lines["drive.mcap"]
    assert "need attention" not in out.err  # nothing is broken

    assert main(["dataset", "list", d, "--json"]) == 0
    listed = _json(capsys)
    assert [e["episode_id"] for e in listed["episodes"]] == ["episode_000000"]
    assert {f["file"] for f in listed["foreign"]} == set(before) and listed["problems"] == []

    assert main(["dataset", "show", d, "bench_cam"]) == 0
    shown = capsys.readouterr().out
    assert shown.startswith("bench_cam.mcap: not a Safe-Night episode")
    assert "foxglove.CompressedImage" in shown
    assert main(["dataset", "show", d, "drive.mcap", "--json"]) == 0
    assert _json(capsys)["schemas"] == {"/imu": "sensor.Imu"}

    assert main(["dataset", "check", d, "--repair", "--rebuild"]) == 0  # exit 0: nothing broken
    assert "foreign" in capsys.readouterr().out
    after = {p.name: p.read_bytes() for p in root.iterdir() if p.suffix == ".mcap"}
    assert {k: after[k] for k in before} == before  # untouched, never renamed or catalogued
    assert main(["dataset", "list", d, "--json"]) == 0
    assert [e["episode_id"] for e in _json(capsys)["episodes"]] == ["episode_000000"]

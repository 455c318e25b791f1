"""`dataset check` on damaged folders: clear messages, no crash, repair never deletes."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest
from mcap.writer import Writer

from recorder import Dataset, EpisodeReader, EpisodeSummary
from recorder.errors import EpisodeFileError
from studio.cli import main

MakeEpisode = Callable[..., EpisodeSummary]


def _damage(root: Path, make_episode: MakeEpisode) -> dict[str, Path]:
    good = make_episode(1.0)
    truncated = make_episode(1.0)
    data = truncated.path.read_bytes()
    truncated.path.write_bytes(data[: int(len(data) * 0.7)])
    empty = root / "episode_000010.mcap"
    empty.write_bytes(b"")
    text = root / "episode_000011.mcap"
    text.write_text("this is a CSV export, not a recording\n")
    alien = root / "episode_000012.mcap"
    with open(alien, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("acme.LidarSweep", "jsonschema", b"{}")
        cid = w.register_channel("/lidar", "json", sid)
        w.add_message(cid, 0, b"{}", 0)
        w.finish()
    return {
        "good": good.path,
        "truncated": truncated.path,
        "empty": empty,
        "text": text,
        "alien": alien,
    }


def test_check_gives_each_damaged_file_a_clear_message(
    root: Path, make_episode: MakeEpisode
) -> None:
    files = _damage(root, make_episode)
    with Dataset.open(root) as ds:
        found = {f.path.name: f for f in ds.check()}
    assert found[files["good"].name].status == "ok"
    assert "truncated" in found[files["truncated"].name].message
    assert found[files["truncated"].name].repairable
    assert "empty file (0 bytes)" in found[files["empty"].name].message
    assert "not an MCAP file" in found[files["text"].name].message
    alien = found[files["alien"].name]  # sound, but another program's: explained, not a problem
    assert alien.status == "foreign" and "not a Safe-Night episode" in alien.message
    assert "not decoded: /lidar (acme.LidarSweep)" in alien.message
    assert "/slave/joint_states" in alien.message  # says what the studio needs
    assert not any(found[files[k].name].repairable for k in ("empty", "text", "alien"))


def test_cli_check_reports_and_list_does_not_crash(
    root: Path, make_episode: MakeEpisode, capsys: pytest.CaptureFixture[str]
) -> None:
    files = _damage(root, make_episode)
    assert main(["dataset", "check", str(root)]) == 1
    out = capsys.readouterr().out
    for key in ("truncated", "empty", "text"):
        assert f"{files[key].name}: problem:" in out
    assert f"{files['alien'].name}: foreign: not a Safe-Night episode" in out
    assert main(["dataset", "list", str(root)]) == 0
    captured = capsys.readouterr()
    assert files["good"].stem in captured.out
    assert "3 file(s) need attention" in captured.err


def test_reader_refuses_a_damaged_file_with_the_reason(
    root: Path, make_episode: MakeEpisode
) -> None:
    files = _damage(root, make_episode)
    with pytest.raises(EpisodeFileError, match="not an MCAP file"):
        EpisodeReader.open(files["text"])
    with pytest.raises(EpisodeFileError, match="truncated"):
        EpisodeReader.open(files["truncated"])


def test_repair_recovers_a_truncated_file_and_deletes_nothing(
    root: Path, make_episode: MakeEpisode
) -> None:
    files = _damage(root, make_episode)
    before = {p.name for p in root.iterdir() if p.suffix == ".mcap"}
    with Dataset.open(root) as ds:
        (rec,) = ds.repair()
        assert rec.source == files["truncated"] and rec.path == files["truncated"]
        assert 0 < rec.recovered_s < 1.0
        row = ds.catalog.get(files["truncated"].stem)
        assert row.recovered and 0 < row.duration_s < 1.0
    assert (root / "damaged" / files["truncated"].name).exists()
    assert before <= {p.name for p in root.iterdir() if p.suffix == ".mcap"}
    for key in ("empty", "text", "alien"):
        assert files[key].exists()  # not repairable: left exactly where they were

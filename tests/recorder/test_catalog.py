"""The SQLite catalog: rows, labels in sidecars, rebuild, two processes, trash."""

from __future__ import annotations

import os
import sqlite3
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from recorder import CatalogError, Dataset, EpisodeSummary, Recorder, topics
from recorder.synthetic import example_meta, feed_episode

MakeEpisode = Callable[..., EpisodeSummary]
REPO = Path(__file__).resolve().parents[2]


def test_saving_an_episode_adds_a_catalog_row(root: Path, make_episode: MakeEpisode) -> None:
    ep = make_episode(1.0, prompt="put the cold can on the left")
    with Dataset.open(root) as ds:
        row = ds.catalog.get(ep.episode_id)
    assert row.path == "episode_000000.mcap" and row.scenario == "hot_cold"
    assert row.prompt == "put the cold can on the left" and row.operator == "scripted"
    assert row.label == "unlabelled" and not row.recovered
    assert row.duration_s == pytest.approx(0.999)
    assert row.messages[topics.MASTER_JOINT_STATES] == 500
    assert row.messages[topics.CAMERA_THERMAL] == 30


def test_labels_and_trims_survive_a_catalog_rebuild(root: Path, make_episode: MakeEpisode) -> None:
    a, b, c = make_episode(0.5), make_episode(0.5), make_episode(0.5)
    with Dataset.open(root) as ds:
        ds.label(a.episode_id, success=True, note="clean grasp")
        ds.label(b.episode_id, success=False)
        ds.trim(a.episode_id, 0.1, 0.4)
    for name in os.listdir(root):
        if name.startswith("catalog.db"):
            os.remove(root / name)  # the catalog is lost entirely
    with Dataset.open(root) as ds:
        n, problems = ds.rebuild()
        rows = {r.episode_id: r for r in ds.episodes()[0]}
    assert n == 3 and problems == []
    assert rows[a.episode_id].label == "success" and rows[a.episode_id].note == "clean grasp"
    assert (rows[a.episode_id].trim_start_s, rows[a.episode_id].trim_end_s) == (0.1, 0.4)
    assert rows[b.episode_id].label == "failure"
    assert rows[c.episode_id].label == "unlabelled"


def test_text_with_quotes_is_stored_as_is(root: Path, make_episode: MakeEpisode) -> None:
    evil = "it's \"fine\"'); DROP TABLE episodes; --"
    ep = make_episode(0.2, prompt=evil)
    with Dataset.open(root) as ds:
        ds.label(ep.episode_id, success=True, note=evil)
        row = ds.catalog.get(ep.episode_id)
    assert row.prompt == evil and row.note == evil


def test_catalog_uses_wal_and_two_processes_can_write_at_once(
    root: Path, make_episode: MakeEpisode
) -> None:
    eps = [make_episode(0.2) for _ in range(3)]
    code = (
        "import sys\nfrom recorder import Dataset\n"
        "with Dataset.open(sys.argv[1]) as ds:\n"
        "    for i in range(60):\n"
        "        ds.label(sys.argv[2], success=i % 2 == 0, note=f'child {i}')\n"
    )
    child = subprocess.Popen(
        [sys.executable, "-c", code, str(root), eps[0].episode_id],
        cwd=REPO,
        env={**os.environ, "PYTHONPATH": str(REPO)},
        stderr=subprocess.PIPE,
        text=True,
    )
    with Dataset.open(root) as ds:
        for i in range(60):
            ds.label(eps[1].episode_id, success=True, note=f"parent {i}")
            ds.catalog.index_file(ds.path(ds.catalog.get(eps[2].episode_id)))
    _, err = child.communicate(timeout=60)
    assert child.returncode == 0, err
    with Dataset.open(root) as ds:
        assert ds.catalog.get(eps[0].episode_id).note == "child 59"
        assert ds.catalog.get(eps[1].episode_id).note == "parent 59"
    mode = sqlite3.connect(root / "catalog.db").execute("PRAGMA journal_mode").fetchone()[0]
    assert mode == "wal"


def test_delete_moves_the_episode_and_its_labels_to_trash(
    root: Path, make_episode: MakeEpisode
) -> None:
    ep = make_episode(0.2)
    with Dataset.open(root) as ds:
        ds.label(ep.episode_id, success=True)
        moved = ds.delete(ep.episode_id)
        assert ds.episodes()[0] == []
        with pytest.raises(CatalogError, match="no episode"):
            ds.catalog.get(ep.episode_id)
    assert moved == root / "trash" / "episode_000000.mcap" and moved.exists()
    assert (root / "trash" / "episode_000000.labels.json").exists()


def test_new_episodes_never_reuse_a_name(root: Path, make_episode: MakeEpisode) -> None:
    first = make_episode(0.1)
    with Dataset.open(root) as ds:
        ds.delete(first.episode_id)
    second, third = make_episode(0.1), make_episode(0.1)
    assert (second.episode_id, third.episode_id) == ("episode_000001", "episode_000002")


def test_unknown_episode_lists_what_exists(root: Path, make_episode: MakeEpisode) -> None:
    make_episode(0.1)
    with Dataset.open(root) as ds, pytest.raises(CatalogError, match="episode_000000"):
        ds.label("episode_000042", success=True)


def test_bad_label_and_trim_values_are_refused(root: Path, make_episode: MakeEpisode) -> None:
    ep = make_episode(0.5)
    with Dataset.open(root) as ds:
        with pytest.raises(ValueError, match="must be after trim start"):
            ds.trim(ep.episode_id, 0.4, 0.2)
        with pytest.raises(CatalogError, match="past the end"):
            ds.trim(ep.episode_id, 3.0, None)
        with pytest.raises(CatalogError, match="trim end 99999.0 s is past the end"):
            ds.trim(ep.episode_id, None, 99999.0)
        for bad in (float("nan"), float("inf"), -1.0):
            with pytest.raises(CatalogError, match="accepted: 0 <= start < end <= duration"):
                ds.trim(ep.episode_id, bad, None)
        assert ds.catalog.get(ep.episode_id).trim_end_s is None  # nothing was written
        with pytest.raises(ValueError, match="'maybe'"):
            ds.catalog.set_label(ep.episode_id, "maybe")


def test_an_edited_prompt_survives_a_rebuild_and_leaves_the_recording_untouched(
    root: Path, make_episode: MakeEpisode
) -> None:
    ep = make_episode(0.5, prompt="pick up the hot bottle")
    with Dataset.open(root) as ds:
        mcap = ds.path(ds.catalog.get(ep.episode_id))
        before = mcap.read_bytes()
        ds.label(ep.episode_id, success=True, note="ok")
        row = ds.set_prompt(ep.episode_id, "  pick up the cold bottle ")
        assert row.prompt == "pick up the cold bottle" and row.label == "success"
        ds.trim(ep.episode_id, 0.1, None)  # a later label edit keeps the edited prompt
        assert ds.catalog.get(ep.episode_id).prompt == "pick up the cold bottle"
        for bad in ("", "two\nlines", "x" * 201):
            with pytest.raises(CatalogError, match="accepted: one line"):
                ds.set_prompt(ep.episode_id, bad)
    assert mcap.read_bytes() == before  # the recorded prompt stays in the file
    for name in os.listdir(root):
        if name.startswith("catalog.db"):
            os.remove(root / name)
    with Dataset.open(root) as ds:
        ds.rebuild()
        row = ds.catalog.get(ep.episode_id)
    assert row.prompt == "pick up the cold bottle" and row.note == "ok"


def test_an_episode_recorded_elsewhere_is_adopted_under_a_new_name_with_its_labels(
    root: Path, tmp_path: Path, make_episode: MakeEpisode
) -> None:
    from mcap.reader import make_reader

    from recorder import RecorderError, sidecar
    from recorder.files import sidecar_path

    make_episode(seed=1)  # episode_000000 already here, and must stay as it is
    before = (root / "episode_000000.mcap").read_bytes()
    elsewhere = tmp_path / "node"
    with Recorder.create(elsewhere) as rec:  # another node's own folder
        rec.begin_episode(example_meta(seed=2))
        feed_episode(rec, 0.3, image_size=(48, 64))
        summary = rec.save_episode()
        rec.catalog.set_label(summary.episode_id, "success", note="auto")
    data = summary.path.read_bytes()
    with Dataset.open(root) as ds:
        row = ds.adopt(data, sidecar.read(summary.path))
        assert (row.episode_id, row.seed, row.label, row.note) == (
            "episode_000001",
            2,
            "success",
            "auto",
        )
        assert (root / "episode_000000.mcap").read_bytes() == before
        with (root / "episode_000001.mcap").open("rb") as f:  # the file its users' reader reads
            topics_seen = {c.topic for _, c, _ in make_reader(f).iter_messages()}
        assert "/slave/joint_commands" in topics_seen and sidecar_path(root / row.path).exists()

        with pytest.raises(RecorderError, match="not a whole Safe-Night episode"):
            ds.adopt(data[: len(data) // 2])  # cut short in transit
        assert sorted(p.name for p in root.glob("*.mcap*")) == [
            "episode_000000.mcap",
            "episode_000001.mcap",
        ]  # nothing half-written is left behind
        assert [r.episode_id for r in ds.catalog.rows()] == ["episode_000000", "episode_000001"]

"""A task done with the keyboard alone, through a real page: the studio on hot_cold in its own
process, Chromium, and the bench's scripted person (`studio.bench.teleop_ui`), which acts only
through key presses and form fields. Checked twice: the catalog's label (the scenario's own
predicate when recording stopped), and, independently of it, the prompted bottle's height in
the episode's /tf as a viewer reads the file (the mcap library and Foxglove's published
FrameTransforms schema)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from mcap.reader import make_reader

from recorder import Dataset
from studio.bench.teleop_ui import KeyboardPerson, episode

from .conftest import Studio

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def studio(workdir: Path) -> Iterator[Studio]:
    s = Studio(workdir / "data", scenario="hot_cold")
    yield s
    s.stop()


@pytest.fixture
def page(browser: object, studio: Studio) -> Iterator[object]:
    pg = browser.new_page()  # type: ignore[attr-defined]
    # short: the camera panes stay below the fold and do not stream (the person reads the
    # status bar), which spares the machine the suite shares
    pg.set_viewport_size({"width": 1400, "height": 700})
    pg.set_default_timeout(120_000)
    try:
        pg.goto(studio.page_url)
        pg.get_by_text("sim t").first.wait_for()
        yield pg
    finally:
        pg.close()  # a page left open keeps control


def test_a_grasp_and_lift_by_keyboard_lands_in_the_catalog_as_a_success(
    page: object, studio: Studio
) -> None:
    person = KeyboardPerson(page)
    person.prepare()
    run = episode(person, studio.data, seed=1000)
    with Dataset.open(studio.data / "episodes") as ds:
        rows, _ = ds.episodes()
    (row,) = rows
    assert run["success"] and row.label == "success", (run, row)
    assert row.operator == "operator" and row.scenario == "hot_cold"
    assert "success predicate" in row.note
    bottle = "hot_bottle" if "hot" in row.prompt else "cold_bottle"
    z = _heights(studio.data / "episodes" / row.path, f"object/{bottle}")
    assert len(z) > 10 and z[-1] - z[0] > 0.05, (z[0], max(z), z[-1])  # lifted, and held
    m = row.messages  # the native rates on one clock: master 500 Hz, slave 1 kHz
    assert m["/slave/joint_commands"] == m["/slave/joint_states"] == 2 * m["/master/joint_states"]
    assert m["/master/joint_states"] == pytest.approx(500 * row.duration_s, abs=2)


def _heights(path: Path, frame: str) -> list[float]:
    """z [m] of `frame` in every /tf message of the MCAP file that carries it."""
    out = []
    with open(path, "rb") as f:
        for _, _, msg in make_reader(f).iter_messages(topics=["/tf"]):
            for tf in FrameTransforms.FromString(msg.data).transforms:
                if tf.child_frame_id == frame:
                    out.append(tf.translation.z)
    return out

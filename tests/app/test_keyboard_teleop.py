"""A task done with the keyboard alone, through a real page: the studio on hot_cold in its own
process, Chromium, and the bench's scripted person (`studio.bench.teleop_ui`), which acts only
through key presses and form fields. The oracle is the catalog the recorder wrote, read back
from disk, and the bottle's height the scenario's own predicate measured when recording
stopped."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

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
        pg.goto(studio.url)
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
    m = row.messages  # the native rates on one clock: master 500 Hz, slave 1 kHz
    assert m["/slave/joint_commands"] == m["/slave/joint_states"] == 2 * m["/master/joint_states"]
    assert m["/master/joint_states"] == pytest.approx(500 * row.duration_s, abs=2)

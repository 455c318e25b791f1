"""The Dataset tab's review keys in a real browser: S / F label the reviewed episode, the
buttons show which label is set, N / P move through the episodes. Checked in the catalog."""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from recorder import Dataset

from .conftest import Studio

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def studio(workdir: Path) -> Iterator[Studio]:
    d = workdir / "data"
    subprocess.run(
        [sys.executable, "-m", "studio.cli", "collect", "--scenario", "mirror"]
        + ["--episodes", "2", "--no-sensors", "--out", str(d / "episodes"), "--json"],
        check=True,
        capture_output=True,
    )
    s = Studio(d)
    yield s
    s.stop()


def _buttons(page: object) -> list[str]:
    texts = page.locator("button").all_inner_texts()  # type: ignore[attr-defined]
    return [t for t in texts if t.startswith(("Success", "Failure"))]


def _until(check, what: str, timeout_s: float = 60) -> None:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout_s
    while not check():
        assert time.monotonic() < deadline, what
        time.sleep(0.2)


def test_review_keys_label_and_move_through_the_episodes(browser: object, studio: Studio) -> None:
    page = browser.new_page()  # type: ignore[attr-defined]
    page.set_default_timeout(90_000)
    page.goto(studio.url)
    page.get_by_text("sim t").first.wait_for()
    page.get_by_role("tab", name="Dataset").click()
    page.get_by_label("Episode").first.click()
    page.get_by_role("option", name="episode_000000", exact=True).click()
    _until(lambda: "episode_000000 · " in page.inner_text("body"), "the episode did not load")
    root = studio.data / "episodes"
    page.get_by_text("episode_000000 · ").first.click()  # out of the dropdown: keys reach the page

    page.keyboard.press("F")
    _until(lambda: Dataset.open(root).catalog.get("episode_000000").label == "failure", "F")
    _until(lambda: _buttons(page) == ["Success (S)", "Failure (F) ✓"], str(_buttons(page)))
    page.keyboard.press("S")
    _until(lambda: Dataset.open(root).catalog.get("episode_000000").label == "success", "S")
    _until(lambda: _buttons(page) == ["Success (S) ✓", "Failure (F)"], str(_buttons(page)))

    page.keyboard.press("N")
    _until(lambda: "episode_000001 · " in page.inner_text("body"), "N")
    page.keyboard.press("P")
    _until(lambda: "episode_000000 · " in page.inner_text("body"), "P")
    page.close()

"""The Dataset tab's review in a real browser: S / F label the reviewed episode, the buttons
show which label is set, N / P move through the episodes (checked in the catalog); the timeline
plots hold the file's joints and actions (checked against the file read with the mcap library
and the Foxglove schemas, not the studio's reader); playback at 2x moves the scrubber twice as
fast as at 1x (by the scrubber values the page received, with the send times the server
stamped on them); a bottle knocked over while recording lies in the 3D review at the end (the
pose the page received, against the physics at the end of the recording)."""

from __future__ import annotations

import re
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import msgspec
import mujoco
import numpy as np
import pytest
import zstandard
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from google.protobuf import descriptor_pool, message_factory
from google.protobuf.descriptor_pb2 import FileDescriptorSet
from mcap.reader import make_reader

from recorder import Dataset, Recorder
from studio.sim.scene import World, WorldConfig
from studio.sim.sensors import SensorRig
from studio.teleop.episode import episode_meta
from studio.teleop.session import TeleopSession
from studio.teleop.sink import offer_episode_start

from .conftest import Studio, text_input

pytestmark = pytest.mark.slow
TIPPED_S = 8.0  # long enough to measure 1x and then 2x playback without wrapping
BOTTLE_HALF_LENGTH_M, BOTTLE_RADIUS_M = 0.095, 0.031  # the hot/cold bottles' cylinders


def _record_tipped_bottle(root: Path) -> np.ndarray:
    """A hot/cold episode in which the cold bottle is knocked over at 1 s; returns the bottle's
    world quaternion (wxyz) when the recording ended, from the physics."""
    world = World(WorldConfig("hot_cold", seed=5, prompt="Pick the hot water bottle"))
    m, d = world.model, world.data
    body = m.body("cold_bottle").id
    adr, dof = int(m.jnt_qposadr[m.body_jntadr[body]]), int(m.body_dofadr[body])
    rig = SensorRig(world)
    try:
        with Recorder.create(root) as rec:
            rec.begin_episode(episode_meta(world, operator="test"))
            offer_episode_start(rec, world, rig.cameras())
            session = TeleopSession(world, sink=rec, sensors=rig)
            for step in range(int(TIPPED_S * 1000)):
                if step == 1000:  # on its side (90 deg about x) on the table, 1 mm above it
                    d.qpos[adr + 3 : adr + 7] = (np.cos(np.pi / 4), np.sin(np.pi / 4), 0, 0)
                    d.qpos[adr + 2] -= BOTTLE_HALF_LENGTH_M - BOTTLE_RADIUS_M - 0.001
                    d.qvel[dof : dof + 6] = 0.0
                    mujoco.mj_forward(m, d)
                session.step()
            session.finish()
            rec.save_episode()
    finally:
        rig.close()
    return d.xquat[body].copy()


@pytest.fixture(scope="module")
def tipped(workdir: Path) -> dict[str, object]:
    d = workdir / "data"
    subprocess.run(
        [sys.executable, "-m", "studio.cli", "collect", "--scenario", "mirror"]
        + ["--episodes", "2", "--no-sensors", "--out", str(d / "episodes"), "--json"],
        check=True,
        capture_output=True,
    )
    quat = _record_tipped_bottle(d / "episodes")
    return {"data": d, "quat": quat, "id": "episode_000002"}


@pytest.fixture(scope="module")
def studio(tipped: dict[str, object]) -> Iterator[Studio]:
    s = Studio(tipped["data"])  # type: ignore[arg-type]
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


def test_review_keys_label_and_move_through_the_episodes(page: Any, studio: Studio) -> None:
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


CHARTS = """() => Object.fromEntries(Object.values(window.__viserTestpoints?.uplots || {}).map(
  u => [u.chart.root.querySelector('.u-title')?.innerText || '',
        u.chart.data.map(c => Array.from(c, v => Number.isFinite(v) ? v : null))]))"""


def _file_series(path: Path) -> tuple[int, dict[str, list[tuple[int, object]]]]:
    """The file's first log time and its slave states and actions, read with the mcap library
    and protobuf (the oracle: none of the studio's reader)."""
    out: dict[str, list[tuple[int, object]]] = {"/slave/joint_states": [], "/action": []}
    with open(path, "rb") as f:
        reader = make_reader(f)
        start = reader.get_summary().statistics.message_start_time  # type: ignore[union-attr]
        for schema, ch, msg in reader.iter_messages(topics=list(out)):
            if ch.topic == "/action":  # by reflection from the file's own schema, as a viewer
                pool = descriptor_pool.DescriptorPool()
                for fd in FileDescriptorSet.FromString(schema.data).file:
                    pool.Add(fd)
                cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
                a = cls.FromString(msg.data)
                out[ch.topic].append((msg.log_time, [*a.translation, *a.rotation]))
            else:
                js = JointStates.FromString(msg.data)
                out[ch.topic].append((msg.log_time, [j.position for j in js.joints[:7]]))
    return start, out


def _held(series: list[tuple[int, object]], t_ns: float) -> np.ndarray:
    """The latest value at or before t_ns (the first before the first message)."""
    times = [t for t, _ in series]
    i = max(int(np.searchsorted(times, t_ns, side="right")) - 1, 0)
    return np.asarray(series[i][1], dtype=float)


@pytest.fixture
def page(browser: object, studio: Studio) -> Iterator[Any]:
    """A fresh page, closed after the test whatever happens: a page left open would keep
    control, and the next test's page would only watch (its changes put back)."""
    pg = browser.new_page()  # type: ignore[attr-defined]
    try:
        pg.set_default_timeout(90_000)
        pg.goto(studio.page_url)
        pg.get_by_text("sim t").first.wait_for()
        yield pg
    finally:
        pg.close()


def _review(page: object, episode: str) -> None:
    page.get_by_role("tab", name="Dataset").click()  # type: ignore[attr-defined]
    page.get_by_label("Episode").first.click()  # type: ignore[attr-defined]
    page.get_by_role("option", name=episode, exact=True).click()  # type: ignore[attr-defined]
    _until(lambda: f"{episode} · " in page.inner_text("body"), f"{episode} did not load")  # type: ignore[attr-defined]


def test_the_timeline_plots_the_files_joints_and_actions(page: Any, studio: Studio) -> None:
    path = studio.data / "episodes" / "episode_000001.mcap"
    start, series = _file_series(path)
    duration_s = (max(t for t, _ in series["/slave/joint_states"]) - start) / 1e9
    _review(page, "episode_000001")

    def joints_chart() -> list[list[float | None]] | None:
        charts = page.evaluate(CHARTS)
        chart = next((v for k, v in charts.items() if k.startswith("Joints")), None)
        return chart if chart and chart[0] and chart[0][-1] > 0.9 * duration_s else None

    _until(lambda: joints_chart() is not None, "the joints chart did not get the episode")
    charts = page.evaluate(CHARTS)
    joints = next(v for k, v in charts.items() if k.startswith("Joints"))
    action = next(v for k, v in charts.items() if k.startswith("Action"))
    x = np.array(joints[0])
    assert len(x) > 100 and abs(x[-1] - duration_s) < 0.01
    q = np.array(joints[1:8], dtype=float).T  # measured, degrees of freedom in columns
    truth = np.array([_held(series["/slave/joint_states"], start + t * 1e9) for t in x])
    # the chart holds every k-th 1 kHz state (k = 2 here): off by at most k ms of motion
    assert np.abs(q - truth).max() < 0.01, np.abs(q - truth).max()
    assert np.ptp(q, axis=0).max() > 0.1  # the arm moved: the chart is not flat
    a = np.array(action[1:7], dtype=float).T
    a_true = np.array([_held(series["/action"], start + t * 1e9) for t in np.array(action[0])])
    np.testing.assert_allclose(a[:, :3], a_true[:, :3] * 1e3, atol=1e-6)  # [mm]
    np.testing.assert_allclose(a[:, 3:], np.degrees(a_true[:, 3:]), atol=1e-6)  # [deg]


# Every value the page shows on the scrubber, with the page's clock when it showed it (a
# MutationObserver: on a loaded machine the page lags, and timing it from here would add the
# round trips of each read to the times).
def _time_id(page: Any) -> str:
    """The id of the Dataset tab's Time [s] slider (the page has other sliders: the joints)."""
    label = page.locator("label").filter(has_text=re.compile(r"^Time \[s\]$")).first
    return str(label.get_attribute("for"))


def _time_slider(page: Any) -> Any:
    return page.locator(f'[id="{_time_id(page)}"] [role=slider]').first


def _gui_updates(frame: bytes) -> tuple[float, list[dict[str, Any]]]:
    """One websocket frame as the page received it, decoded by viser's wire format (16 bytes of
    sizes, zstd-compressed msgpack, then binary buffers): the server's send time (its
    `time.perf_counter()`) and the GUI updates in it."""
    size = int.from_bytes(frame[8:16], "little")
    body = msgspec.msgpack.decode(zstandard.ZstdDecompressor().decompress(frame[16 : 16 + size]))
    updates = [m for m in body["messages"] if m.get("type") == "GuiUpdateMessage"]
    return float(body["timestampSec"]), updates


def _slope(received: list[tuple[float, float]], t0: float, t1: float) -> float:
    """Episode seconds per second of the scrubber values the page received with send times in
    [t0, t1], end to end (the server stamps each frame with its clock, the same monotonic clock
    as this process's `perf_counter`, so a page that renders in bursts on a loaded machine does
    not blur the pace)."""
    pts = np.array([p for p in received if t0 <= p[0] <= t1])
    back = np.flatnonzero(np.diff(pts[:, 1]) < 0) if len(pts) else []
    if len(back):  # playback loops at the episode's end: keep what came before
        pts = pts[: back[0] + 1]
    assert len(pts) >= 3, f"the page received {len(pts)} scrubber values in {t1 - t0:.1f} s"
    return float((pts[-1, 1] - pts[0, 1]) / (pts[-1, 0] - pts[0, 0]))


def _stop_playing(page: Any) -> None:
    page.get_by_role("checkbox", name="Play").uncheck()  # a no-op when not playing


def test_playback_at_2x_moves_the_scrubber_twice_as_fast(
    browser: Any, studio: Studio, tipped: dict[str, object]
) -> None:
    frames: list[bytes] = []
    page = browser.new_page()
    page.on("websocket", lambda ws: ws.on("framereceived", frames.append))
    try:
        page.set_default_timeout(90_000)
        page.goto(studio.page_url)
        page.get_by_text("sim t").first.wait_for()
        _review(page, str(tipped["id"]))
        slider, uuid = _time_slider(page), _time_id(page)
        play = page.get_by_role("checkbox", name="Play")

        def window(seconds: float) -> tuple[float, float]:
            """Play from the start for `seconds` (each window from 0, so that a slow server
            never reaches the episode's end and loops); the scrubber shown must move."""
            slider.focus()
            page.keyboard.press("Home")
            _until(lambda: float(slider.get_attribute("aria-valuenow")) == 0, "Home")
            play.check()
            _until(lambda: float(slider.get_attribute("aria-valuenow")) > 0, "play")
            t0 = time.perf_counter()
            page.wait_for_timeout(seconds * 1000)  # Playwright takes the page's frames meanwhile
            t1 = time.perf_counter()
            _stop_playing(page)
            return t0, t1

        def received() -> list[tuple[float, float]]:
            out = []
            for frame in frames:
                sent, updates = _gui_updates(frame) if isinstance(frame, bytes) else (0.0, [])
                out += [
                    (sent, float(u["updates"]["value"]))
                    for u in updates
                    if u.get("uuid") == uuid and "value" in u.get("updates", {})
                ]
            return out

        a0, a1 = window(3.0)
        page.get_by_label("Speed").first.click()
        page.get_by_role("option", name="2x", exact=True).click()
        page.wait_for_timeout(500)  # the speed reaches the server before the window starts
        b0, b1 = window(3.0)
        got = received()
        at_1x, at_2x = _slope(got, a0 + 0.3, a1), _slope(got, b0 + 0.3, b1)
    finally:
        page.close()
    # the server paces playback by its clock, at most MAX_PLAY_STEP_S per tick: on a loaded
    # machine 1x falls below real time; a speed left at 1x (ratio ~1), 4x picked for 2x (~4) or
    # a stalled playback still fails
    assert 0.3 < at_1x < 1.3, at_1x
    assert 1.6 < at_2x / at_1x < 2.5, (at_1x, at_2x)


def test_a_bottle_knocked_over_lies_in_the_3d_review_at_the_end(
    page: Any, studio: Studio, tipped: dict[str, object]
) -> None:
    _review(page, str(tipped["id"]))
    _stop_playing(page)  # a playing review would not stay at the end
    world = World(WorldConfig("hot_cold", seed=5, prompt="Pick the hot water bottle"))
    node = f"/review/body{world.model.body('cold_bottle').id}"
    pose = f"() => window.__viserMutable.nodePoseData['{node}']?.wxyz"
    slider = _time_slider(page)

    def scrub(key: str, to_s: float) -> None:  # by keyboard on the scrubber, as a person can
        slider.focus()
        page.keyboard.press(key)  # type: ignore[attr-defined]
        at = lambda: float(slider.get_attribute("aria-valuenow"))  # noqa: E731
        _until(lambda: abs(at() - to_s) < 0.1, f"{key} did not move the scrubber to {to_s} s")

    def axis_z(wxyz: list[float]) -> float:
        """z component of the bottle's own axis in the world: 1 upright, 0 lying."""
        w, x, y, _ = wxyz
        return 1 - 2 * (x * x + y * y)

    scrub("Home", 0.0)
    _until(lambda: abs(axis_z(page.evaluate(pose))) > 0.95, "the bottle does not stand at 0 s")
    scrub("End", TIPPED_S)
    _until(lambda: abs(axis_z(page.evaluate(pose))) < 0.2, "the bottle does not lie at the end")
    end = np.array(page.evaluate(pose))
    truth = np.asarray(tipped["quat"])
    assert min(np.abs(end - truth).max(), np.abs(end + truth).max()) < 0.02, (end, truth)


def test_the_filter_narrows_the_list_and_bulk_labelling_labels_only_what_it_shows(
    page: Any, studio: Studio
) -> None:
    page.get_by_role("tab", name="Dataset").click()
    _until(lambda: "3 of 3 episodes" in page.inner_text("body"), "the list did not show")
    box = text_input(page, "Filter")
    box.fill("MIRROR")  # type: ignore[attr-defined]
    box.press("Enter")  # type: ignore[attr-defined]
    _until(lambda: "2 of 3 episodes" in page.inner_text("body"), "the filter did not narrow")
    page.get_by_label("Episode").first.click()
    options = page.get_by_role("option").all_inner_texts()
    page.keyboard.press("Escape")
    assert options == ["episode_000000", "episode_000001"], options  # the shown ones only
    page.get_by_role("button", name="Label all shown: failure").click()
    page.get_by_role("button", name="Label 2 failure").click()  # the confirmation
    root = studio.data / "episodes"

    def labels() -> dict[str, str]:
        with Dataset.open(root) as ds:
            return {r.episode_id: r.label for r in ds.catalog.rows()}

    _until(lambda: labels()["episode_000001"] == "failure", "bulk labelling did not land")
    got = labels()
    assert got["episode_000000"] == "failure" and got["episode_000002"] != "failure", got
    box.fill("")  # type: ignore[attr-defined]
    box.press("Enter")  # type: ignore[attr-defined]
    _until(lambda: "3 of 3 episodes" in page.inner_text("body"), "the filter did not clear")


def test_a_second_episode_is_compared_on_one_time_axis(page: Any, studio: Studio) -> None:
    root = studio.data / "episodes"
    start_a, a = _file_series(root / "episode_000001.mcap")
    start_b, b = _file_series(root / "episode_000000.mcap")
    _review(page, "episode_000001")
    page.get_by_label("Compare with").first.click()
    page.get_by_role("option", name="episodes/episode_000000", exact=True).click()

    def chart() -> list[list[float | None]] | None:
        charts = page.evaluate(CHARTS)
        return next((v for k, v in charts.items() if "episode_000000 (dashed)" in k), None)

    _until(lambda: chart() is not None, "the comparison did not appear")
    data = chart()
    assert data is not None
    x = np.array(data[0])
    this, other = np.array(data[1:8], dtype=float).T, np.array(data[8:15], dtype=float).T
    for k in (10, len(x) // 2):
        t = x[k]
        truth_a = _held(a["/slave/joint_states"], start_a + t * 1e9)
        truth_b = _held(b["/slave/joint_states"], start_b + t * 1e9)
        assert np.abs(this[k] - truth_a).max() < 0.02 and np.abs(other[k] - truth_b).max() < 0.02
    assert np.abs(this - other)[np.isfinite(this - other)].max() > 0.01  # two different runs

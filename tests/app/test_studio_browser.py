"""The studio in a real browser: each tab driven as a person would, checked through the files.

One studio process serves the module (restarted once, for label persistence); the dataset is
two scripted mirror episodes collected with sensors (`safenight collect`), plus what the tests
record through the page. Screenshots of every tab land in tests/app/artifacts/.
"""

from __future__ import annotations

import re
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from recorder import Dataset, EpisodeReader
from studio.bench.studio import COUNT_PANE_UPDATES, READ_COUNTS, pane_frames

from .conftest import Studio, pixels, screenshot, text_input

pytestmark = pytest.mark.slow
T_UI = 90_000  # ms; the machine is shared, software WebGL is slow


@pytest.fixture(scope="module")
def data(workdir: Path) -> Path:
    d = workdir / "data"
    subprocess.run(
        [sys.executable, "-m", "studio.cli", "collect", "--scenario", "mirror"]
        + ["--episodes", "2", "--out", str(d / "episodes"), "--json"],
        check=True,
        capture_output=True,
    )
    return d


@pytest.fixture(scope="module")
def studio(data: Path) -> Iterator[Studio]:
    s = Studio(data)
    yield s
    s.stop()


@pytest.fixture(scope="module")
def page(browser: object, studio: Studio) -> Iterator[object]:
    pg = browser.new_page()  # type: ignore[attr-defined]
    pg.set_default_timeout(T_UI)
    pg.goto(studio.page_url)
    pg.get_by_text("sim t").first.wait_for()
    pg.locator("canvas").first.wait_for()
    yield pg
    pg.close()


def tab(page: object, name: str) -> None:
    page.get_by_role("tab", name=name).click()  # type: ignore[attr-defined]
    time.sleep(0.5)


def pick(page: object, label: str, option: str, nth: int = 0) -> None:
    page.get_by_label(label).nth(nth).click()  # type: ignore[attr-defined]
    page.get_by_role("option", name=option, exact=True).click()  # type: ignore[attr-defined]


def _latest_recorded(data: Path) -> Path:
    """The newest episode recorded through the page (operator "operator")."""
    with Dataset.open(data / "episodes") as ds:
        rows, _ = ds.episodes()
    row = max((r for r in rows if r.operator == "operator"), key=lambda r: r.episode_id)
    return data / "episodes" / row.path


def wait_text(page: object, text: str, timeout_s: float = 90) -> None:
    page.get_by_text(text).first.wait_for(timeout=timeout_s * 1000)  # type: ignore[attr-defined]


def sim_time_s(page: object) -> float:
    """The bench's simulated time [s] from the status bar."""
    text = page.get_by_text("sim t").first.inner_text()  # type: ignore[attr-defined]
    return float(re.search(r"sim t\s+([0-9.]+)\s*s", text).group(1))  # type: ignore[union-attr]


def wait_sim(page: object, seconds: float, timeout_s: float = 120) -> None:
    """Wait until the bench has simulated `seconds` more: on a loaded machine it runs slower
    than the wall clock, and a test that sleeps in wall time sees it unfinished."""
    start, deadline = sim_time_s(page), time.monotonic() + timeout_s
    while sim_time_s(page) < start + seconds:
        assert time.monotonic() < deadline, f"the bench did not simulate {seconds} s"
        time.sleep(0.25)


PANE_STATE = """() => { const i = document.getElementById('pane');
  return {pane: location.pathname, width: i.naturalWidth, height: i.naturalHeight,
          complete: i.complete, busy, pending: !!pending, shown: !!shown}; }"""


def wait_pane_picture(
    frame: object, size: tuple[int, int] = (224, 224), timeout_s: float = 90
) -> None:
    """Until the pane frame shows a picture of `size` (width, height); else fail with its state.

    Polled from here, not with `wait_for_function`, whose default polling is by animation frame:
    Chromium runs none in a cross-site frame scrolled out of view (measured: the thermal and depth
    panes below the fold got no `requestAnimationFrame` callback in 3 s while their pictures kept
    loading), so a predicate false at its first evaluation was never evaluated again there. That
    was the CI failure of a41f035 on a loaded machine, where the first picture came late.
    A pane streams only while in view (`pane_stream.PANE_DOC`), so it is scrolled into view first.
    """
    frame.frame_element().scroll_into_view_if_needed()  # type: ignore[attr-defined]
    deadline = time.monotonic() + timeout_s
    while True:
        state = frame.evaluate(PANE_STATE)  # type: ignore[attr-defined]
        if (state["width"], state["height"]) == size:
            return
        assert time.monotonic() < deadline, f"no {size} picture in {timeout_s} s: {state}"
        time.sleep(0.25)


def drag_gizmo_x(page: object) -> None:
    """Grab the gizmo's red (x) handle at its right-most pixel and drag it along the screen."""
    a = pixels(page).astype(int)[:, :1000]
    red = (a[..., 0] > 200) & (a[..., 1] < 90) & (a[..., 2] < 130)
    ys, xs = np.nonzero(red)
    assert len(xs) > 50, "the gizmo is not on screen"
    i = int(np.argmax(xs))
    x, y = float(xs[i]) - 3, float(ys[i])
    mouse = page.mouse  # type: ignore[attr-defined]
    mouse.move(x, y)
    mouse.down()
    for k in range(1, 9):
        mouse.move(x - 8 * k, y + 2 * k)
        time.sleep(0.15)
    mouse.up()


def test_page_shows_the_bench_live_panes_and_status(page: object) -> None:
    wait_text(page, "RTF")
    wait_text(page, "Control: client")
    status = page.get_by_text("RTF").first.inner_text()  # type: ignore[attr-defined]
    assert "master" in status and "slave" in status and "panes" in status, status
    assert "task: not yet" in status, status  # the scenario's success predicate, live
    # the panes are frames of another site (own renderer process) fed by the pane stream
    deadline = time.monotonic() + 60
    while len(frames := pane_frames(page)) < 3 and time.monotonic() < deadline:
        time.sleep(0.3)
    assert len(frames) == 3
    hosts = {f.evaluate("() => location.hostname") for f in frames}
    assert hosts == {"localhost"}, hosts  # the page is on 127.0.0.1
    for f in frames:
        wait_pane_picture(f)
        f.evaluate(COUNT_PANE_UPDATES)
    # the panes stay live: ten new pictures in the busiest pane (thermal noise changes every
    # frame). How many per second is `safenight bench studio`'s figure, not a test's.
    deadline = time.monotonic() + 60
    while max(counts := [c for f in frames for c in f.evaluate(READ_COUNTS)] or [0]) < 10:
        assert time.monotonic() < deadline, f"panes not updating: {counts}"
        time.sleep(0.2)
    screenshot(page, "teleop")


def test_a_recording_made_with_the_gizmo_lands_in_the_catalog_at_exact_rates(
    page: object, data: Path
) -> None:
    tab(page, "Teleop")
    page.get_by_role("button", name="Record (R)").click()  # type: ignore[attr-defined]
    wait_text(page, "REC")
    drag_gizmo_x(page)
    time.sleep(1.5)
    page.get_by_role("button", name="Stop and save").click()  # type: ignore[attr-defined]
    wait_text(page, "Episode saved")
    with Dataset.open(data / "episodes") as ds:
        rows, _ = ds.episodes()
    mine = [r for r in rows if r.operator == "operator"]
    assert len(mine) == 1
    row = mine[0]
    m = row.messages
    n_master, n_cmd = m["/master/joint_states"], m["/slave/joint_commands"]
    assert n_cmd == m["/slave/joint_states"]
    assert n_cmd == 2 * n_master  # 1 kHz vs 500 Hz on the same clock
    with EpisodeReader.open(data / "episodes" / row.path) as ep:
        master = list(ep.iter_topic("/master/joint_states"))
        commands = list(ep.iter_topic("/slave/joint_commands"))
        assert m["/camera/rgb"] > 0 and "/action" in ep.topics
    assert np.all(np.diff([s.t_ns for s in master]) == 2_000_000)  # exactly 500 Hz
    assert np.all(np.diff([s.t_ns for s in commands]) == 1_000_000)  # exactly 1 kHz
    moved = np.abs(master[-1].position - master[0].position).max()
    assert moved > 1e-3, "dragging the gizmo did not move the master"
    screenshot(page, "teleop_recorded")


def test_keyboard_jog_moves_the_slave_by_the_step_in_world_axes(page: object, data: Path) -> None:
    """Keys only (U up, J left, 10 mm a press; Shift+U turns 5 degrees about world +z; 4 picks
    the 20 mm step for I, forward; I with the clutch open (C) moves nothing), checked on the
    recorded slave joints through pinocchio's forward kinematics of the URDF, which shares
    nothing with the page."""
    import pinocchio as pin

    from policy.safety.panda import end_effector, panda_urdf_path

    tab(page, "Teleop")
    page.get_by_role("button", name="Record (R)").click()  # type: ignore[attr-defined]
    wait_text(page, "REC")
    time.sleep(0.5)
    for key in ("U", "U", "J", "J", "Shift+U", "Shift+U", "4", "I", "C", "I", "I", "C"):
        page.keyboard.press(key)  # type: ignore[attr-defined]
        time.sleep(0.3)
    assert page.get_by_label("Jog step [mm]").first.input_value() == "20"  # type: ignore[attr-defined]
    page.keyboard.press("3")  # type: ignore[attr-defined]  # back on the default 10 mm
    time.sleep(2.5)  # the slave settles on the master's new target
    page.get_by_role("button", name="Stop and save").click()  # type: ignore[attr-defined]
    wait_text(page, "Episode saved")
    with EpisodeReader.open(_latest_recorded(data)) as ep:
        states = list(ep.iter_topic("/slave/joint_states"))
    model = pin.buildModelFromUrdf(str(panda_urdf_path()))
    flange, fk = model.getFrameId("panda_link8"), model.createData()

    T_flange_tcp = end_effector("stick").T_flange_tcp  # the mirror bench's tool, from its spec

    def pose(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        full = np.zeros(model.nq)
        full[:7] = q
        pin.framesForwardKinematics(model, fk, full)
        T = fk.oMf[flange].homogeneous @ T_flange_tcp
        return T[:3, 3], T[:3, :3]

    (p0, R0), (p1, R1) = pose(states[0].position), pose(states[-1].position)
    # the turn is about the tool's own point: it moves the tool centre point nowhere
    np.testing.assert_allclose(p1 - p0, [0.02, 0.02, 0.02], atol=0.005)
    turn = pin.log3(R1 @ R0.T)  # world-frame rotation vector
    np.testing.assert_allclose(turn, [0.0, 0.0, np.deg2rad(10.0)], atol=np.deg2rad(1.5))


# A synthetic pad behind the browser's Gamepad API, in every frame of the page: the gamepad
# frame sees a standard-mapping gamepad whose axes and buttons the test sets in that frame
# (or, with another id and no mapping, a SpaceMouse as Chromium lists one).
FAKE_PAD = """
window.__pad = {id: "Synthetic pad (STANDARD GAMEPAD)", mapping: "standard",
                axes: [0, 0, 0, 0], buttons: new Array(17).fill(0)};
navigator.getGamepads = () => { const p = window.__pad; return [{
  id: p.id, index: 0, connected: true, mapping: p.mapping,
  timestamp: performance.now(), axes: p.axes.slice(),
  buttons: p.buttons.map(v => ({value: v, pressed: v > 0.5, touched: v > 0}))}]; };
"""

SPACEMOUSE = """window.__pad = {id: "3Dconnexion SpaceMouse Compact (Vendor: 256f Product: c635)",
                mapping: "", axes: [0, 0, 0, 0, 0, 0], buttons: [0, 0]}"""


def _gamepad_frame(pg: object) -> object:
    """The page's gamepad frame (forwarded from srcdoc: Playwright keeps its url as
    about:srcdoc, so each frame is asked where it is)."""
    for f in pg.frames:  # type: ignore[attr-defined]
        try:
            if f.evaluate("() => location.pathname").startswith("/gamepad/"):
                return f
        except Exception:  # a frame detached or navigating meanwhile
            continue
    raise AssertionError("the page has no gamepad frame")


def _flange(states: list) -> np.ndarray:  # type: ignore[type-arg]
    """The flange's position [m] at the first and last state, by pinocchio's kinematics."""
    import pinocchio as pin

    from policy.safety.panda import panda_urdf_path

    model = pin.buildModelFromUrdf(str(panda_urdf_path()))
    flange, fk = model.getFrameId("panda_link8"), model.createData()
    out = []
    for st in (states[0], states[-1]):
        full = np.zeros(model.nq)
        full[:7] = st.position
        pin.framesForwardKinematics(model, fk, full)
        out.append(fk.oMf[flange].translation.copy())
    return out[1] - out[0]


def test_a_gamepad_moves_the_master_along_the_world_axes_and_works_the_gripper(
    page: object, browser: object, studio: Studio, data: Path
) -> None:
    """Synthetic Gamepad API input in a second page that takes control: the right trigger
    lifts, the left stick pushed right moves right (-y), A closes the gripper; then a SpaceMouse
    (six HID axes, no standard mapping) with its cap pushed away moves forward (+x); checked on
    the recorded joints (pinocchio's kinematics) and the master's recorded gripper command."""
    pad = browser.new_page()  # type: ignore[attr-defined]
    try:
        pad.set_default_timeout(T_UI)
        pad.add_init_script(FAKE_PAD)
        pad.goto(studio.page_url)
        pad.get_by_text("sim t").first.wait_for()
        pad.get_by_role("button", name="Take control").click()
        wait_text(pad, "you hold control")
        shown = pad.frame_locator('iframe[title="gamepad"]')
        shown.get_by_text("Gamepad: Synthetic pad").wait_for()  # the page sees the pad
        frame = _gamepad_frame(pad)
        tab(pad, "Teleop")
        pick(pad, "3D view", "live")
        pad.get_by_role("button", name="Record (R)").click()
        wait_text(pad, "REC")
        time.sleep(0.5)
        for axis, value in (("buttons[7]", 1.0), ("axes[0]", 1.0)):  # RT up, then stick right
            frame.evaluate(f"window.__pad.{axis} = {value}")
            time.sleep(0.8)
            frame.evaluate(f"window.__pad.{axis} = 0")
            time.sleep(0.3)
        frame.evaluate("window.__pad.buttons[0] = 1")  # A
        time.sleep(0.4)
        frame.evaluate("window.__pad.buttons[0] = 0")
        frame.evaluate(SPACEMOUSE)
        shown.get_by_text("SpaceMouse: 3Dconnexion").wait_for()
        frame.evaluate("window.__pad.axes[1] = -1")  # the cap pushed away from the person
        time.sleep(0.8)
        frame.evaluate("window.__pad.axes[1] = 0")
        wait_sim(pad, 2.5)  # the slave settles on the target
        pad.get_by_role("button", name="Stop and save").click()
        wait_text(pad, "Episode saved")
    finally:
        pad.close()
    wait_text(page, "you hold control")  # back to the first page when the pad's page left
    with EpisodeReader.open(_latest_recorded(data)) as ep:
        slave = list(ep.iter_topic("/slave/joint_states"))
        master = list(ep.iter_topic("/master/joint_states"))
    dx, dy, dz = _flange(slave)
    # 0.15 m/s for 0.8 s of wall time each (the page sends 20 readings a second)
    assert 0.05 < dz < 0.2 and -0.2 < dy < -0.05 and 0.05 < dx < 0.2, (dx, dy, dz)
    assert master[0].gripper == 0.0 and master[-1].gripper == 1.0
    # the pad's part (until A closed the gripper, before the SpaceMouse): nothing along x
    closed = next(i for i, m in enumerate(master) if m.gripper == 1.0)
    pad_dx = _flange(master[: closed + 1])[0]
    assert abs(pad_dx) < 0.03, pad_dx


def test_the_safety_filter_stops_the_slave_at_the_wall_the_master_passes(
    page: object, data: Path
) -> None:
    """Tick the filter, record, jog the master forward through Scenario III's wall (5 cm behind
    the tool): the slave stops short, by the recorded joints' forward kinematics
    (pinocchio's, not the filter's), and /safety/filter has the interventions and MuJoCo's count
    of steps inside (none)."""
    import pinocchio as pin

    from policy.safety.panda import panda_urdf_path

    tab(page, "Teleop")
    page.get_by_label("Safety filter (CBF)").check()  # type: ignore[attr-defined]
    wait_text(page, "filter on")
    # a fresh layout at the home pose (earlier tests moved the arm): the wall 5 cm behind the
    # tool again; the filter stays on across the rebuild
    page.get_by_role("button", name="Reset with a new seed").click()  # type: ignore[attr-defined]
    time.sleep(3.0)
    wait_text(page, "filter on")
    page.get_by_role("button", name="Record (R)").click()  # type: ignore[attr-defined]
    wait_text(page, "REC")
    time.sleep(0.5)
    for _ in range(24):  # 24 cm asked: past the wall even when a loaded machine loses keys
        page.keyboard.press("I")  # type: ignore[attr-defined]
        time.sleep(0.25)
    wait_sim(page, 4.0)  # 4 s of the bench's time for the master to get there
    page.get_by_role("button", name="Stop and save").click()  # type: ignore[attr-defined]
    wait_text(page, "Episode saved")
    page.get_by_label("Safety filter (CBF)").uncheck()  # type: ignore[attr-defined]
    with EpisodeReader.open(_latest_recorded(data)) as ep:
        master = list(ep.iter_topic("/master/joint_states"))
        slave = list(ep.iter_topic("/slave/joint_states"))
        records = list(ep.iter_topic("/safety/filter"))
    model = pin.buildModelFromUrdf(str(panda_urdf_path()))
    flange, fk = model.getFrameId("panda_link8"), model.createData()

    def x(q: np.ndarray) -> float:
        full = np.zeros(model.nq)
        full[:7] = q
        pin.framesForwardKinematics(model, fk, full)
        return float(fk.oMf[flange].translation[0])

    master_dx = x(master[-1].position) - x(master[0].position)
    slave_dx = x(slave[-1].position) - x(slave[0].position)
    assert master_dx > 0.06, f"the master went {master_dx:.3f} m: not 1 cm past the wall"
    assert slave_dx < 0.05, f"the slave went {slave_dx:.3f} m; the wall is 0.05 m behind the tool"
    assert any(r.intervened for r in records)
    assert all(r.violation_steps == 0 for r in records) and len(records) > 20


def test_the_camera_presets_move_the_3d_view(page: object) -> None:
    """Top, then Side: the 3D view (the page's left part) changes far more than it does by
    itself while nothing is clicked; a reload puts the default camera back for the next tests."""

    def view() -> np.ndarray:
        return pixels(page).astype(float)[:, :1000]

    def differ(a: np.ndarray, b: np.ndarray) -> float:
        return float(np.abs(a - b).mean())

    tab(page, "Teleop")
    before = view()
    time.sleep(1.5)
    still = differ(view(), before)  # the arm and panes moving on their own
    page.get_by_role("button", name="Top", exact=True).click()  # type: ignore[attr-defined]
    time.sleep(2.0)
    top = view()
    page.get_by_role("button", name="Side", exact=True).click()  # type: ignore[attr-defined]
    time.sleep(2.0)
    side = view()
    assert differ(top, before) > 3 * still + 2
    assert differ(side, top) > 3 * still + 2
    page.reload()  # type: ignore[attr-defined]
    page.get_by_text("sim t").first.wait_for()  # type: ignore[attr-defined]
    page.locator("canvas").first.wait_for()  # type: ignore[attr-defined]


def test_a_short_training_run_from_the_train_tab_finishes_and_appears_in_replay(
    page: object, data: Path
) -> None:
    tab(page, "Train")
    pick(page, "Episodes", "all")
    pick(page, "Preset", "tiny")
    steps = page.get_by_label("Steps")  # type: ignore[attr-defined]
    steps.fill("3")
    steps.press("Enter")
    name = text_input(page, "Run name")
    name.fill("tiny3")
    name.press("Enter")
    # on a cluster: an address Ray would not take is refused before anything is written
    pick(page, "Run on", "Ray cluster")
    address = text_input(page, "Ray address")
    address.fill("nowhere")
    address.press("Enter")
    wait_text(page, "tiny, 3 steps on the Ray cluster at nowhere")
    page.get_by_role("button", name="Start training").click()  # type: ignore[attr-defined]
    wait_text(page, "Ray address 'nowhere': accepted: auto, local or HOST:PORT")
    assert not (data / "runs" / "tiny3").exists()
    pick(page, "Run on", "this machine")
    back = re.compile(r"rgbtd, tiny, 3 steps$")  # the cluster's words gone: on this machine
    page.get_by_text(back).first.wait_for(timeout=90_000)  # type: ignore[attr-defined]
    # The server's own summary of the inputs: the click must not overtake them (a busy
    # software-WebGL page can deliver a debounced input after a later click).
    wait_text(page, "Next run tiny3: episodes all, scenario any, rgbtd, tiny, 3 steps")
    page.get_by_role("button", name="Start training").click()  # type: ignore[attr-defined]
    wait_text(page, "done, step 3/3", timeout_s=480)  # a hang guard
    assert any((data / "runs" / "tiny3" / "checkpoints").glob("*.pt"))
    screenshot(page, "train")
    tab(page, "Replay")
    checkpoint = page.get_by_label("Checkpoint").first  # type: ignore[attr-defined]
    assert checkpoint.input_value() == "tiny3"


def test_a_filtered_replay_runs_side_by_side_with_overlays_and_is_recorded(
    page: object, data: Path
) -> None:
    tab(page, "Replay")
    pick(page, "Checkpoint", "tiny3", nth=1)  # B: the same policy, filter off
    page.get_by_role("button", name="Run side by side").click()  # type: ignore[attr-defined]
    wait_text(page, "Replay finished", timeout_s=480)  # a hang guard
    text = page.inner_text("body")  # type: ignore[attr-defined]
    assert "filter on" in text and "filter off" in text and "interventions" in text
    assert "A intervention [rad]" in text  # the timeline under the scrubber
    assert "bench held while the 3D view shows the replay" in text  # the replay gets the CPU
    for side in "AB":  # each side's RGB | thermal pane, on the pane stream
        (f,) = pane_frames(page, (f"replay_{side}",))
        wait_pane_picture(f, (448, 224))
    with Dataset.open(data / "replays") as ds:
        rows, _ = ds.episodes()
    assert len(rows) == 2
    with EpisodeReader.open(data / "replays" / rows[0].path) as ep:
        assert ep.topics["/safety/filter"].count > 0
    screenshot(page, "replay")


def test_taking_over_a_replay_records_a_correction_that_trains(
    page: object, data: Path, tmp_path: Path
) -> None:
    """Mid-replay, Take over A: that rollout's world goes onto the live bench, the keys drive it
    and Stop and save catalogs a correction episode (operator, checkpoint, what it corrects)
    at the native rates, continuing from the rollout's arm without a jump; labelled a success,
    the trainer weights its samples and trains on it."""
    from policy.config import preset
    from policy.data import open_source
    from policy.sampling import sample_probabilities
    from policy.train import train

    tab(page, "Replay")
    pick(page, "Checkpoint", "(none)", nth=1)  # rollout A alone
    page.get_by_role("button", name="Run side by side").click()  # type: ignore[attr-defined]
    take = page.get_by_role("button", name="Take over A")  # type: ignore[attr-defined]
    deadline = time.monotonic() + 120
    while not take.is_enabled():
        assert time.monotonic() < deadline, "Take over A never became available"
        time.sleep(0.1)
    take.click()
    wait_text(page, "Taken over")
    wait_text(page, "REC")  # the correction is recording on the live bench
    tab(page, "Teleop")
    page.get_by_text("sim t").first.click()  # type: ignore[attr-defined]  # keys to the page
    for _ in range(2):
        page.keyboard.press("U")  # type: ignore[attr-defined]
        time.sleep(0.3)
    wait_sim(page, 1.5)
    page.get_by_role("button", name="Stop and save").click()  # type: ignore[attr-defined]
    wait_text(page, "Episode saved")
    with Dataset.open(data / "episodes") as ds:
        rows, _ = ds.episodes()
    (row,) = [r for r in rows if r.operator == "correction"]
    assert row.label in ("success", "failure")
    m = row.messages
    assert m["/slave/joint_commands"] == m["/slave/joint_states"] == 2 * m["/master/joint_states"]
    with EpisodeReader.open(data / "episodes" / row.path) as ep:
        meta = ep.meta
        commands = np.array([c.position for c in ep.iter_topic("/slave/joint_commands")])
        states = np.array([c.position for c in ep.iter_topic("/slave/joint_states")])
    assert meta.checkpoint == "runs/tiny3" and "taken over by hand" in meta.corrects
    assert meta.scenario == "mirror"
    # the rollout's arm, not the home pose: the first command is where the slave already was
    assert np.abs(commands[0] - states[0]).max() < 0.02
    assert np.abs(np.diff(commands, axis=0)).max() < 0.01  # no jump at 1 kHz
    with Dataset.open(data / "episodes") as ds:  # the trainer takes successes: say it was one
        ds.label(row.episode_id, success=True, note="corrected by hand")
    cfg = preset("tiny", model={"variant": "rgbtd"}, steps=1, correction_weight=3.0)
    m = cfg.model
    source = open_source(str(data / "episodes"), horizon=m.horizon, image_size=m.image_size)
    p = sample_probabilities(source, cfg.train)
    is_correction = np.array(source.operator_of_sample()) == "correction"
    assert p is not None and is_correction.any()
    np.testing.assert_allclose(p[is_correction] / p[~is_correction].max(), 3.0)
    assert train(cfg, source, tmp_path / "run", device="cpu").exists()


def test_what_the_slave_touches_is_highlighted_and_named(page: object) -> None:
    """Jog the master down until the slave's fingers meet the box or the table: the status bar
    names the contact (MuJoCo's), and the 3D view gets a point where it is."""
    tab(page, "Teleop")
    pick(page, "3D view", "live")  # a replay left in view holds the bench
    step = text_input(page, "Jog step [mm]")
    step.fill("50")  # type: ignore[attr-defined]
    step.press("Enter")  # type: ignore[attr-defined]
    time.sleep(0.5)
    page.get_by_text("sim t").first.click()  # out of the field: the keys reach the page
    cloud = "() => !!window.__viserMutable.nodePoseData['/world/touches']"
    try:
        for _ in range(8):  # 0.4 m down: the tool starts 0.28 m above the table
            page.keyboard.press("O")  # type: ignore[attr-defined]
            time.sleep(0.3)
        wait_sim(page, 3.0)
        wait_text(page, "touching")
        deadline = time.monotonic() + 30
        while not page.evaluate(cloud):  # type: ignore[attr-defined]
            assert time.monotonic() < deadline, "no contact points in the 3D view"
            time.sleep(0.25)
    finally:
        for _ in range(8):
            page.keyboard.press("U")  # type: ignore[attr-defined]
            time.sleep(0.2)
        step.fill("10")  # type: ignore[attr-defined]
        step.press("Enter")  # type: ignore[attr-defined]


def test_no_number_typed_as_a_seed_stops_the_studio_for_anyone(
    page: object, browser: object, studio: Studio
) -> None:
    """Seed -7 then Reset once killed the physics thread; a 20-digit seed once broke every
    websocket. Typed values outside 0..2^31-1 are clamped by the page or refused by the
    server, and a second client still gets a working page."""
    tab(page, "Teleop")
    seed = page.get_by_label("Seed").first  # type: ignore[attr-defined]
    reset = page.get_by_role("button", name="Reset with a new seed")  # type: ignore[attr-defined]
    for bad in ("-7", "99999999999999999999", "1e30"):
        seed.fill(bad)
        seed.press("Tab")
        reset.click()
        time.sleep(1.0)
        value = float(seed.input_value())
        assert 0 <= value <= 2**31 - 1 and value == int(value), value
    other = browser.new_page()  # type: ignore[attr-defined]
    try:
        other.set_default_timeout(T_UI)
        other.goto(studio.page_url)
        other.get_by_text("sim t").first.wait_for()
        assert studio.proc.poll() is None
    finally:
        other.close()


def test_a_watcher_cannot_switch_the_operators_view_or_review(
    page: object, browser: object, studio: Studio
) -> None:
    """A second browser picking the 3D view or an episode once froze the operator's bench and
    switched their view: the GUI is shared, so only the client in control may change it."""
    tab(page, "Teleop")
    pick(page, "3D view", "live")  # the operator's own choice (earlier tests left a replay)
    time.sleep(1.0)
    other = browser.new_page()  # type: ignore[attr-defined]
    try:
        other.set_default_timeout(T_UI)
        other.goto(studio.page_url)
        other.get_by_text("sim t").first.wait_for()
        pick(other, "3D view", "episode")
        wait_text(other, "You are watching")
        tab(other, "Dataset")
        episodes = other.get_by_label("Episode").first  # type: ignore[attr-defined]
        before = episodes.input_value()
        episodes.click()
        other.get_by_role("option").nth(1).click()  # type: ignore[attr-defined]
        time.sleep(1.5)
        assert episodes.input_value() == before  # put back
    finally:
        other.close()
    view = page.get_by_label("3D view").first  # type: ignore[attr-defined]
    assert view.input_value() == "live"
    status = page.get_by_text("RTF").first.inner_text()  # type: ignore[attr-defined]
    assert "bench held" not in status, status


def _take_shown(pg: object) -> bool:
    return pg.get_by_role("button", name="Take control").is_visible()  # type: ignore[attr-defined]


def test_take_control_is_offered_only_to_the_clients_without_it(
    page: object, browser: object, studio: Studio
) -> None:
    wait_text(page, "you hold control")
    assert not _take_shown(page)
    other = browser.new_page()  # type: ignore[attr-defined]
    try:
        other.set_default_timeout(T_UI)
        other.goto(studio.page_url)
        other.get_by_text("sim t").first.wait_for()
        wait_text(other, "watching (client")
        assert _take_shown(other)
        other.get_by_role("button", name="Take control").click()
        wait_text(other, "you hold control")
        wait_text(page, "watching (client")
        assert _take_shown(page) and not _take_shown(other)
        page.get_by_role("button", name="Take control").click()  # type: ignore[attr-defined]
        wait_text(page, "you hold control")
        assert not _take_shown(page)
    finally:
        other.close()


def test_labelling_in_the_dataset_tab_persists_across_a_server_restart(
    page: object, browser: object, studio: Studio, data: Path
) -> None:
    tab(page, "Dataset")
    with Dataset.open(data / "episodes") as ds:
        rows, _ = ds.episodes()
    target = [r for r in rows if r.operator == "operator"][0].episode_id
    pick(page, "Episode", target)
    # The review panes show the episode's frames: all three, though the Teleop and Replay tabs'
    # panes were opened before (a hidden pane holds none of the browser's 6 connections per host).
    for key in ("review_rgb", "review_thermal", "review_depth"):
        (f,) = pane_frames(page, (key,))
        wait_pane_picture(f)
    time.sleep(1.0)
    text_input(page, "Note").fill("gizmo episode, reviewed")  # type: ignore[attr-defined]
    page.get_by_role("button", name="Save note").click()  # type: ignore[attr-defined]
    page.get_by_role("button", name="Success (S)", exact=True).click()  # type: ignore[attr-defined]
    wait_text(page, "label **success**".replace("**", ""))
    text_input(page, "Episode prompt").fill("pick up the cold bottle")  # type: ignore[attr-defined]
    page.get_by_role("button", name="Save prompt").click()  # type: ignore[attr-defined]
    wait_text(page, "pick up the cold bottle")
    screenshot(page, "dataset")
    studio.stop()
    again = Studio(data)
    try:
        pg = browser.new_page()  # type: ignore[attr-defined]
        pg.set_default_timeout(T_UI)
        pg.goto(again.page_url)
        tab(pg, "Dataset")
        pick(pg, "Episode", target)
        wait_text(pg, "gizmo episode, reviewed")
        assert "label success" in pg.inner_text("body").replace("*", "")
        pg.close()
    finally:
        assert again.stop() == 0
    with Dataset.open(data / "episodes") as ds:
        row = ds.catalog.get(target)
    assert row.label == "success" and row.note == "gizmo episode, reviewed"
    assert row.prompt == "pick up the cold bottle"


def test_names_typed_in_the_browser_cannot_leave_the_data_directory(data: Path) -> None:
    from studio.app.paths import DataDir
    from studio.errors import StudioError

    d = DataDir.at(data)
    for bad in ("../escape", "/etc", "a/b", ".hidden", "", "x" * 65):
        with pytest.raises(StudioError):
            d.child(d.runs, bad)
    assert d.child(d.runs, "run-1.a") == d.runs / "run-1.a"

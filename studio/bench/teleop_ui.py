"""`safenight bench teleop-ui --json`: a scripted person does each task in the studio's page
with the keyboard only, as the Teleop tab's key map tells a person to.

The person plans as a person plans from looking: from the scenario's object poses (the same
world the page shows, rebuilt here from the seed it typed and the variant the status bar
names), through the scripted expert's waypoints (`studio.teleop.scripted`). It acts only
through the browser's input path (Playwright key presses and form fields, no internal API):
it types the seed and resets, sets the jog step, presses R to record, moves along one world
axis at a time (up before across, across before down) with I/K, J/L, U/O at the jog step, at
a held key's repeat rate, presses G where the expert closes the gripper, and R again to stop
and save. Success is the catalog's label of the saved episode, which the
studio sets from the scenario's own predicate when recording stops.

Figures per task (hot_cold, buried, mirror; 10 seeded layouts each, 3 with --quick): successes,
the median wall time and simulated time of an episode, and the scripted expert's episode length
on the same layouts. Targets (issue 26): >= 9/10 per task, median time <= 2x the expert's.
"""

from __future__ import annotations

import contextlib
import re
import statistics
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from studio.app.teleop_tab import JOG_KEYS
from studio.errors import StudioError
from studio.sim.scene import SEED_MAX

TASKS = ("hot_cold", "buried", "mirror")
SEEDS = tuple(range(1000, 1010))
STEP_MM = 5  # the jog step the person sets once
PRESS_S = 0.08  # wall seconds between two presses of a held key (a keyboard's repeat rate)
SIM_WAIT_RTF = 0.6  # the real-time factor the person's waits assume (slower: the arm lags)
SETTLE_S = 0.6  # simulated seconds the person waits after each waypoint
GRIP_S = 1.0  # ... and after pressing G
STATUS = re.compile(
    r"\*?\*?(?P<scenario>\w+)\*?\*? / (?P<variant>\w+) / (?P<lighting>\w+) — (?P<prompt>[^·\n]+?) ·"
)


@dataclass(frozen=True)
class Move:
    key: str  # a jog key (I/K, J/L, U/O) pressed `presses` times, or G once
    presses: int
    settle_s: float  # simulated seconds to wait afterwards


def key_plan(world: Any, step_m: float = STEP_MM * 1e-3) -> list[Move]:
    """The keys that take the slave through the scripted expert's waypoints for `world`."""
    from studio.teleop.scripted import expert_for

    key_of = {(axis, sign > 0): key for key, (axis, sign, _) in JOG_KEYS.items()}
    start = world.T_base_slave_tcp()
    at = start[:3, 3].copy()  # where the keys have put the target
    closed, moves = False, list[Move]()
    for wp in expert_for(world).plan(start):
        goal = wp.T_base_tcp[:3, 3]
        order = (2, 0, 1) if goal[2] > at[2] else (0, 1, 2)  # up first, down last
        before = len(moves)
        for axis in order:
            n = int(round((goal[axis] - at[axis]) / step_m))
            if n:
                moves.append(Move(key_of[(axis, n > 0)], abs(n), 0.0))
                at[axis] += n * step_m
        if len(moves) > before:  # arrived: let the slave settle there
            last = moves[-1]
            moves[-1] = Move(last.key, last.presses, SETTLE_S + wp.hold_s)
        if wp.gripper_closed is not None and wp.gripper_closed != closed:
            closed = wp.gripper_closed
            moves.append(Move("G", 1, GRIP_S))
    return moves


class KeyboardPerson:
    """Drives one studio page (the client in control) through its keyboard and fields."""

    def __init__(self, page: Any, *, timeout_s: float = 120.0) -> None:
        self.page, self.timeout_s = page, timeout_s

    def status(self) -> str:
        return str(self.page.get_by_text("sim t").first.text_content())

    def sim_time_s(self) -> float:
        m = re.search(r"sim t\s+([0-9.]+)\s*s", self.status())
        if m is None:
            raise StudioError(f"the status bar shows no sim time: {self.status()!r}")
        return float(m.group(1))

    def wait_sim(self, seconds: float) -> None:
        start, deadline = self.sim_time_s(), time.monotonic() + self.timeout_s
        while self.sim_time_s() < start + seconds:
            if time.monotonic() > deadline:
                raise StudioError(f"the bench did not simulate {seconds} s in {self.timeout_s} s")
            time.sleep(0.05)

    def _wait_text(self, text: str) -> None:
        self.page.get_by_text(text).first.wait_for(timeout=self.timeout_s * 1000)

    def _unfocus(self) -> None:
        # keys typed into a field are not hotkeys: give the focus back to the page
        self.page.evaluate("() => document.activeElement && document.activeElement.blur()")

    def prepare(self) -> None:
        """Once per page: the jog step, and the page's "3D view: off" choice. In a browser
        without a GPU the page's main thread waits on every software-rendered 3D frame, so key
        presses queue there and reach the server in bursts (a burst of lift presses threw the
        bottle); the panes and the status bar, in frames of their own, keep showing the
        bench."""
        self.page.get_by_role("tab", name="Teleop").click()
        self.set_number("Jog step [mm]", STEP_MM)
        self.page.get_by_label("3D view").first.click()
        self.page.get_by_role("option", name="off", exact=True).click()
        self._unfocus()

    def set_number(self, label: str, value: int) -> None:
        field = self.page.get_by_label(label).first
        field.fill(str(value), force=True)  # no wait for a still layout: the 3D view redraws
        field.press("Tab")
        self._unfocus()

    def reset(self, seed: int) -> dict[str, str]:
        """A new world with layout `seed` (the Seed field, then Reset: seed + 1); returns what
        the status bar names (scenario, variant, lighting, prompt)."""
        self.page.get_by_role("tab", name="Teleop").click()
        before = self.sim_time_s()
        self.set_number("Seed", (seed - 1) % (SEED_MAX + 1))  # Reset adds 1, wrapping
        self.page.get_by_role("button", name="Reset with a new seed").click()
        self._unfocus()
        deadline = time.monotonic() + self.timeout_s
        while self.sim_time_s() >= before:  # a new world starts its clock at 0
            if time.monotonic() > deadline:
                raise StudioError("the page's world was not rebuilt after Reset")
            time.sleep(0.1)
        self.wait_sim(1.0)  # objects settle, cameras calibrated
        m = STATUS.search(self.status().replace("*", ""))
        if m is None:
            raise StudioError(f"cannot read the task from the status bar: {self.status()!r}")
        return {k: v.strip() for k, v in m.groupdict().items()}

    def press(self, m: Move) -> None:
        """Move `m`'s presses at a key's repeat rate, then its settling time (wall seconds
        at SIM_WAIT_RTF: the status bar's clock, refreshed about once a second, is too coarse
        to wait on, and a grasp held longer than it needs slips)."""
        for _ in range(m.presses):
            self.page.keyboard.press(m.key)
            time.sleep(PRESS_S)
        time.sleep(m.settle_s / SIM_WAIT_RTF)

    def run(self, moves: list[Move]) -> None:
        for m in moves:
            self.press(m)

    def record(self) -> None:
        self._unfocus()
        self.page.keyboard.press("R")
        self._wait_text("REC")

    def stop_and_save(self) -> None:
        self.page.keyboard.press("R")
        self._wait_text("Episode saved")


def world_of(seed: int, shown: dict[str, str]) -> Any:
    """The world the page built (Reset sends the Variant field and a prompt drawn by seed)."""
    from studio.sim.scene import World, WorldConfig

    cfg = WorldConfig(
        shown["scenario"], seed=seed, variant=shown["variant"], lighting=shown["lighting"]
    )
    world = World(cfg)
    if world.scenario.prompt != shown["prompt"]:
        raise StudioError(
            f"seed {seed}: the page shows {shown['prompt']!r}, the rebuilt world "
            f"{world.scenario.prompt!r}; the person would plan for another layout"
        )
    return world


def episode(person: KeyboardPerson, data: Path, seed: int) -> dict[str, Any]:
    """One task done by keys on layout `seed` of the page's scenario; the saved episode's label."""
    from recorder import Dataset
    from studio.teleop.scripted import expert_for

    shown = person.reset(seed)
    world = world_of(seed, shown)
    moves = key_plan(world)
    t0, s0 = time.monotonic(), person.sim_time_s()
    person.record()
    person.run(moves)
    person.stop_and_save()
    wall, sim = time.monotonic() - t0, person.sim_time_s() - s0
    with Dataset.open(data / "episodes") as ds:
        rows, _ = ds.episodes()
    newest = max(rows, key=lambda r: r.episode_id)
    return {
        "seed": seed,
        "success": newest.label == "success",
        "wall_s": wall,
        "sim_s": sim,
        "episode_s": newest.duration_s,
        "expert_s": expert_for(world).duration_s,
        "presses": sum(m.presses for m in moves),
    }


@contextlib.contextmanager
def studio_page(scenario: str, data: Path) -> Iterator[tuple[Any, Any]]:
    """The studio in this process on `scenario` and one headless Chromium page on it."""
    from playwright.sync_api import sync_playwright

    from studio.app.server import StudioServer
    from studio.bench.studio import _free_port, launch
    from studio.sim.scene import WorldConfig

    port = _free_port()
    app = StudioServer(port=port, data_dir=data, config=WorldConfig(scenario))
    serving = threading.Thread(target=app.serve_forever, name="bench-serve", daemon=True)
    serving.start()
    try:
        with (
            tempfile.TemporaryDirectory(prefix="bench-teleop-ui-") as profile,
            sync_playwright() as pw,
        ):
            ctx = launch(pw, profile)
            page = ctx.new_page()
            page.set_default_timeout(120_000)
            page.goto(f"http://127.0.0.1:{port}/")
            page.get_by_text("sim t").first.wait_for()
            page.locator("canvas").first.wait_for()
            yield app, page
            ctx.close()
    finally:
        app.state.stop.set()
        serving.join(timeout=60)


def bench_teleop_ui(*, quick: bool = False) -> dict[str, Any]:
    # viser prints its address panel to stdout: on stderr, stdout stays the one JSON object
    with contextlib.redirect_stdout(sys.stderr):
        return _bench(SEEDS[:3] if quick else SEEDS)


def _bench(seeds: tuple[int, ...]) -> dict[str, Any]:
    try:
        import playwright  # noqa: F401
    except ImportError:
        raise StudioError(
            "bench teleop-ui needs the `playwright` package (pip install -e '.[test]')"
        ) from None
    tasks: dict[str, Any] = {}
    for scenario in TASKS:
        with (
            tempfile.TemporaryDirectory(prefix="bench-teleop-ui-data-") as d,
            studio_page(scenario, Path(d)) as (_, page),
        ):
            person = KeyboardPerson(page)
            person.prepare()
            runs = [episode(person, Path(d), s) for s in seeds]
        med = {k: statistics.median(r[k] for r in runs) for k in ("wall_s", "sim_s", "expert_s")}
        tasks[scenario] = {
            "successes": sum(r["success"] for r in runs),
            "episodes": len(runs),
            "median_wall_s": med["wall_s"],
            "median_sim_s": med["sim_s"],
            "median_expert_s": med["expert_s"],
            "sim_over_expert": med["sim_s"] / med["expert_s"],
            "median_presses": statistics.median(r["presses"] for r in runs),
            "failed_seeds": [r["seed"] for r in runs if not r["success"]],
        }
    return {
        **tasks,
        "input": f"keyboard only (Playwright key presses, jog step {STEP_MM} mm, 3D view off)",
        "client": "Chromium via Playwright (headless, --disable-gpu)",
        "targets": {"successes": ">= 9/10 per task", "time": "median <= 2x the expert's"},
        "seeds": list(seeds),
        "rtf_note": "wall time includes the machine's real-time factor; sim_s is the bench's",
    }

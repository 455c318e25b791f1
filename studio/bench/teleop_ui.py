"""`safenight bench teleop-ui --json`: a scripted person does each task in the studio's page
with the keyboard only, as the Teleop tab's key map tells a person to.

The person plans as a person plans from looking: from the scenario's object poses (the same
world the page shows, rebuilt here from the seed it typed and the variant the status bar
names), through the scripted expert's waypoints (`studio.teleop.scripted`). It acts only
through the browser's input path (Playwright key presses and form fields, no internal API):
it types the seed and resets, presses R to record, moves along one world axis at a time (up
before across, across before down) with I/K, J/L, U/O at a held key's repeat rate (in
simulated time, by the real-time factor the status bar shows), coarse steps first and fine
ones to finish (number keys 1-5 pick the step), slower low over the table and in the litter,
presses G where the expert closes the gripper, watches the last move settle, and presses R
again to stop and save. Success is the catalog's label of the saved episode, which the
studio sets from the scenario's own predicate when recording stops.

Figures per task (hot_cold, buried, mirror; 10 seeded layouts each, 3 with --quick): successes,
the median length of the saved episode (simulated time, as the expert's), the wall time and
simulated time from Record to saved, and the scripted expert's episode length on the same
layouts. Targets (issue 26): >= 9/10 per task, median episode <= 2x the expert's.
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

import numpy as np

from studio.app.keyboard import JOG_KEYS, JOG_STEPS_MM
from studio.errors import StudioError
from studio.sim.scene import SEED_MAX

TASKS = ("hot_cold", "buried", "mirror")
SEEDS = tuple(range(1000, 1010))
COARSE_MM = 20  # the largest step the person jogs with (50 mm jumps throw what they touch)
# the largest step below a height of the tool [mm, the slave's base frame], as a person slows
# down near the table, and more in the litter (a fast plunge pushes the buried target away)
CAREFUL: tuple[tuple[int, int], ...] = ((100, 10), (60, 5))
PRESS_S = 0.05  # simulated seconds between two presses of a held key (a keyboard's repeat)
SETTLE_S = 0.5  # simulated seconds the person waits after each waypoint
GRIP_S = 0.8  # ... and after pressing G
# the person's window: the Teleop tab's controls and the first two panes (bench studio's taller
# one shows all three, and a browser without a GPU then takes longer over every key)
VIEWPORT = {"width": 1400, "height": 1800}
RTF = re.compile(r"RTF\s+([0-9.]+)")
STATUS = re.compile(
    r"\*?\*?(?P<scenario>\w+)\*?\*? / (?P<variant>\w+) / (?P<lighting>\w+) — (?P<prompt>[^·\n]+?) ·"
)


@dataclass(frozen=True)
class Move:
    key: str  # a jog key (I/K, J/L, U/O) or a step key (1-5) pressed `presses` times, or G
    presses: int
    settle_s: float  # simulated seconds to wait afterwards


def steps_for(distance_mm: int, coarse_mm: int = COARSE_MM) -> list[tuple[int, int]]:
    """(step [mm], presses) covering `distance_mm` (> 0), coarse steps first."""
    out = []
    for step in sorted((mm for mm in JOG_STEPS_MM.values() if mm <= coarse_mm), reverse=True):
        n, distance_mm = divmod(distance_mm, step)
        if n:
            out.append((step, n))
    return out


def cap_at(z_mm: int, coarse_mm: int = COARSE_MM) -> int:
    """The largest step the person uses with the tool at height `z_mm`."""
    return min([coarse_mm, *(mm for below, mm in CAREFUL if z_mm < below)])


def _segments(a: int, b: int, axis: int, z_mm: int, coarse_mm: int) -> list[tuple[int, int, int]]:
    """The move from a to b [mm] along `axis` as (from, to, largest step) pieces: a vertical
    one is cut at each `CAREFUL` height, each piece at the step of its lower end; a horizontal
    one, at the step of the tool's height."""
    if a == b:
        return []
    if axis != 2:
        return [(a, b, cap_at(z_mm, coarse_mm))]
    cuts = sorted((h for h, _ in CAREFUL if min(a, b) < h < max(a, b)), reverse=b < a)
    points = [a, *cuts, b]
    return [(p, q, cap_at(min(p, q), coarse_mm)) for p, q in zip(points, points[1:], strict=False)]


def key_plan(world: Any, coarse_mm: int = COARSE_MM) -> list[Move]:
    """The keys that take the slave through the scripted expert's waypoints for `world`, to the
    millimetre (the finest step), slower low over the table (`CAREFUL`) and while the gripper
    holds something."""
    from studio.teleop.scripted import expert_for

    key_of = {(axis, sign > 0): key for key, (axis, sign, _) in JOG_KEYS.items()}
    step_key = {mm: key for key, mm in JOG_STEPS_MM.items()}
    start = world.T_base_slave_tcp()
    at_mm = np.round(start[:3, 3] * 1e3).astype(int)  # where the keys have put the target
    closed, step, moves = False, 0, list[Move]()
    for wp in expert_for(world).plan(start):
        goal_mm = np.round(wp.T_base_tcp[:3, 3] * 1e3).astype(int)
        order = (2, 0, 1) if goal_mm[2] > at_mm[2] else (0, 1, 2)  # up first, down last
        before = len(moves)
        for axis in order:
            pieces = _segments(int(at_mm[axis]), int(goal_mm[axis]), axis, at_mm[2], coarse_mm)
            for a, b, cap in pieces:
                for mm, n in steps_for(abs(b - a), min(cap, CAREFUL[0][1]) if closed else cap):
                    if mm != step:
                        moves.append(Move(step_key[mm], 1, 0.0))
                        step = mm
                    moves.append(Move(key_of[(axis, b > a)], n, 0.0))
            at_mm[axis] = goal_mm[axis]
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
        self.rtf = 1.0  # the bench's real-time factor, as the status bar gives it
        self.press_s: list[float] = []  # wall seconds each key press took to reach the page

    def read_rtf(self) -> float:
        """The status bar's real-time factor: a person sees the bench run slow and slows down
        with it, so the person's pace in simulated time does not depend on the machine."""
        m = RTF.search(self.status())
        self.rtf = min(max(float(m.group(1)) if m else 1.0, 0.1), 1.0)
        return self.rtf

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
        """Once per page: the page's "3D view: off" choice. In a browser
        without a GPU the page's main thread waits on every software-rendered 3D frame, so key
        presses queue there and reach the server in bursts (a burst of lift presses threw the
        bottle); the panes and the status bar, in frames of their own, keep showing the
        bench."""
        self.page.get_by_role("tab", name="Teleop").click()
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

    def press(self, m: Move, *, settle: bool = True) -> None:
        """Move `m`'s presses at a key's repeat rate, then its settling time, both simulated
        seconds turned into wall seconds by the real-time factor the status bar gives now (its
        clock, refreshed a few times a second, is too coarse to pace presses by, and a grasp
        held longer than it needs slips)."""
        self.read_rtf()  # the bench slows while the page and the arm move: so does the person
        for _ in range(m.presses):
            t0 = time.monotonic()
            self.page.keyboard.press(m.key)  # returns once the page has taken the key
            self.press_s.append(time.monotonic() - t0)
            if m.key not in JOG_STEPS_MM:  # a step key is pressed once, then the jog key
                time.sleep(max(0.0, PRESS_S / self.rtf - (time.monotonic() - t0)))
        if settle:
            time.sleep(m.settle_s / self.rtf)

    def run(self, moves: list[Move]) -> None:
        """The moves; the last one's settling on the bench's clock, as a person watches the
        task finish before stopping (it decides the episode's label)."""
        for m in moves[:-1]:
            self.press(m)
        if moves:
            self.press(moves[-1], settle=False)
            self.wait_sim(moves[-1].settle_s)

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
    person.press_s.clear()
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
        "presses": sum(m.presses for m in moves if m.key not in JOG_STEPS_MM),
        "rtf": person.rtf,
        "press_ms": 1e3 * statistics.median(person.press_s) if person.press_s else 0.0,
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
            ctx = launch(pw, profile, viewport=VIEWPORT)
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
        keys = ("episode_s", "wall_s", "sim_s", "expert_s")
        med = {k: statistics.median(r[k] for r in runs) for k in keys}
        tasks[scenario] = {
            "successes": sum(r["success"] for r in runs),
            "episodes": len(runs),
            "median_episode_s": med["episode_s"],
            "episode_over_expert": med["episode_s"] / med["expert_s"],
            "median_wall_s": med["wall_s"],
            "median_sim_s": med["sim_s"],
            "median_expert_s": med["expert_s"],
            "sim_over_expert": med["sim_s"] / med["expert_s"],
            "median_presses": statistics.median(r["presses"] for r in runs),
            "median_rtf": statistics.median(r["rtf"] for r in runs),
            "median_press_ms": statistics.median(r["press_ms"] for r in runs),
            "failed_seeds": [r["seed"] for r in runs if not r["success"]],
        }
    return {
        **tasks,
        "input": f"keyboard only (Playwright key presses, steps {COARSE_MM} mm down to 1 mm, "
        "3D view off)",
        "client": "Chromium via Playwright (headless, --disable-gpu)",
        "targets": {"successes": ">= 9/10 per task", "time": "median episode <= 2x the expert's"},
        "seeds": list(seeds),
        "rtf_note": "episode_s is the saved episode's simulated length; wall_s and sim_s run from "
        "Record to saved, wall_s at the machine's real-time factor; press_ms: wall time of one "
        "key press until the page took it (bench teleop-keys replays the plan at such intervals)",
    }

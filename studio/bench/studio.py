"""`safenight bench studio --json`: what a connected browser sees while the studio streams.

Starts the studio in this process (a temporary data directory, a free port, hot_cold), opens
the page in Debian's Chromium through Playwright (headless, `--disable-gpu`: software WebGL and
compositing, the issue's client; a 1400 x 2200 window, so that the three live panes are in
view, as a pane streams only then), and measures over windows, one with the bench still ("idle")
and one while the master's target moves along a 4 cm circle at 0.5 Hz as a gizmo drag would
move it ("teleop", the issue's condition; its figures are the top-level ones):
- pane_fps: new pictures per second each live pane's <img> loaded in the browser (the slowest;
  a picture counts once, however often the page re-creates its URL). The panes are frames fed
  by the pane stream (`pane_stream.py`) in a renderer process of their own;
- view_fps: frames per second the page's main thread drew (requestAnimationFrame callbacks; in
  this browser each one waits for the 3D frame);
- ws_bytes_per_s: websocket payload bytes per second received by the page (viser's messages);
- pane_bytes_per_s: JPEG bytes per second the pane stream served;
- rtf: simulated / wall time of the physics thread over the window;
- sensor_fps: frames the sensor thread rendered per second (server side);
- studio_cpu_cores: CPU time of this process (the studio's threads, and the bench's own light
  ones) per wall second.
More windows, the master moving in each: "teleop_panes_hidden" (the Train tab shown: no live pane in
view, so the views are not rendered) and "teleop_panes_hidden_rendered" (the same, the views
rendered all the same, as the studio did before), "teleop_3d_off" (the page's "3D view: off"
choice), "teleop_dpr05" (the page opened as `/?fixedDpr=0.5`, viser's fixed device-pixel ratio: a
quarter of the pixels in each 3D frame, which a software renderer's frame time follows), and
"teleop_gpu_pipeline" (a Chromium that keeps its GPU pipeline, run in software by SwiftShader,
`--use-angle=swiftshader` instead of `--disable-gpu`: composited as a desktop browser with a GPU
composites).
Then the Replay tab's side-by-side rollouts (mirror, seed 0, A filter on, B off; a tiny policy
trained one step on the synthetic source: the time does not depend on what it learned), run
on the studio's replay code with the 3D view on "replay" (`replay_s`: the bench holds, as it
does in use) and once with the view left on "live" (`replay_s_bench_running`: the bench keeps
stepping and rendering beside the rollouts, as every replay did before the bench held). Then
twice more with a page open (the first client's flags), as a user watches it:
`replay_s_browser` on the Replay tab's torch threads (`TORCH_THREADS`) and
`replay_s_browser_torch_threads_2` on two, torch's default on two cores.
Targets (the issue): pane_fps >= 15 with rtf >= 1.0 on a 2-core machine.
"""

from __future__ import annotations

import contextlib
import math
import socket
import sys
import tempfile
import threading
import time
from typing import Any

import numpy as np

from studio.errors import StudioError

CHROMIUM = "/usr/bin/chromium"
LIVE_PANES = ("rgb", "thermal", "depth")  # the Teleop tab's panes on the pane stream
# Tall enough for the three live panes to be in view at once: a pane streams only while in view.
VIEWPORT = {"width": 1400, "height": 2200}  # tall enough for the lowest live pane (depth)
ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    # shared memory in /tmp: a container's /dev/shm is often 64 MB, too small for the renderer
    "--disable-dev-shm-usage",
]
# The same browser with its GPU pipeline (GPU compositing, WebGL through ANGLE) run in software.
GPU_PIPELINE_ARGS = [a for a in ARGS if a != "--disable-gpu"] + [
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
]
# A pane update counts when its <img> has loaded a picture that differs from the one it showed
# before (compared on a 32x32 thumbnail): the page re-creates an image's blob URL on unrelated
# re-renders, so counting `src` changes alone would count the same picture again.
COUNT_PANE_UPDATES = """() => {
  window.__paneUpdates = new Map();
  const canvas = document.createElement('canvas');
  canvas.width = canvas.height = 32;
  const ctx = canvas.getContext('2d', {willReadFrequently: true});
  const last = new WeakMap();
  const onLoad = (img) => {
    ctx.drawImage(img, 0, 0, 32, 32);
    const px = ctx.getImageData(0, 0, 32, 32).data;
    let h = 0;
    for (let i = 0; i < px.length; i++) h = (Math.imul(h, 31) + px[i]) | 0;
    if (last.get(img) !== h) {
      last.set(img, h);
      window.__paneUpdates.set(img, (window.__paneUpdates.get(img) || 0) + 1);
    }
  };
  const watch = (img) => {
    if (img.__paneWatched) return;
    img.__paneWatched = true;
    img.addEventListener('load', () => onLoad(img));
  };
  document.querySelectorAll('img').forEach(watch);
  new MutationObserver((ms) => { for (const m of ms) {
    if (m.target.tagName === 'IMG') watch(m.target);
  }}).observe(document.body, {attributes: true, attributeFilter: ['src'], subtree: true});
}"""
READ_COUNTS = "() => Array.from(window.__paneUpdates.values()).sort((a, b) => b - a)"
COUNT_VIEW_FRAMES = """() => {
  window.__viewFrames = 0;
  if (window.__viewCounting) return;
  window.__viewCounting = true;
  const tick = () => { window.__viewFrames++; requestAnimationFrame(tick); };
  requestAnimationFrame(tick);
}"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def bench_studio(*, quick: bool = False) -> dict[str, Any]:
    # viser prints its address panel and "Server stopped" to stdout whatever `verbose` says:
    # on stderr, the command's stdout stays the one JSON object
    with contextlib.redirect_stdout(sys.stderr):
        return _bench_studio(quick=quick)


def _bench_studio(*, quick: bool) -> dict[str, Any]:
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        raise StudioError(
            "bench studio needs the `playwright` package (pip install -e '.[test]')"
        ) from None
    from studio.app.server import StudioServer
    from studio.sim.scene import WorldConfig

    window_s = 6.0 if quick else 20.0
    with tempfile.TemporaryDirectory(prefix="bench-studio-") as data:
        port = _free_port()
        app = StudioServer(port=port, data_dir=data, config=WorldConfig("hot_cold"))
        serving = threading.Thread(target=app.serve_forever, name="bench-serve", daemon=True)
        serving.start()
        received = [0]
        try:
            with (
                tempfile.TemporaryDirectory(prefix="bench-chromium-") as profile,
                tempfile.TemporaryDirectory(prefix="bench-chromium-gpu-") as profile_gpu,
                sync_playwright() as pw,
            ):
                page = _open(pw, profile, ARGS, port, received)
                windows = {"idle": measure(app, page, received, window_s)}
                moving = threading.Event()
                mover = threading.Thread(target=_move_master, args=(app, moving), daemon=True)
                mover.start()
                try:
                    windows["teleop"] = measure(app, page, received, window_s)
                    # the live panes out of view (another tab): the views are not rendered;
                    # then rendered all the same, as before 2026-12-22, for the comparison
                    page.get_by_role("tab", name="Train").click()
                    time.sleep(1.0)
                    windows["teleop_panes_hidden"] = measure(app, page, received, window_s)
                    wanted, app.sensors.frames_wanted = app.sensors.frames_wanted, lambda: True
                    windows["teleop_panes_hidden_rendered"] = measure(app, page, received, window_s)
                    app.sensors.frames_wanted = wanted
                    page.get_by_role("tab", name="Teleop").click()
                    time.sleep(2.0)  # the panes' streams open again
                    app._set_view("off")  # the "3D view: off" choice of the page
                    time.sleep(2.0)
                    windows["teleop_3d_off"] = measure(app, page, received, window_s)
                    app._set_view("live")
                    _goto(page, port, "/?fixedDpr=0.5")
                    windows["teleop_dpr05"] = measure(app, page, received, window_s)
                    page.context.close()
                    page = _open(pw, profile_gpu, GPU_PIPELINE_ARGS, port, received)
                    windows["teleop_gpu_pipeline"] = measure(app, page, received, window_s)
                    page.context.close()
                finally:
                    moving.set()
                    mover.join(timeout=5)
            replay = _replay_s(app)
            with (
                tempfile.TemporaryDirectory(prefix="bench-chromium-replay-") as profile,
                sync_playwright() as pw,
            ):
                page = _open(pw, profile, ARGS, port, received)
                replay.update(_replay_s_browser(app))
                page.context.close()
        finally:
            app.state.stop.set()
            serving.join(timeout=60)
    return {
        **windows["teleop"],
        "idle": windows["idle"],
        "teleop_panes_hidden": windows["teleop_panes_hidden"],
        "teleop_panes_hidden_rendered": windows["teleop_panes_hidden_rendered"],
        "teleop_3d_off": windows["teleop_3d_off"],
        "teleop_dpr05": windows["teleop_dpr05"],
        "teleop_gpu_pipeline": windows["teleop_gpu_pipeline"],
        **replay,
        "client": "Chromium via Playwright (headless, --disable-gpu: software WebGL + compositing)",
        "client_gpu_pipeline": "the same Chromium, GPU pipeline in software (SwiftShader)",
        "targets": {"pane_fps": ">= 15 (teleop)", "rtf": ">= 1.0"},
    }


def _replay_s(app: Any) -> dict[str, float]:
    """Wall seconds of one side-by-side replay, with the bench held and with it running."""
    from policy.config import preset
    from policy.data import SyntheticEpisodes
    from policy.train import train

    cfg = preset("tiny", steps=1, log_every=1, checkpoint_every=1)
    train(
        cfg, SyntheticEpisodes(2, horizon=cfg.model.horizon), app.data.runs / "bench", device="cpu"
    )

    def once(view: str) -> float:
        app._set_view(view)
        time.sleep(0.5)  # the physics thread sees the view within a poll
        return _one_replay_s(app)

    once("replay")  # warm-up: torch's first forward passes, the rigs' GL contexts
    running = once("live")
    held = once("replay")
    app._set_view("live")
    return {"replay_s": held, "replay_s_bench_running": running}


def _one_replay_s(app: Any) -> float:
    """Wall seconds of the replay tab's side-by-side run: mirror, seed 0, A filter on, B off."""
    from studio.sim.scene import WorldConfig

    t0 = time.perf_counter()
    app.replay._run(
        WorldConfig("mirror", seed=0), {"A": "bench", "B": "bench"}, {"A": True, "B": False}
    )
    return round(time.perf_counter() - t0, 2)


def _replay_s_browser(app: Any) -> dict[str, float]:
    """The held replay of `_replay_s` (its run, warm) with a page open: on the Replay tab's
    torch threads, and on two."""
    chosen = app.replay.torch_threads
    app._set_view("replay")
    time.sleep(0.5)
    out = {}
    try:
        for key, threads in (("replay_s_browser", chosen), ("replay_s_browser_torch_threads_2", 2)):
            app.replay.torch_threads = threads
            out[key] = _one_replay_s(app)
    finally:
        app.replay.torch_threads = chosen
        app._set_view("live")
    return out


def launch(
    pw: Any, profile: str, args: list[str] = ARGS, viewport: dict[str, int] = VIEWPORT
) -> Any:
    """Debian's Chromium, headless, through Playwright `pw`, with its profile in `profile`."""
    return pw.chromium.launch_persistent_context(
        profile, executable_path=CHROMIUM, headless=True, args=args, viewport=viewport
    )


def _open(pw: Any, profile: str, args: list[str], port: int, received: list[int]) -> Any:
    """A fresh Chromium with `args` on the studio's page, meshes uploaded and streaming."""
    ctx = launch(pw, profile, args)
    page = ctx.new_page()
    page.set_default_timeout(120_000)

    def on_ws(ws: Any) -> None:
        ws.on("framereceived", lambda payload: received.__setitem__(0, received[0] + len(payload)))

    page.on("websocket", on_ws)
    _goto(page, port, "/")
    return page


def _goto(page: Any, port: int, path: str) -> None:
    """Load the page, wait for the status bar and the three pane frames, let streaming settle."""
    page.goto(f"http://127.0.0.1:{port}{path}")
    page.get_by_text("RTF").first.wait_for()
    deadline = time.monotonic() + 60
    while len(pane_frames(page)) < 3:
        if time.monotonic() > deadline:
            raise StudioError("bench studio: the page's three pane frames did not load in 60 s")
        time.sleep(0.2)
    time.sleep(3.0)  # meshes uploaded, streaming steady


def pane_frames(page: Any, keys: tuple[str, ...] = LIVE_PANES) -> list[Any]:
    """The page's frames of panes `keys` (`pane_stream.py`), once forwarded to the pane stream
    (Playwright keeps reporting a forwarded srcdoc frame's url as about:srcdoc: ask the frame)."""
    found = []
    wanted = {f"/pane/{k}" for k in keys}
    for f in page.frames:
        if f is page.main_frame:
            continue
        try:
            if f.evaluate("() => location.pathname") in wanted:
                found.append(f)
        except Exception:  # a frame detached or navigating meanwhile
            continue
    return found


def _move_master(app: Any, stop: threading.Event) -> None:
    """A 4 cm circle at 0.5 Hz around the master's target, requested at 30 Hz (a gizmo drag)."""
    with app.state.lock:
        T0 = np.array(app.physics.session.master.T_base_target, dtype=float)
    t0 = time.perf_counter()
    while not stop.wait(1 / 30):
        a = 2 * math.pi * 0.5 * (time.perf_counter() - t0)
        T = T0.copy()
        T[:3, 3] += 0.04 * np.array([math.cos(a) - 1.0, math.sin(a), 0.0])
        app.state.request_target(T)
    app.state.request_target(T0)


def measure(app: Any, page: Any, received: list[int], window_s: float) -> dict[str, Any]:
    frames = pane_frames(page)
    for f in frames:
        f.evaluate(COUNT_PANE_UPDATES)
    page.evaluate(COUNT_VIEW_FRAMES)
    bytes0, frames0 = received[0], app.sensors.frames_rendered
    served0 = app.panes.bytes_served
    with app.state.lock:
        step0 = app.physics.session.step_index
    t0, cpu0 = time.perf_counter(), time.process_time()
    time.sleep(window_s)
    wall = time.perf_counter() - t0
    cpu = time.process_time() - cpu0  # the studio's threads (it serves in this process)
    with app.state.lock:
        step1 = app.physics.session.step_index
    view = page.evaluate("() => window.__viewFrames")
    counts = [c for f in frames for c in f.evaluate(READ_COUNTS)]
    bytes1, frames1 = received[0], app.sensors.frames_rendered
    served1 = app.panes.bytes_served
    panes = sorted(counts, reverse=True)[:3]
    return {
        "pane_fps": round(min(panes) / wall, 2) if len(panes) == 3 else 0.0,
        "pane_fps_each": [round(c / wall, 2) for c in panes],
        "view_fps": round(view / wall, 2),
        "ws_bytes_per_s": round((bytes1 - bytes0) / wall),
        "pane_bytes_per_s": round((served1 - served0) / wall),
        "rtf": round((step1 - step0) * 1e-3 / wall, 3),
        "sensor_fps": round((frames1 - frames0) / wall, 2),
        "studio_cpu_cores": round(cpu / wall, 2),
        "window_s": round(wall, 1),
    }

"""The studio page served by viser (127.0.0.1:8080 by default): one page, four tabs.

Threads (../shared/ARCHITECTURE.md, "Threads"): the physics thread owns `World.data` and steps
1 kHz paced to the wall clock (`physics.py`); the sensor thread renders from snapshots and
streams the panes (`streaming.py`, `pane_stream.py`: their own HTTP port, by default viser's
port + 1, outside viser's message queue); viser's callbacks only change requested state; the main
thread (`serve_forever`) shows notifications and the status bar, and on exit (Ctrl-C, SIGTERM)
finalises an open recording, stops training children and rollouts, and closes the server.
Tabs: `teleop_tab.py`, `dataset_tab.py`, `train_tab.py`, `replay_tab.py`.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

import viser

from recorder import Recorder, RecorderConfig
from studio.app import dataset_tab, gamepad, replay_tab
from studio.app.camera_presets import CameraPresets
from studio.app.control import Control, Shared, notify, set_value
from studio.app.dataset_tab import DatasetTab
from studio.app.live_scene import LiveScene
from studio.app.pane_stream import PaneStream
from studio.app.paths import DataDir
from studio.app.physics import PhysicsThread
from studio.app.recording import LiveRecording
from studio.app.replay_tab import ReplayTab
from studio.app.state import StudioState
from studio.app.streaming import PANE_HZ, SensorThread
from studio.app.teleop_tab import PANES, TeleopTab
from studio.app.train_tab import TrainTab
from studio.hardware.bench import BenchConfig
from studio.hardware.camera_rig import rig_factory
from studio.sim.scene import WorldConfig
from studio.teleop.leader import Leader
from studio.teleop.slave import Slave

log = logging.getLogger(__name__)
LOCAL_HOSTS = ("127.0.0.1", "localhost", "::1")
# "off" hides the 3D view: a browser without a GPU then spends its frames on the panes.
VIEWS = ("live", "episode", "replay", "off")
HIDES_BENCH = ("episode", "replay")
NOTICE_REPEAT_S = 3.0  # an identical message within this long is not shown again


class StudioServer:
    def __init__(
        self,
        *,
        host: str = "127.0.0.1",
        port: int = 8080,
        config: WorldConfig | None = None,
        data_dir: str | Path = "data",
        pane_hz: float = PANE_HZ,
        pane_port: int | None = None,
        bench: BenchConfig | None = None,
        recorder: RecorderConfig | None = None,
        leader: Leader | None = None,
        slave: Slave | None = None,
    ):
        if host not in LOCAL_HOSTS:
            log.warning("serving on %s: the page has no authentication", host)
        self.data = DataDir.at(data_dir)
        self.server = viser.ViserServer(
            host=host, port=port, label="Safe-Night Studio", verbose=False
        )
        self.server.initial_camera.position = (1.5, -2.1, 1.0)
        self.server.initial_camera.look_at = (0.25, -0.7, 0.25)
        # No shadow maps and no image-based lighting: viser applies incoming messages (the
        # panes too) once per drawn frame, and a browser without a GPU (software WebGL) draws a
        # frame of the arms lit by the default HDRI in ~4x the time it takes with plain lights
        # (measured: 14 vs 45 frames/s idle, 1.8 vs 7.8 while the arm moves). A hemisphere
        # light gives back the ambient fill the environment map provided.
        self.server.scene.configure_default_lights(cast_shadow=False)
        self.server.scene.configure_environment_map(None)
        self.server.scene.add_light_hemisphere(
            "/lights/fill", sky_color=(255, 255, 255), ground_color=(150, 150, 160), intensity=2.0
        )
        if pane_port is None:
            pane_port = port + 1 if 0 < port < 65535 else 0
        keys = (*(k for k, _ in PANES), *dataset_tab.PANE_KEYS, *replay_tab.PANE_KEYS)
        self.panes = PaneStream(keys, host=host, port=pane_port)
        self.state = StudioState()
        self.control = Control(self.server)
        self._yours: dict[int, tuple[Any, Any]] = {}  # client -> its own line, Take control
        cfg = config or WorldConfig("hot_cold")
        self.recording = LiveRecording(
            Recorder.create(self.data.episodes, config=recorder or RecorderConfig()), self._saved
        )
        self.physics = PhysicsThread(self.state, cfg, self.recording, leader, slave)
        gui = self.server.gui
        self.status = gui.add_markdown("starting...")
        self._shown: dict[tuple[str, str, int | None], float] = {}
        self.control_md = gui.add_markdown("")
        self.view = gui.add_dropdown("3D view", VIEWS, initial_value="live")
        self.camera = CameraPresets(self.server)  # moves only the clicking client's camera
        tabs = gui.add_tab_group()
        with tabs.add_tab("Teleop", viser.Icon.HAND_FINGER):
            self.teleop = TeleopTab(self.server, self.state, self.control, cfg, self.panes)
        with tabs.add_tab("Dataset", viser.Icon.DATABASE):
            self.dataset = DatasetTab(self.server, self.state, self.control, self.data, self.panes)
        with tabs.add_tab("Train", viser.Icon.BRAIN):
            self.train = TrainTab(self.server, self.state, self.control, self.data)
        with tabs.add_tab("Replay", viser.Icon.PLAYER_PLAY):
            self.replay = ReplayTab(self.server, self.state, self.control, self.data, self.panes)
        self.live = LiveScene(self.server)
        self.sensors = SensorThread(
            self.state,
            self.physics,
            self.recording,
            [self.live, self.teleop, self.camera],
            pane_hz=pane_hz,
            rig_factory=rig_factory(bench),
            frames_wanted=self.teleop.wants_frames,
        )
        self.dataset.on_view = lambda: self._set_view("episode")
        self.replay.on_view = lambda: self._set_view("replay")
        self.replay.on_takeover = lambda: self._set_view("live")
        self.train.on_finished = self.replay.refresh_runs
        self._wire()

    def _show_control(self, holder: int | None) -> None:
        for cid, (you, take) in list(self._yours.items()):
            held = cid == holder
            state = "you hold control" if held else f"watching (client {holder} holds control)"
            you.content = f"You are client **{cid}** · {state}"
            take.visible = not held

    def _wire(self) -> None:
        self.control.on_change(  # first: a client may have connected while the page was built
            lambda holder: setattr(self.control_md, "content", f"Control: client **{holder}**")
        )

        @self.server.on_client_connect
        def _(client: viser.ClientHandle) -> None:
            cid = client.client_id
            # each client's own line and button: the holder is not offered control it has
            you = client.gui.add_markdown(f"You are client **{cid}**", order=-1)
            take = client.gui.add_button(
                "Take control", icon=viser.Icon.STEERING_WHEEL, order=-0.9, visible=False
            )
            take.on_click(lambda _: self.control.take(cid))
            client.gui.add_html(gamepad.frame_html(cid, self.panes), order=-0.8)
            self._yours[cid] = (you, take)
            self.control.connected(cid)
            self._show_control(self.control.holder)

        @self.server.on_client_disconnect
        def _(client: viser.ClientHandle) -> None:
            self._yours.pop(client.client_id, None)
            if self.control.disconnected(client.client_id) and self.recording.sink is not None:
                log.info("the controlling client left mid-recording: saving the episode")
                self.state.request_record("stop")

        self.control.on_change(self._show_control)
        self.panes.on_gamepad = gamepad.GamepadInput(
            self.state, self.control, operator=self.teleop.operator_name
        )

        # the 3D view is everyone's: only the holder switches it (a watcher's pick is put back)
        self._view = Shared(self.view, self.control, lambda e: self._apply_view(self.view.value))

    def _set_view(self, mode: str) -> None:
        set_value(self.view, mode)  # server-side: fires _apply_view

    def _apply_view(self, mode: str) -> None:
        # an episode or a replay in the 3D view: the bench holds (physics.py), so the review and
        # the replay's rollouts are not slowed by a robot nobody sees; "off" keeps the panes live
        if mode in HIDES_BENCH:
            self.state.bench_hidden.set()
        else:
            self.state.bench_hidden.clear()
        self.live.visible = mode == "live"
        self.teleop.gizmo.visible = mode == "live"
        self.dataset.set_visible(mode == "episode")
        self.replay.set_visible(mode == "replay")

    def _saved(self, what: str, message: str) -> None:
        """(saver thread) an episode was saved, discarded, or failed to save."""
        color = "red" if what == "error" else "green"
        self.state.notify(f"Episode {what}", message, color=color)
        self.state.dataset_changed.set()

    def _status_line(self) -> str:
        s = self.state.get_status()
        rec = (
            f'<span class="sn-rec">REC {s.episode_s:5.1f} s</span>'
            if s.recording == "recording"
            else s.recording
        )
        if s.held:
            rec += f" · bench held while the 3D view shows the {self.view.value} (pick live)"
        task = "**task done ✓**" if s.task_done else "task: not yet"
        if s.touching:
            task += f" · **touching** {s.touching}"
        guard = (
            f" · filter on: {s.filter_interventions} readings changed" if s.safety_filter else ""
        )
        if not s.clutch_engaged:
            guard += " · **clutch open** (C engages)"
        if s.nearest_pair:
            guard += f" · nearest obstacle {s.nearest_obstacle_m * 100:.1f} cm ({s.nearest_pair})"
        # no view is rendered while no pane is in view and nothing records (streaming.py)
        panes = f"panes {s.pane_fps:4.1f} fps" if s.pane_fps > 0 else "panes not in view"
        return (
            f"**{s.scenario}** / {s.variant} / {s.lighting} — *{s.prompt}* · {task}{guard}  \n"
            f"sim t {s.sim_time_s:7.2f} s · RTF {s.rtf:4.2f} · master {s.master_hz:4.0f} Hz · "
            f"slave {s.slave_hz:5.0f} Hz · {panes} · recording: {rec}"
        )

    # ---- lifetime ----------------------------------------------------------------------------
    def start(self) -> None:
        self.physics.start()
        self.sensors.start()

    def poll(self) -> None:
        """(main thread) notifications, status bar, dataset refresh, job progress."""
        now = time.monotonic()
        self._shown = {k: t for k, t in self._shown.items() if now - t < NOTICE_REPEAT_S}
        while not self.state.notices.empty():
            n = self.state.notices.get_nowait()
            key = (n.title, n.body, n.client_id)
            if key in self._shown:  # the same message again (a refused drag sends many): once
                continue
            self._shown[key] = now
            notify(self.server, n.title, n.body, client_id=n.client_id, color=n.color)
        self.status.content = self._status_line()
        if self.state.dataset_changed.is_set():
            self.state.dataset_changed.clear()
            self.dataset.request_refresh()
        self.train.poll()
        self.replay.poll()

    def serve_forever(self) -> None:
        self.start()
        try:
            while self.physics.is_alive() and self.sensors.is_alive():
                self.poll()
                time.sleep(0.25)
            if not self.state.stop.is_set():
                log.error("a studio thread stopped; shutting down")
        finally:
            self.close()

    def close(self) -> None:
        """Finalise an open recording, stop training and rollouts, stop serving. Idempotent."""
        self.state.stop.set()
        self.train.close()
        self.replay.close()
        self.dataset.close()
        for t in (self.physics, self.sensors):
            if t.is_alive():
                t.join(timeout=10)
        self.recording.close()
        self.panes.close()
        self.server.stop()

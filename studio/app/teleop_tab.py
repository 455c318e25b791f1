"""The Teleop tab: scenario pickers, a gizmo on the slave's target (world axes), the keyboard
jog (`keyboard`: world axes, turns, jog steps, the clutch) and joint sliders, the gripper,
Record / Stop / Discard (keys R and G), and the live RGB / thermal / depth panes with legends.

The panes are frames fed by `pane_stream.PaneStream`, outside viser's message queue (that
module says why); the legends are viser HTML elements, refreshed every `LEGEND_EVERY_S`.

Callbacks only change requested state (`StudioState.request_*`); the physics thread applies it.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import viser
import viser.transforms as vtf

from studio.app.assets import legend_html
from studio.app.control import Control, Shared, set_value
from studio.app.fields import CheckedNumber
from studio.app.keyboard import KEYS_MD, KeyboardJog
from studio.app.pane_stream import PaneStream
from studio.app.paths import clean_text
from studio.app.state import StudioState
from studio.app.streaming import LiveFrame
from studio.errors import StudioError
from studio.sim.scenarios import REGISTRY
from studio.sim.scene import LIGHTINGS, SEED_MAX, World, WorldConfig
from studio.sim.sensors import DEPTH_CLIP_M, CameraModel

DRAWN = "(drawn by seed)"
JOG_STEP_MM = (1, 50)  # accepted jog steps [mm]
JOG_STEP_DEFAULT_MM = 10
JOG_TURN_DEG = (1, 45)  # accepted turns per Shift+key [deg]
JOG_TURN_DEFAULT_DEG = 5
LEGEND_EVERY_S = 0.5
PANES = (("rgb", "RGB"), ("thermal", "Thermal (Iron)"), ("depth", "Depth (Turbo, 0-5 m)"))
# The gizmo sits on the slave's target ghost: the master's target in its base frame is the
# slave's tool target in the slave's, and the slave's base is the world origin.
T_WORLD_SLAVE_BASE = np.eye(4)


def _T(wxyz: Any, position: Any) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = vtf.SO3(np.asarray(wxyz, dtype=float)).as_matrix()
    T[:3, 3] = position
    return T


class TeleopTab:
    def __init__(
        self,
        server: viser.ViserServer,
        state: StudioState,
        control: Control,
        cfg: WorldConfig,
        panes: PaneStream,
    ):
        self.server, self.state, self.control = server, state, control
        self.stream = panes
        gui = server.gui
        cls = REGISTRY[cfg.scenario]
        with gui.add_folder("Scenario"):
            self.scenario = gui.add_dropdown("Scenario", sorted(REGISTRY), initial_value=cls.name)
            self.variant = gui.add_dropdown("Variant", cls.variants)
            self.prompt = gui.add_dropdown("Prompt", (DRAWN, *cls.prompts), initial_value=DRAWN)
            self.lighting = gui.add_dropdown("Lighting", LIGHTINGS, initial_value=cfg.lighting)
            seed = gui.add_number("Seed", initial_value=cfg.seed, step=1)
            self.seed = CheckedNumber(
                seed, what="Seed", lo=0, hi=SEED_MAX, notify=self._notify_client
            )
            self.reset = gui.add_button("Reset with a new seed", icon=viser.Icon.REFRESH)
        with gui.add_folder("Operate"):
            self.operator = gui.add_text("Operator", initial_value="operator")
            self.gripper = gui.add_button("Close gripper (G)", icon=viser.Icon.HAND_GRAB)
            self.record = gui.add_button("Record (R)", color="red", icon=viser.Icon.PLAYER_RECORD)
            self.stop = gui.add_button("Stop and save", icon=viser.Icon.PLAYER_STOP)
            self.discard = gui.add_button("Discard", icon=viser.Icon.TRASH)
            keys = (
                "keys I/K forward/back, J/L left/right, U/O up/down (world axes); keys 1-5 set it"
            )
            self.jog_step = self._number("Jog step [mm]", JOG_STEP_DEFAULT_MM, JOG_STEP_MM, keys)
            turns = "Shift + I/K, J/L, U/O: turn the tool about world x, y, z"
            self.jog_turn = self._number(
                "Jog turn [deg]", JOG_TURN_DEFAULT_DEG, JOG_TURN_DEG, turns
            )
            self.keys_md = gui.add_markdown(KEYS_MD)
            self.clutch = gui.add_button(
                "Clutch: engaged (C)",
                hint="open, no input moves the arm; engaged again, the target starts where the "
                "master is",
            )
            self.gizmo_turns = gui.add_checkbox(
                "Gizmo rings",
                initial_value=False,
                hint="show the gizmo's rotation rings (hidden: a drag only moves the tool)",
            )
            self.safety = gui.add_checkbox(
                "Safety filter (CBF)",
                initial_value=False,
                hint="the slave follows the master's tool through the CBF-QP filter: it stops "
                "at every obstacle while the master goes on; recorded on /safety/filter",
            )
        with gui.add_folder("Master joints", expand_by_default=False):
            self.joints = [
                gui.add_slider(f"J{i + 1} [rad]", min=-2.9, max=2.9, step=0.01, initial_value=0.0)
                for i in range(7)
            ]
            self.read_joints = gui.add_button("Read the master's joints")
        with gui.add_folder("Cameras"):
            self.panes = {}
            self.legends = {}
            for key, label in PANES:
                self.panes[key] = gui.add_html(self.stream.pane_html(key, label, 1.0))
                if key == "thermal":
                    self.legends[key] = gui.add_html(legend_html("iron", 20, 40, "°C", "LWIR"))
                if key == "depth":
                    self.legends[key] = gui.add_html(
                        legend_html("turbo", 0.0, DEPTH_CLIP_M, "m", "Depth")
                    )
        self.gizmo = server.scene.add_transform_controls(
            "/master_target", scale=0.25, line_width=3.0, depth_test=False, disable_rotations=True
        )
        # the target's orientation when the gizmo was last put back in world axes
        self._R_world_target_ref = np.eye(3)
        self._record_key = gui.add_command("Record / stop", hotkey="R")
        self._gripper_key = gui.add_command("Toggle the gripper", hotkey="G")
        self.keys = KeyboardJog(server, state, control, self.jog_step, self.jog_turn)
        self._legend_t = 0.0
        self._master_q = np.zeros(7)
        self._master_qadr: np.ndarray | None = None
        self._wire()

    # ---- callbacks: requests only ------------------------------------------------------------
    def _wire(self) -> None:
        allowed = self.control.allowed

        @self.scenario.on_update
        def _(e: Any) -> None:
            cls = REGISTRY[self.scenario.value]
            self.variant.options = cls.variants
            self.prompt.options = (DRAWN, *cls.prompts)
            if allowed(e):
                self._request_world()

        def world_changed(e: Any) -> None:
            if allowed(e):
                self._request_world()

        for handle in (self.variant, self.prompt, self.lighting):
            handle.on_update(world_changed)

        @self.reset.on_click
        def _(e: Any) -> None:
            if allowed(e):
                self.seed.set((self.seed.value + 1) % (SEED_MAX + 1))
                self._request_world()

        @self.gizmo.on_update
        def _(e: Any) -> None:
            if not allowed(e):
                with self.state.lock:
                    self.state.master_target_version += 1  # back on the held target
                return
            # the gizmo is drawn in world axes: its rotation is a turn of the held orientation
            T_world = _T(self.gizmo.wxyz, self.gizmo.position)
            T_world[:3, :3] = T_world[:3, :3] @ self._R_world_target_ref
            self.state.request_target(np.linalg.inv(T_WORLD_SLAVE_BASE) @ T_world)

        def rings(e: Any) -> None:
            self.gizmo.disable_rotations = not self.gizmo_turns.value

        self._rings = Shared(self.gizmo_turns, self.control, rings)
        # only the client in control switches the filter; a watcher's click is put back
        self._safety = Shared(
            self.safety, self.control, lambda e: self.state.request_safety_filter(self.safety.value)
        )

        def toggle_gripper(e: Any) -> None:
            if allowed(e):
                self.state.request_gripper(not self.state.get_status().gripper_closed)

        self.gripper.on_click(toggle_gripper)
        self._gripper_key.on_trigger(toggle_gripper)

        self.clutch.on_click(self.keys.toggle_clutch)

        def start(e: Any) -> None:
            if not allowed(e):
                return
            try:
                operator = clean_text(self.operator.value, what="operator name")[:64]
            except StudioError as exc:
                self.state.notify("Not recording", str(exc), client_id=e.client_id)
                return
            self.state.request_record("start", operator=operator or "browser")

        self.record.on_click(start)

        @self.stop.on_click
        def _(e: Any) -> None:
            if allowed(e):
                self.state.request_record("stop")

        @self.discard.on_click
        def _(e: Any) -> None:
            if allowed(e):
                self.state.request_record("discard")

        @self._record_key.on_trigger
        def _(e: Any) -> None:
            if self.state.get_status().recording in ("recording", "waiting"):
                if allowed(e):
                    self.state.request_record("stop")
            else:
                start(e)

        def joints_moved(e: Any) -> None:
            if allowed(e):
                self.state.request_joints(np.array([s.value for s in self.joints]))

        for slider in self.joints:
            slider.on_update(joints_moved)

        @self.read_joints.on_click
        def _(e: Any) -> None:
            for s, q in zip(self.joints, self._master_q, strict=True):
                set_value(s, round(float(q), 2))  # server-side: fires no request

    def operator_name(self) -> str:
        """The Operator field as a catalogue name ("browser" if it is not one)."""
        try:
            return clean_text(self.operator.value, what="operator name")[:64] or "browser"
        except StudioError:
            return "browser"

    def _number(
        self, label: str, initial: int, bounds: tuple[int, int], hint: str
    ) -> CheckedNumber:
        handle = self.server.gui.add_number(label, initial_value=initial, step=1, hint=hint)
        lo, hi = bounds
        return CheckedNumber(handle, what=label, lo=lo, hi=hi, notify=self._notify_client)

    def _notify_client(self, title: str, body: str, client_id: Any) -> None:
        self.state.notify(title, body, client_id=client_id)

    def _request_world(self) -> None:
        prompt = None if self.prompt.value == DRAWN else self.prompt.value
        cls = REGISTRY[self.scenario.value]
        variant = self.variant.value if self.variant.value in cls.variants else None
        if prompt is not None and prompt not in cls.prompts:
            prompt = None
        self.state.request_world(
            WorldConfig(
                cls.name,
                seed=self.seed.value,
                variant=variant,
                prompt=prompt,
                lighting=self.lighting.value,
            )
        )

    # ---- live view (sensor thread) -----------------------------------------------------------
    def rebuild(self, world: World, cameras: dict[str, CameraModel]) -> None:
        cam = cameras.get("rgb")
        if cam is not None:
            for key, label in PANES:
                html = self.stream.pane_html(key, label, cam.width / cam.height)
                if self.panes[key].content != html:  # a new element reloads its frame
                    self.panes[key].content = html
        self._master_qadr = np.array([world.model.joint(j).qposadr[0] for j in world.master.joints])
        for s, lo_hi in zip(self.joints, world.model.jnt_range[:7], strict=False):
            s.min, s.max = float(lo_hi[0]), float(lo_hi[1])

    def wants_frames(self) -> bool:
        """Whether a page shows one of the live panes now (else the views need no rendering)."""
        return any(self.stream.watched(key) for key, _ in PANES)

    def show(self, live: LiveFrame) -> None:
        f = live.frames
        if f is not None:
            self.stream.publish({"rgb": f.rgb, "thermal": f.thermal_rgb, "depth": f.depth_rgb})
        if live.T_world_target is not None:
            T = live.T_world_target
            self.gizmo.position = T[:3, 3]
            self.gizmo.wxyz = (1.0, 0.0, 0.0, 0.0)  # world axes, whatever the tool's turn
            self._R_world_target_ref = T[:3, :3].copy()
        now = time.monotonic()
        if now - self._legend_t >= LEGEND_EVERY_S:
            self._legend_t = now
            if f is not None:
                lo, hi = np.percentile(f.thermal_c[::4, ::4], (0.5, 99.5))
                self.legends["thermal"].content = legend_html("iron", lo, hi, "°C", "LWIR")
            st = self.state.get_status()
            self.gripper.label = "Open gripper (G)" if st.gripper_closed else "Close gripper (G)"
            self.clutch.label = f"Clutch: {'engaged' if st.clutch_engaged else 'open'} (C)"
            self.record.disabled = st.recording in ("recording", "waiting")
            self.stop.disabled = self.discard.disabled = st.recording != "recording"
        if self._master_qadr is not None:
            self._master_q = live.snapshot.qpos[self._master_qadr].copy()

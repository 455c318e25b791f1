"""The Replay tab: one or two checkpoints, closed-loop, side by side, each through the CBF-QP
safety filter when its box is ticked (`studio.eval.rollout.Rollout`, the lead's module).

Both rollouts advance one 100 ms policy tick in turn, so their clocks stay together. Overlays
per side (`replay_view.py`): proposed vs executed EE motion (orange / green arrows), collision
spheres coloured by h, the binding constraints lit up; under the scrubber, an intervention
timeline (||dq_safe - dq_nominal|| per tick). Rollouts are recorded to DATA/replays with the
`/safety/filter` topic (the Dataset tab's "replays" folder, and Foxglove).

*Take over* (per side, while it runs or once it has ended, until the next run; HG-DAgger's
takeover): the replay stops there, that rollout's world goes onto the live bench as it is
(objects where the policy left them), the
master placed at the slave's last set point so neither jumps, and the bench records a
correction episode (operator `correction`, the checkpoint and `corrects` in its metadata) in
DATA/episodes until *Stop and save*; drive it with any Teleop input. `safenight train
--correction-weight` weights such episodes.

The policy runs on `TORCH_THREADS` torch threads. With a page open on the same two cores
(Chromium drawing the 3D view in software), torch's default two-thread pool spent its time
waiting for a core it did not get: a side-by-side mirror replay took 64.2 s at two threads and
8.2 s at one (`safenight bench studio`: `replay_s_browser_torch_threads_2` vs
`replay_s_browser`; with no page open, 6.4-7.3 s at either).
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import viser

from recorder import Recorder, RecorderConfig
from studio.app.control import Control, from_client, set_value
from studio.app.fields import CheckedNumber
from studio.app.jobs import Worker
from studio.app.pane_stream import PaneStream
from studio.app.paths import DataDir
from studio.app.replay_view import ReplaySide
from studio.app.state import StudioState, Takeover
from studio.app.training import finished_runs
from studio.sim.scenarios import REGISTRY
from studio.sim.scene import LIGHTINGS, SEED_MAX, WorldConfig

log = logging.getLogger(__name__)
NONE = "(none)"
PANE_KEYS = ("replay_A", "replay_B")  # on the pane stream: RGB | thermal of each side
OFFSETS_M = {"A": (0.0, -0.9, 0.0), "B": (0.0, 0.9, 0.0)}
TORCH_THREADS = 1


class ReplayTab:
    def __init__(
        self,
        server: viser.ViserServer,
        state: StudioState,
        control: Control,
        data: DataDir,
        panes: PaneStream,
    ):
        self.server, self.state, self.control, self.data = server, state, control, data
        self.stream = panes
        self.on_view: Callable[[], None] = lambda: None
        self.on_takeover: Callable[[], None] = lambda: None  # the bench back in the 3D view
        self._takeover: str | None = None  # the side the operator asked to take over
        # the last replay's rollouts, each side's (run name, conditions, rollout): an ended one
        # can still be taken over, from where the policy left it
        self._ended: dict[str, tuple[str, WorldConfig, Any]] = {}
        self.worker = Worker("replay", state)
        self.sides: dict[str, ReplaySide] = {}
        self.torch_threads = TORCH_THREADS
        self._visible = False
        self._cancel = threading.Event()
        self._progress = (0, 1)
        gui = server.gui
        self.ckpt: dict[str, Any] = {}
        self.filter_on: dict[str, Any] = {}
        self.take: dict[str, Any] = {}
        for side in ("A", "B"):
            with gui.add_folder(f"Rollout {side}"):
                self.ckpt[side] = gui.add_dropdown("Checkpoint", (NONE,))
                self.filter_on[side] = gui.add_checkbox("Safety filter", initial_value=side == "A")
                self.take[side] = gui.add_button(
                    f"Take over {side}",
                    disabled=True,
                    icon=viser.Icon.HAND_STOP,
                    hint="stop the replay here and drive this rollout's arm yourself, recorded "
                    "as a correction episode until Stop and save",
                )
        with gui.add_folder("Conditions"):
            self.scenario = gui.add_dropdown("Scenario", sorted(REGISTRY), initial_value="mirror")
            self.variant = gui.add_dropdown("Variant", REGISTRY["mirror"].variants)
            seed = gui.add_number("Seed", initial_value=0, step=1)
            self.seed = CheckedNumber(
                seed,
                what="Seed",
                lo=0,
                hi=SEED_MAX,
                notify=lambda t, m, c: self.state.notify(t, m, client_id=c),
            )
            self.lighting = gui.add_dropdown("Lighting", LIGHTINGS, initial_value="normal")
        self.run_btn = gui.add_button("Run side by side", icon=viser.Icon.PLAYER_PLAY)
        self.stop_btn = gui.add_button("Stop", disabled=True, icon=viser.Icon.PLAYER_STOP)
        self.bar = gui.add_progress_bar(0.0)
        self.info = gui.add_markdown("*Train a policy in the Train tab, then pick it here.*")
        self.time = gui.add_slider("Time [s]", min=0.0, max=1.0, step=0.1, initial_value=0.0)
        self.timeline = gui.add_uplot(
            (np.zeros(1), np.zeros(1), np.zeros(1)),
            (
                {"label": "t [s]"},
                {"label": "A intervention [rad]", "stroke": "#d9480f", "width": 2},
                {"label": "B intervention [rad]", "stroke": "#1c7ed6", "width": 2},
            ),
            title="Filter interventions",
            scales={"x": {"time": False}},
            aspect=2.0,
        )
        self.panes = {
            s: gui.add_html(panes.pane_html(f"replay_{s}", f"{s}: RGB | thermal", 2.0))
            for s in "AB"
        }
        self._wire()
        self.refresh_runs()

    def _wire(self) -> None:
        @self.scenario.on_update
        def _(e: Any) -> None:
            self.variant.options = REGISTRY[self.scenario.value].variants

        @self.run_btn.on_click
        def _(e: Any) -> None:
            if not self.control.allowed(e):
                return
            runs = {s: self.ckpt[s].value for s in "AB" if self.ckpt[s].value != NONE}
            if "A" not in runs:
                self.state.notify(
                    "Replay", "pick a checkpoint for rollout A", client_id=e.client_id
                )
                return
            cls = REGISTRY[self.scenario.value]
            variant = self.variant.value if self.variant.value in cls.variants else None
            cfg = WorldConfig(
                cls.name, seed=self.seed.value, variant=variant, lighting=self.lighting.value
            )
            filters = {s: bool(self.filter_on[s].value) for s in runs}
            self._cancel.clear()
            self._takeover = None
            self._ended.clear()
            self.run_btn.disabled, self.stop_btn.disabled = True, False
            self.worker.submit(
                "Replay", lambda: self._run(cfg, runs, filters), client_id=e.client_id
            )
            self.on_view()

        @self.stop_btn.on_click
        def _(e: Any) -> None:
            if self.control.allowed(e):
                self._cancel.set()

        def take_over(side: str) -> Callable[[Any], None]:
            def on_click(e: Any) -> None:
                if not self.control.allowed(e):
                    return
                ended = self._ended.pop(side, None)
                if ended is not None:  # the replay is over: from where its policy left it
                    self._ended.clear()  # the bench takes one world; the others' are stale
                    self._disable_takeover()
                    self.worker.submit("Take over", lambda: self._hand_over(side, *ended))
                else:
                    self._takeover = side
                    self._cancel.set()

            return on_click

        for side in "AB":
            self.take[side].on_click(take_over(side))

        @self.time.on_update
        @from_client
        def _(e: Any) -> None:
            self.worker.latest("seek", "Seek", lambda: self._show_at(self.time.value))

    def refresh_runs(self) -> None:
        names = tuple(p.name for p in finished_runs(self.data.runs))
        for side in "AB":
            current = self.ckpt[side].value
            self.ckpt[side].options = (NONE, *names)
            if current in names:
                set_value(self.ckpt[side], current)
            elif side == "A" and names:
                set_value(self.ckpt[side], names[0])

    # ---- worker ------------------------------------------------------------------------------
    def _run(self, cfg: WorldConfig, runs: dict[str, str], filters: dict[str, bool]) -> None:
        import torch  # deferred to the first replay

        from policy.inference import Policy
        from studio.eval.rollout import Rollout

        torch.set_num_threads(self.torch_threads)  # the process's torch: only replays use it

        for side in self.sides.values():
            side.remove()
        self.sides.clear()
        rollouts: dict[str, Any] = {}
        recorders: dict[str, Recorder] = {}
        try:
            for s, name in runs.items():
                run_dir = self.data.child(self.data.runs, name)
                policy = Policy.load(run_dir)
                recorders[s] = Recorder.create(self.data.replays, config=RecorderConfig())
                rollouts[s] = Rollout(
                    replace(cfg, thermal_gain=policy.thermal_gain),  # as its episodes were
                    policy,
                    filter_on=filters[s],
                    recorder=recorders[s],
                    operator=f"policy:{name}",
                    checkpoint=str(Path("runs") / name),
                )
                self.sides[s] = ReplaySide(
                    self.server,
                    s,
                    rollouts[s].world,
                    rollouts[s].guard,
                    offset_m=OFFSETS_M[s],
                    visible=self._visible,
                )
            limit = max(r.time_limit_s for r in rollouts.values())
            while not self._cancel.is_set() and not all(r.done for r in rollouts.values()):
                for s, r in rollouts.items():
                    if r.done:
                        continue
                    r.rig.make_current()  # two rigs on this thread: bind this one's context
                    step = r.step()
                    tick = self.sides[s].record(
                        step.t_ns / 1e9,
                        step.q,
                        step.result,
                        filters[s],
                        step.frames,
                        step.touched_m,
                    )
                    self.sides[s].show(tick)
                    self._pane(s, tick)
                self._progress = (max(r.step_index for r in rollouts.values()), int(limit * 1000))
                self._plot()
                for s in rollouts:
                    if self.take[s].disabled:  # sent once
                        self.take[s].disabled = False
            outcomes = {}
            for s, r in rollouts.items():
                summary = recorders[s].save_episode()
                outcomes[s] = r.outcome(summary.episode_id)
            self.info.content = "  \n".join(
                f"**{s}** ({runs[s]}, filter {'on' if filters[s] else 'off'}): "
                f"{'success' if o.success else 'no success'}, {o.steps} ticks, "
                f"{o.interventions} interventions, violations: {o.violations} ms with the "
                f"real arm inside an obstacle (deepest {o.penetration_m * 1e3:.1f} mm, MuJoCo), "
                f"{o.model_violations} by the filter's model; "
                f"h_min {o.h_min_m * 100:.1f} cm (model), {o.episode_id}"
                for s, o in outcomes.items()
            ) + ("  \n*stopped early*" if self._cancel.is_set() else "")
            taken = self._takeover if self._takeover in rollouts else None
            if taken is not None:
                self._hand_over(taken, runs[taken], cfg, rollouts[taken])
            else:
                self._ended = {s: (runs[s], cfg, r) for s, r in rollouts.items()}
            self.time.max = max(0.1, round(max(o.duration_s for o in outcomes.values()), 1))
            set_value(self.time, self.time.max)
            self.state.dataset_changed.set()
            self.state.notify("Replay finished", "recorded to the replays folder", color="green")
        finally:
            for r in rollouts.values():
                r.close()
            for rec in recorders.values():
                rec.finalize()
            self.run_btn.disabled, self.stop_btn.disabled = False, True
            if not self._ended:
                self._disable_takeover()

    def _disable_takeover(self) -> None:
        for button in self.take.values():
            button.disabled = True

    def _hand_over(self, side: str, name: str, cfg: WorldConfig, rollout: Any) -> None:
        """Rollout `side`'s world onto the live bench, recorded as a correction from here."""
        t_s = rollout.step_index * 1e-3
        start_q = rollout.q_command if rollout.q_command is not None else rollout.world.slave_q()
        checkpoint = str(Path("runs") / name)
        self.state.request_takeover(
            Takeover(
                world=rollout.world,
                start_q=start_q,
                checkpoint=checkpoint,
                corrects=f"{checkpoint} seed {cfg.seed} at {t_s:.1f} s (taken over by hand)",
            )
        )
        self.info.content += f"  \n**Taken over** at {t_s:.1f} s: drive it, then *Stop and save*"
        self.on_takeover()
        self.state.notify(
            "Taken over",
            f"rollout {side} at {t_s:.1f} s is on the live bench, recording a correction",
            color="green",
        )

    def _pane(self, side: str, tick: Any) -> None:
        if tick.rgb is not None and tick.thermal is not None:
            self.stream.publish(
                {f"replay_{side}": np.concatenate([tick.rgb, tick.thermal], axis=1)}
            )

    def _plot(self) -> None:
        series = {s: side.ticks for s, side in self.sides.items()}
        longest = max(series.values(), key=len)
        t = np.array([k.t_s for k in longest], float)

        def values(s: str) -> np.ndarray:
            v = np.array([k.intervention_rad for k in series.get(s, [])], float)
            return np.pad(v, (0, len(t) - len(v)), constant_values=np.nan)

        if len(t):
            self.timeline.data = (t, values("A"), values("B"))

    def _show_at(self, t_s: float) -> None:
        for s, side in self.sides.items():
            tick = side.tick_at(t_s)
            if tick is not None:
                side.show(tick)
                self._pane(s, tick)

    def poll(self) -> None:
        done, total = self._progress
        set_value(self.bar, min(100.0, 100.0 * done / max(total, 1)))

    def set_visible(self, visible: bool) -> None:
        self._visible = visible
        for side in self.sides.values():
            side.set_visible(visible)

    def close(self) -> None:
        self._cancel.set()
        self.worker.close(timeout_s=30)

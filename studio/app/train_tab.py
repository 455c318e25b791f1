"""The Train tab: pick episodes (label, scenario), variant, preset, steps and a run name; launch
`safenight train` as a child process, here or on a Ray cluster (*Run on*: the run folder must
then be on storage the cluster's nodes reach); progress bar, live loss curve (uPlot), ETA,
cancel.

A finished run (any run folder with a checkpoint) appears in the Replay tab's checkpoint list.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from typing import Any

import numpy as np
import viser

from policy.config import PRESETS as _PRESETS
from policy.config import VARIANTS as _VARIANTS
from recorder import Dataset
from studio.app.control import Control, set_value
from studio.app.fields import CheckedNumber, plain
from studio.app.jobs import Worker
from studio.app.paths import DataDir
from studio.app.state import StudioState
from studio.app.training import TrainingRun, select_episodes
from studio.cluster.ray_pool import check_address
from studio.errors import StudioError
from studio.sim.scenarios import REGISTRY

log = logging.getLogger(__name__)
ANY = "any"
MAX_STEPS = 100_000
LABEL_CHOICES = {"success": ("success",), "success + unlabelled": ("success", "unlabelled")}
LABEL_CHOICES["all"] = ("success", "failure", "unlabelled")
HERE, CLUSTER = "this machine", "Ray cluster"


class TrainTab:
    def __init__(
        self, server: viser.ViserServer, state: StudioState, control: Control, data: DataDir
    ):
        self.server, self.state, self.control, self.data = server, state, control, data
        self.on_finished: Callable[[], None] = lambda: None
        self.worker = Worker("train-launch", state)
        self.run: TrainingRun | None = None
        self._reported = True
        gui = server.gui
        self.labels = gui.add_dropdown("Episodes", tuple(LABEL_CHOICES), initial_value="success")
        self.scenario = gui.add_dropdown("Scenario", (ANY, *sorted(REGISTRY)), initial_value=ANY)
        self.variant = gui.add_dropdown("Variant", tuple(_VARIANTS), initial_value="rgbtd")
        self.preset = gui.add_dropdown("Preset", tuple(sorted(_PRESETS)), initial_value="cpu")
        # No min / max in the page: it would clamp a typed value silently; refused here instead.
        self.steps = CheckedNumber(
            gui.add_number("Steps", initial_value=300, step=1),
            what="Steps",
            lo=1,
            hi=MAX_STEPS,
            notify=lambda t, m, c: self.state.notify(t, m, client_id=c),
        )
        # DDP over this machine's processes (torchrun); more than its cores only slows it down
        self.processes = CheckedNumber(
            gui.add_number("Processes", initial_value=1, step=1),
            what="Processes",
            lo=1,
            hi=max(1, os.cpu_count() or 1),
            notify=lambda t, m, c: self.state.notify(t, m, client_id=c),
        )
        self.where = gui.add_dropdown("Run on", (HERE, CLUSTER), initial_value=HERE)
        # auto: the cluster this machine joined (`ray start`); local or HOST:PORT also work
        self.address = gui.add_text("Ray address", initial_value="auto", disabled=True)
        self.name = gui.add_text("Run name", initial_value="run1")
        self.plan = gui.add_markdown(self._plan_text())
        self.start = gui.add_button("Start training", icon=viser.Icon.PLAYER_PLAY)
        self.cancel = gui.add_button("Cancel", disabled=True, icon=viser.Icon.PLAYER_STOP)
        self.bar = gui.add_progress_bar(0.0)
        self.info = gui.add_markdown("*No training run yet.*")
        self.plot = gui.add_uplot(
            (np.zeros(1), np.zeros(1)),
            ({"label": "step"}, {"label": "loss", "stroke": "#d9480f", "width": 2}),
            title="Flow-matching loss",
            scales={"x": {"time": False}, "y": {"auto": True}},
            aspect=1.6,
        )
        self._wire()

    def _plan_text(self) -> str:
        """What *Start training* will launch, as the server sees the inputs now."""
        return (
            f"Next run **{plain(self.name.value)}**: episodes {self.labels.value}, scenario "
            f"{self.scenario.value}, {self.variant.value}, {self.preset.value}, "
            f"{self.steps.value} steps"
            + (f" on {self.processes.value} processes (DDP)" if self.processes.value > 1 else "")
            + (f" on the Ray cluster at {plain(self.address.value)}" if self._on_ray else "")
        )

    @property
    def _on_ray(self) -> bool:
        return bool(self.where.value == CLUSTER)

    def _ray_address(self) -> str | None:
        """The cluster's address as `--ray` takes it (None: this machine); StudioError if the
        address or the process count cannot be used there."""
        if not self._on_ray:
            return None
        if self.processes.value > 1:
            raise StudioError(
                "a run on the Ray cluster is one process on one node; set Processes to 1 "
                "(DDP over processes runs on this machine)"
            )
        address = self.address.value.strip()
        try:
            return check_address(address)
        except StudioError:
            raise StudioError(
                f"Ray address {plain(address)!r}: accepted: auto, local or HOST:PORT "
                "(e.g. 10.0.0.5:6379)"
            ) from None

    def _wire(self) -> None:
        inputs = (
            self.labels,
            self.scenario,
            self.variant,
            self.preset,
            self.steps.handle,
            self.processes.handle,
            self.where,
            self.address,
            self.name,
        )
        for handle in inputs:
            handle.on_update(lambda _: setattr(self.plan, "content", self._plan_text()))

        @self.where.on_update
        def _(_: Any) -> None:
            self.address.disabled = not self._on_ray

        @self.start.on_click
        def _(e: Any) -> None:
            if not self.control.allowed(e):
                return
            if self.run is not None and not self.run.finished:
                self.state.notify(
                    "Training", "a run is in progress; cancel it first", client_id=e.client_id
                )
                return
            try:
                run_dir = self.data.child(self.data.runs, self.name.value)
                ray = self._ray_address()
            except StudioError as exc:
                self.state.notify("Training not started", str(exc), client_id=e.client_id)
                return
            if run_dir.exists():
                self.state.notify(
                    "Training not started",
                    f"run {run_dir.name!r} exists; pick another name",
                    client_id=e.client_id,
                )
                return
            args = (
                LABEL_CHOICES[self.labels.value],
                self.scenario.value,
                self.variant.value,
                self.preset.value,
                self.steps.value,
                self.processes.value,
                ray,
            )
            self.start.disabled = True
            self.worker.submit(
                "Training", lambda: self._launch(run_dir, *args), client_id=e.client_id
            )

        @self.cancel.on_click
        def _(e: Any) -> None:
            if self.control.allowed(e) and self.run is not None:
                self.run.cancel()

    def _launch(
        self,
        run_dir: Any,
        labels: tuple[str, ...],
        scenario: str,
        variant: str,
        preset: str,
        steps: int,
        processes: int = 1,
        ray: str | None = None,
    ) -> None:
        """(worker) pick the episodes into RUN_DIR/data and start the child."""
        try:
            with Dataset.open(self.data.episodes) as ds:
                rows, _ = ds.episodes()
            rows = [r for r in rows if r.label in labels and scenario in (ANY, r.scenario)]
            if not rows:
                raise StudioError(
                    f"no episodes labelled {list(labels)} for scenario {scenario!r}; record or "
                    "label some in the Dataset tab"
                )
            n = select_episodes(rows, self.data.episodes, run_dir / "data")
            self.run = TrainingRun(
                run_dir / "data",
                run_dir,
                variant=variant,
                preset=preset,
                steps=steps,
                processes=processes,
                ray=ray,
            )
            self._reported = False
            self.cancel.disabled = False
            self.info.content = (
                f"**{run_dir.name}**: {n} episodes, {variant}, {preset}, {steps} steps"
                + (f", on the Ray cluster at {plain(ray)}" if ray is not None else "")
            )
        finally:
            self.start.disabled = self.run is not None and not self.run.finished

    def poll(self) -> None:
        """(main thread) progress, loss curve, ETA; the end of a run once."""
        run = self.run
        if run is None:
            return
        p = run.snapshot()
        set_value(self.bar, min(100.0, 100.0 * p.step / max(p.steps, 1)))
        eta = f", ETA {p.eta_s:.0f} s" if p.eta_s is not None and p.state == "running" else ""
        last = f", loss {p.losses[-1][1]:.4f}" if p.losses else ""
        self.info.content = f"**{run.run_dir.name}**: {p.state}, step {p.step}/{p.steps}{last}{eta}"
        if p.losses:
            steps, losses = zip(*p.losses, strict=True)
            self.plot.data = (np.array(steps, float), np.array(losses, float))
        if p.state in ("done", "stopped", "failed") and not self._reported:
            self._reported = True
            self.start.disabled, self.cancel.disabled = False, True
            if p.state == "failed":
                self.state.notify("Training failed", p.message)
            else:
                self.state.notify(
                    "Training " + p.state, f"{run.run_dir.name} at step {p.step}", color="green"
                )
                self.on_finished()

    def close(self) -> None:
        """Stop a running child (server exit)."""
        self.worker.close()
        if self.run is not None:
            self.run.stop()

"""The Dataset tab's export folder: write the picked folder's episodes to LeRobot (v2.1 + GR00T,
or v3.0) under `exports/NAME/`, on a worker of its own, with a progress bar and a cancel."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import viser

from recorder import Dataset
from recorder.catalog import EpisodeRow
from recorder.export import FORMATS
from recorder.export.formats import exporter
from recorder.export.frames import ExportConfig
from studio.app.control import Control, set_value
from studio.app.jobs import Worker
from studio.app.paths import DataDir
from studio.app.state import StudioState
from studio.errors import StudioError

_FORMAT_HINT = "; ".join(f"{name}: {what}" for name, what in FORMATS.items())


class ExportCancelledError(Exception):
    pass


class ExportPanel:
    """Built inside the GUI container open when constructed; `dataset()`: the folder shown."""

    def __init__(
        self,
        gui: viser.GuiApi,
        state: StudioState,
        control: Control,
        data: DataDir,
        dataset: Callable[[], Dataset],
    ) -> None:
        self.state, self.data, self.dataset = state, data, dataset
        self.worker = Worker("dataset-export", state)
        self._cancel = threading.Event()
        self.name = gui.add_text("Export name", initial_value="lerobot")
        self.format = gui.add_dropdown(
            "Format", tuple(FORMATS), initial_value="lerobot", hint=_FORMAT_HINT
        )
        self.all = gui.add_checkbox("All episodes (not only success)", initial_value=False)
        self.button = gui.add_button("Export", icon=viser.Icon.FILE_EXPORT)
        self.cancel = gui.add_button("Cancel export", disabled=True)
        self.bar = gui.add_progress_bar(0.0)
        self.md = gui.add_markdown("")

        @self.button.on_click
        def _(e: Any) -> None:
            if not control.allowed(e):
                return
            try:
                out = data.child(data.exports, self.name.value)
            except StudioError as exc:
                state.notify("Export not started", str(exc), client_id=e.client_id)
                return
            self._cancel.clear()
            self.button.disabled, self.cancel.disabled = True, False
            self.worker.submit("Export", lambda: self._export(out), client_id=e.client_id)

        @self.cancel.on_click
        def _(e: Any) -> None:
            if control.allowed(e):
                self._cancel.set()

    def _export(self, out: Path) -> None:
        labels = ("success", "failure", "unlabelled") if self.all.value else ("success",)

        def progress(row: EpisodeRow, done: int, total: int) -> None:
            set_value(self.bar, 100.0 * done / total)
            self.md.content = f"{done}/{total} episodes ({row.episode_id})"
            if self._cancel.is_set():
                raise ExportCancelledError(
                    f"cancelled after {done}/{total} episodes; partial folder {out}"
                )

        t0 = time.monotonic()
        try:
            set_value(self.bar, 0.0)
            write = exporter(self.format.value)
            s = write(self.dataset(), out, ExportConfig(labels=labels), progress)
            self.md.content = f"wrote {s.episodes} episodes, {s.frames} frames to `{out}`"
            self.state.notify(
                "Export finished", f"{out} in {time.monotonic() - t0:.1f} s", color="green"
            )
        except ExportCancelledError as exc:
            self.md.content = str(exc)
            self.state.notify("Export cancelled", str(exc), color="yellow")
        finally:
            self.button.disabled, self.cancel.disabled = False, True

    def close(self) -> None:
        self._cancel.set()
        self.worker.close()

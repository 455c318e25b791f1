"""The Dataset tab: the catalog's episodes, a scrubber that replays one from its MCAP file, and
labelling (success / failure, note, trim), delete to trash/, and export to LeRobot.

Callbacks queue jobs on the tab's workers (catalog edits and review on one, export on another:
studio/app/export_panel.py; the list: studio/app/episode_list.py; the plots:
studio/app/timeline_plots.py); the workers use `recorder.Dataset` / `EpisodeReader` / the
exporters as the CLI does.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import viser

from recorder import Dataset
from recorder.catalog import EpisodeRow
from recorder.timeline import Timeline, episode_timeline
from studio.app import episode_list as listing
from studio.app.compare import ComparePanel
from studio.app.control import Control, Shared, from_client, set_value
from studio.app.episode_view import EpisodeView
from studio.app.export_panel import ExportPanel
from studio.app.jobs import Worker
from studio.app.pane_stream import PaneStream
from studio.app.paths import DataDir, clean_text
from studio.app.state import StudioState
from studio.app.timeline_plots import TimelinePlots

log = logging.getLogger(__name__)
NONE = "(none)"
PLAY_HZ = 10.0
MAX_PLAY_STEP_S = 0.5  # after a longer stall playback resumes rather than jumps
SPEEDS = {"0.25x": 0.25, "0.5x": 0.5, "1x": 1.0, "2x": 2.0, "4x": 4.0}
FRAME_S = 1.0 / 30.0  # one camera frame
REVIEW_VIEWS = ("rgb", "thermal", "depth")
PANE_KEYS = tuple(f"review_{v}" for v in REVIEW_VIEWS)  # on the pane stream


class DatasetTab:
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
        self.worker = Worker("dataset-review", state)
        self._datasets = {
            "episodes": Dataset.open(data.episodes),
            "replays": Dataset.open(data.replays),
        }
        self._rows: list[EpisodeRow] = []  # the ones the filter shows, in its order
        self._thumbs = listing.Thumbnails()
        self._review: EpisodeView | None = None
        self._timeline: Timeline | None = None
        self._loaded: str | None = None  # the episode the review shows (or is opening)
        self._visible = False
        gui = server.gui
        self.folder = gui.add_dropdown("Folder", tuple(self._datasets), initial_value="episodes")
        self.refresh_btn = gui.add_button("Refresh", icon=viser.Icon.REFRESH)
        self.filter = gui.add_text(
            "Filter", initial_value="", hint="words to match: scenario, label, operator, prompt"
        )
        self.sort = gui.add_dropdown(
            "Sort", tuple(listing.SORTS), initial_value=listing.DEFAULT_SORT
        )
        self.list_md = gui.add_html("")  # the table (studio/app/episode_list.py escapes it)
        self.bulk = {
            ok: gui.add_button(f"Label all shown: {name}", color="gray")
            for ok, name in ((True, "success"), (False, "failure"))
        }
        self.pick = gui.add_dropdown("Episode", (NONE,))
        self.details = gui.add_markdown("")
        with gui.add_folder("Review"):
            self.time = gui.add_slider("Time [s]", min=0.0, max=1.0, step=0.01, initial_value=0.0)
            self.play = gui.add_checkbox("Play", initial_value=False)
            self.speed = gui.add_dropdown("Speed", tuple(SPEEDS), initial_value="1x")
            self.frame_back = gui.add_button("Frame back", icon=viser.Icon.PLAYER_TRACK_PREV)
            self.frame_next = gui.add_button("Frame forward", icon=viser.Icon.PLAYER_TRACK_NEXT)
            self.panes = {v: gui.add_html(panes.pane_html(f"review_{v}", v)) for v in REVIEW_VIEWS}
            self.timeline = TimelinePlots(gui)
            self.compare = ComparePanel(
                gui, control, self.worker, self._datasets, lambda: self._timeline
            )
        with gui.add_folder("Label"):
            self.success = gui.add_button("Success (S)", color="green", icon=viser.Icon.CHECK)
            self.failure = gui.add_button("Failure (F)", color="red", icon=viser.Icon.X)
            self.note = gui.add_text("Note", initial_value="")
            self.save_note = gui.add_button("Save note")
            self.prompt = gui.add_text("Episode prompt", initial_value="")
            self.save_prompt = gui.add_button("Save prompt")
            self.trim_start = gui.add_number("Trim start [s]", initial_value=0.0, min=0.0, step=0.1)
            self.trim_end = gui.add_number("Trim end [s]", initial_value=0.0, min=0.0, step=0.1)
            self.apply_trim = gui.add_button("Apply trim")
            self.delete = gui.add_button("Delete (to trash/)", color="gray", icon=viser.Icon.TRASH)
        with gui.add_folder("Export to LeRobot"):
            self.export = ExportPanel(gui, state, control, data, lambda: self.dataset)
        # review keys: they act on the episode picked in this tab
        self._keys = {
            "S": gui.add_command("Label the picked episode a success", hotkey="S"),
            "F": gui.add_command("Label the picked episode a failure", hotkey="F"),
            "N": gui.add_command("Review the next episode", hotkey="N"),
            "P": gui.add_command("Review the previous episode", hotkey="P"),
        }
        self._wire()
        self.request_refresh()
        self._player = threading.Thread(target=self._play_loop, name="dataset-play", daemon=True)
        self._player.start()

    @property
    def dataset(self) -> Dataset:
        return self._datasets[self.folder.value]

    # ---- callbacks ---------------------------------------------------------------------------
    def _wire(self) -> None:
        ok = self.control.allowed
        self.folder.on_update(lambda e: self.request_refresh())
        self.refresh_btn.on_click(lambda e: self.request_refresh())
        self._filter = Shared(self.filter, self.control, lambda e: self.request_refresh())
        self._sort = Shared(self.sort, self.control, lambda e: self.request_refresh())
        for success, button in self.bulk.items():
            button.on_click(partial(self._confirm_bulk, success=success))
        # only the holder drives the shared review; server-side sets (refresh, playback) pass
        self._pick = Shared(self.pick, self.control, from_client(lambda e: self._load()))
        self._time = Shared(
            self.time, self.control, from_client(lambda e: self._seek(self.time.value))
        )

        def edit(title: str, fn: Callable[[str], object]) -> Callable[[Any], None]:
            def cb(e: Any) -> None:
                if ok(e) and self.pick.value != NONE:
                    ref = self.pick.value
                    self.worker.submit(
                        title, lambda: self._edited(fn(ref), title), client_id=e.client_id
                    )

            return cb

        label_success = edit("Label", lambda r: self.dataset.label(r, success=True))
        label_failure = edit("Label", lambda r: self.dataset.label(r, success=False))
        self.success.on_click(label_success)
        self.failure.on_click(label_failure)

        def step_episode(delta: int) -> Callable[[Any], None]:
            def cb(e: Any) -> None:
                ids = [r.episode_id for r in self._rows]
                if not ok(e) or not ids:
                    return
                i = ids.index(self.pick.value) if self.pick.value in ids else -delta
                set_value(self.pick, ids[(i + delta) % len(ids)])
                self._load()

            return cb

        self._keys["S"].on_trigger(label_success)
        self._keys["F"].on_trigger(label_failure)
        self._keys["N"].on_trigger(step_episode(+1))
        self._keys["P"].on_trigger(step_episode(-1))

        def frame(delta_s: float) -> Callable[[Any], None]:
            def cb(e: Any) -> None:
                if ok(e) and self._review is not None:
                    t = min(max(float(self.time.value) + delta_s, 0.0), self._review.duration_s)
                    set_value(self.time, round(t, 3))
                    self._seek(t)

            return cb

        self.frame_back.on_click(frame(-FRAME_S))
        self.frame_next.on_click(frame(+FRAME_S))
        self.save_note.on_click(edit("Note", self._write_note))
        self.apply_trim.on_click(edit("Trim", self._write_trim))
        self.save_prompt.on_click(edit("Prompt", self._write_prompt))
        self.delete.on_click(edit("Delete", self.dataset_delete))

    def _confirm_bulk(self, e: Any, *, success: bool) -> None:
        if not self.control.allowed(e) or e.client is None:
            return
        ids = [r.episode_id for r in self._rows]
        if not ids:
            self.state.notify("Nothing to label", "the filter shows none", client_id=e.client_id)
            return
        job = partial(self._bulk_label, ids, success)
        listing.confirm_bulk(e.client, ids, success, lambda: self.worker.submit("Label", job))

    def _bulk_label(self, ids: list[str], success: bool) -> None:
        for ref in ids:
            self.dataset.label(ref, success=success)
        label = "success" if success else "failure"
        self.state.notify("Labelled", f"{len(ids)} episodes {label}", color="green")
        self.refresh()

    # ---- worker jobs -------------------------------------------------------------------------
    def dataset_delete(self, ref: str) -> Path:
        moved = self.dataset.delete(ref)
        self._loaded = None
        self.worker.submit("Review", self._unload)
        return moved

    def _write_note(self, ref: str) -> EpisodeRow:
        row = self.dataset.catalog.get(ref)
        return self.dataset.catalog.set_label(ref, row.label, note=clean_text(self.note.value))

    def _write_prompt(self, ref: str) -> EpisodeRow:
        return self.dataset.set_prompt(ref, self.prompt.value)

    def _write_trim(self, ref: str) -> EpisodeRow:
        s, e = float(self.trim_start.value), float(self.trim_end.value)  # checked by the catalog
        row = self.dataset.trim(ref, s if s > 0 else None, e if e > 0 else None)
        if self._timeline is not None and self._review is not None and ref == self.pick.value:
            trim = (row.trim_start_s, row.trim_end_s)
            self.timeline.show(self._timeline, trim, playhead_s=float(self.time.value))
        return row

    def _edited(self, result: object, title: str) -> None:
        self.state.notify(
            title, f"{result}"[:200] if isinstance(result, Path) else "saved", color="green"
        )
        self.refresh()

    def request_refresh(self) -> None:
        self.worker.submit("Refresh", self.refresh)

    def refresh(self) -> None:
        """(worker) Re-read the catalog (indexes files it has not seen) and redraw the list."""
        every, attention = self.dataset.episodes()
        rows = self._rows = listing.shown(every, self.filter.value, self.sort.value)
        self.list_md.content = listing.table(
            rows, len(every), lambda r: self._thumbs.get(self.dataset.path(r))
        ) + listing.attention_html([f.status for f in attention])
        ids = tuple(r.episode_id for r in rows) or (NONE,)
        current = self.pick.value
        self.pick.options = ids
        if current in ids:
            set_value(self.pick, current)
        self.compare.options()
        self._details()
        if self.pick.value != NONE and self.pick.value != self._loaded:
            self._load(switch_view=False)  # the episode the dropdown shows is the one reviewed

    def _details(self) -> None:
        row = next((r for r in self._rows if r.episode_id == self.pick.value), None)
        label = row.label if row is not None else ""
        # the buttons show the episode's label: the one set is marked, the other greyed
        self.success.label = "Success (S) ✓" if label == "success" else "Success (S)"
        self.failure.label = "Failure (F) ✓" if label == "failure" else "Failure (F)"
        self.success.color = "gray" if label == "failure" else "green"
        self.failure.color = "gray" if label == "success" else "red"
        self.details.content = "" if row is None else listing.details_markdown(row)

    def _load(self, *, switch_view: bool = True) -> None:
        ref = self.pick.value
        if ref == NONE:
            return
        self._loaded = ref
        self._details()
        row = next(r for r in self._rows if r.episode_id == ref)
        set_value(self.note, row.note)
        set_value(self.prompt, row.prompt)
        set_value(self.trim_start, row.trim_start_s or 0.0)
        set_value(self.trim_end, row.trim_end_s or 0.0)
        path, trim = self.dataset.path(row), (row.trim_start_s, row.trim_end_s)
        self.worker.latest("review", "Review", lambda: self._open(path, trim))
        if switch_view:
            self.on_view()

    def _open(self, path: Path, trim: tuple[float | None, float | None]) -> None:
        self._unload()
        self._review = EpisodeView(self.server, path, visible=self._visible)
        self.time.max = max(round(self._review.duration_s, 2), 0.05)
        set_value(self.time, 0.0)
        if not self._review.objects_recorded:
            self.state.notify(
                "Objects at their start poses",
                f"{path.name} has no object poses (recorded before they were): the 3D review "
                "shows the objects where the scenario placed them",
                color="yellow",
            )
        self._show(0.0)  # the pictures first, then the plots (a long episode takes seconds)
        self._timeline = episode_timeline(self._review.reader)
        self.timeline.show(self._timeline, trim)
        self.compare.redraw()

    def _unload(self) -> None:
        if self._review is not None:
            self._review.close()
            self._review = None
            self._timeline = None
            self.timeline.clear()

    def _seek(self, t_s: float) -> None:
        self.worker.latest("seek", "Seek", lambda: self._show(t_s))

    def _show(self, t_s: float) -> None:
        if self._review is None:
            return
        images = self._review.at(t_s)
        self.stream.publish({f"review_{view}": img for view, img in images.items()})
        if self._timeline is not None:
            self.timeline.playhead(t_s)

    def _play_loop(self) -> None:
        last = time.monotonic()
        while not self.state.stop.wait(1.0 / PLAY_HZ):
            # by the wall clock, not per tick: a late tick on a busy machine keeps the speed
            now = time.monotonic()
            dt, last = min(now - last, MAX_PLAY_STEP_S), now
            if self.play.value and self._review is not None:
                t = float(self.time.value) + SPEEDS.get(self.speed.value, 1.0) * dt
                if t > self._review.duration_s:
                    t = 0.0
                set_value(self.time, round(t, 2))  # server-side: no event, so seek here
                self._seek(t)

    def set_visible(self, visible: bool) -> None:
        self._visible = visible
        if self._review is not None:
            self._review.view.visible = visible

    def close(self) -> None:
        self.export.close()
        self.worker.close()
        self._unload()
        for ds in self._datasets.values():
            ds.close()

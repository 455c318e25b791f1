"""The Dataset tab's comparison: any other episode or replay (either folder) against the one
under review, their joints on one time axis (`timeline_plots.CompareChart`)."""

from __future__ import annotations

from collections.abc import Callable

import viser

from recorder import Dataset, EpisodeReader
from recorder.catalog import EpisodeRow
from recorder.timeline import Timeline, episode_timeline
from studio.app.control import Control, Shared, from_client, set_value
from studio.app.jobs import Worker
from studio.app.timeline_plots import CompareChart

NOTHING = "(nothing)"


class ComparePanel:
    """Built in the GUI container open when constructed; runs its reads on `worker`."""

    def __init__(
        self,
        gui: viser.GuiApi,
        control: Control,
        worker: Worker,
        datasets: dict[str, Dataset],
        reviewed: Callable[[], Timeline | None],
    ) -> None:
        self.worker, self.datasets, self.reviewed = worker, datasets, reviewed
        self.pick = gui.add_dropdown("Compare with", (NOTHING,), initial_value=NOTHING)
        self.chart = CompareChart(gui)
        self._other: Timeline | None = None
        self._pick = Shared(self.pick, control, from_client(lambda e: self._load()))

    def options(self) -> None:
        """(worker) Every episode of both folders ("folder/id")."""
        names = [
            f"{folder}/{r.episode_id}"
            for folder, ds in self.datasets.items()
            for r in ds.catalog.rows()
        ]
        choices = (NOTHING, *names)
        current = self.pick.value
        self.pick.options = choices
        set_value(self.pick, current if current in choices else NOTHING)

    def _row(self, name: str) -> tuple[Dataset, EpisodeRow] | None:
        folder, _, ref = name.partition("/")
        ds = self.datasets.get(folder)
        rows = [r for r in ds.catalog.rows() if r.episode_id == ref] if ds else []
        return (ds, rows[0]) if ds and rows else None

    def _load(self) -> None:
        name = self.pick.value
        self.worker.latest("compare", "Compare", lambda: self._read(name))

    def _read(self, name: str) -> None:
        found = self._row(name) if name != NOTHING else None
        if found is None:
            self._other = None
            self.chart.hide()
            return
        ds, row = found
        with EpisodeReader.open(ds.path(row)) as r:
            self._other = episode_timeline(r)
        self.redraw(name)

    def redraw(self, name: str | None = None) -> None:
        """(worker) Draw again against the reviewed episode (after it changed)."""
        a = self.reviewed()
        if a is None or self._other is None:
            self.chart.hide()
            return
        self.chart.show(a, self._other, name or str(self.pick.value))

"""A worker thread per kind of page work (catalog edits, episode review, export, rollouts).

Callbacks `submit()` a job and return; the worker runs jobs one at a time, and an exception in
a job becomes a notification, never a dead page. `latest()` submits a job that replaces any
job of the same key still waiting (scrubbing: only the newest seek matters).
"""

from __future__ import annotations

import logging
import threading
from collections import OrderedDict
from collections.abc import Callable

from studio.app.state import StudioState

log = logging.getLogger(__name__)


class Worker(threading.Thread):
    def __init__(self, name: str, state: StudioState) -> None:
        super().__init__(name=name, daemon=True)
        self.state = state
        self._jobs: OrderedDict[object, tuple[str, Callable[[], None], int | None]] = OrderedDict()
        self._cv = threading.Condition()
        self._closed = False
        self._n = 0
        self.busy = False
        self.start()

    def submit(self, title: str, fn: Callable[[], None], *, client_id: int | None = None) -> None:
        with self._cv:
            self._n += 1
            self._jobs[self._n] = (title, fn, client_id)
            self._cv.notify()

    def latest(self, key: str, title: str, fn: Callable[[], None]) -> None:
        with self._cv:
            self._jobs.pop(key, None)
            self._jobs[key] = (title, fn, None)
            self._cv.notify()

    def run(self) -> None:
        while True:
            with self._cv:
                while not self._jobs and not self._closed:
                    self._cv.wait()
                if self._closed:
                    return
                _, (title, fn, client_id) = self._jobs.popitem(last=False)
                self.busy = True
            try:
                fn()
            except Exception as exc:
                log.exception("%s failed", title)
                self.state.notify(f"{title} failed", str(exc), client_id=client_id)
            finally:
                self.busy = False

    def close(self, timeout_s: float = 10.0) -> None:
        with self._cv:
            self._closed = True
            self._jobs.clear()
            self._cv.notify()
        self.join(timeout=timeout_s)

"""A bounded, byte-accounted hand-off queue from the control loop to the writer thread."""

from __future__ import annotations

import threading
from collections import deque
from typing import Any


class Backlog:
    """put() never waits unless `block` is set; the writer takes up to a batch at once.

    With `block` (batch collection), a put also waits while the queue already spans more than
    `max_span_ns` of log time, so a killed process loses at most that plus one open chunk."""

    def __init__(self, max_items: int, max_bytes: int, max_span_ns: int = 0) -> None:
        self._items: deque[tuple[Any, int]] = deque()
        self._cv = threading.Condition(threading.Lock())
        self._max_items = max_items
        self._max_bytes = max_bytes
        self._max_span_ns = max_span_ns  # blocking puts also wait while the queue spans more
        self._writer_waiting = False
        self.nbytes = 0
        self.peak_bytes = 0

    def __len__(self) -> int:
        return len(self._items)

    def put(self, item: Any, nbytes: int, *, block: bool) -> bool:
        """Queue `item`; False if full and not `block` (the caller stops recording)."""
        with self._cv:
            while (
                len(self._items) >= self._max_items
                or (self._items and self.nbytes + nbytes > self._max_bytes)
                or (block and self._too_long(item))
            ):
                if not block:
                    return False
                self._cv.wait(0.05)
            self._items.append((item, nbytes))
            self.nbytes += nbytes
            self.peak_bytes = max(self.peak_bytes, self.nbytes)
            if self._writer_waiting:
                self._cv.notify_all()
        return True

    def _too_long(self, item: Any) -> bool:
        """True if queueing `item` (kind, topic, t_ns, ...) would span > max_span_ns of log time."""
        if not self._max_span_ns or not self._items or len(item) < 3:
            return False
        oldest = self._items[0][0]
        return len(oldest) >= 3 and item[2] - oldest[2] > self._max_span_ns

    def take(self, timeout: float, max_items: int = 256) -> list[Any]:
        """Up to `max_items` queued items, oldest first; [] after `timeout` [s] of nothing."""
        with self._cv:
            if not self._items:
                self._writer_waiting = True
                self._cv.wait(timeout)
                self._writer_waiting = False
            out: list[Any] = []
            while self._items and len(out) < max_items:
                item, nbytes = self._items.popleft()
                self.nbytes -= nbytes
                out.append(item)
            self._cv.notify_all()  # wake blocked producers
            return out

    def wake(self) -> None:
        with self._cv:
            self._cv.notify_all()

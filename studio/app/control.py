"""Who may drive the studio: one client holds control at a time, the others watch.

The first client to connect takes control; another takes it with "Take control"; when the
holder disconnects, control passes to the longest-connected watcher (and an open recording
is finalised by the server). Every callback that changes anything asks `allowed(event)`.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from typing import Any

import viser

log = logging.getLogger(__name__)


class Control:
    def __init__(self, server: viser.ViserServer) -> None:
        self.server = server
        self._lock = threading.Lock()
        self._holder: int | None = None
        self._clients: list[int] = []
        self._listeners: list[Callable[[int | None], None]] = []

    @property
    def holder(self) -> int | None:
        with self._lock:
            return self._holder

    def on_change(self, fn: Callable[[int | None], None]) -> None:
        """Call `fn(holder)` on every change, and now if a client already holds control.

        viser serves the page (and runs `on_client_connect` callbacks for clients already there)
        while the studio is still being built, so a client can take control before a listener
        exists; without the call here such a listener never showed the holder.
        """
        with self._lock:
            self._listeners.append(fn)
            holder = self._holder
        if holder is not None:
            fn(holder)

    def connected(self, client_id: int) -> None:
        with self._lock:
            self._clients.append(client_id)
            changed = self._holder is None
            if changed:
                self._holder = client_id
        if changed:
            self._changed()

    def disconnected(self, client_id: int) -> bool:
        """Forget a client; True if it held control."""
        with self._lock:
            if client_id in self._clients:
                self._clients.remove(client_id)
            held = self._holder == client_id
            if held:
                self._holder = self._clients[0] if self._clients else None
        if held:
            self._changed()
        return held

    def take(self, client_id: int) -> None:
        with self._lock:
            self._holder = client_id
        self._changed()

    def allowed(self, event: Any) -> bool:
        """True if the event comes from the holder; otherwise tells the client who holds it.
        Events the server raised itself (client_id None) are not requests and return False."""
        cid = getattr(event, "client_id", None)
        if cid is None:
            return False
        holder = self.holder
        if cid == holder:
            return True
        notify(
            self.server,
            "You are watching",
            f"client {holder} holds control; press 'Take control' to drive",
            client_id=cid,
            color="yellow",
        )
        return False

    def _changed(self) -> None:
        holder = self.holder
        log.info("control: client %s", holder)
        for fn in self._listeners:
            fn(holder)


def notify(
    server: viser.ViserServer,
    title: str,
    body: str,
    *,
    client_id: int | None = None,
    color: str = "red",
    seconds: float | None = 8.0,
) -> None:
    """A notification for one client, or for all (client_id None)."""
    clients = server.get_clients()
    targets = clients.values() if client_id is None else [c for c in [clients.get(client_id)] if c]
    for client in targets:
        try:
            client.add_notification(  # type: ignore[call-overload]
                title, body, auto_close_seconds=seconds, color=color
            )
        except Exception:  # a client that just left
            log.debug("notification to %s dropped", client.client_id)


def set_value(handle: Any, value: Any) -> None:
    """Set a GUI input from the server (viser's stubs type `value` as read-only; it is not).
    Server-side sets fire callbacks with client_id None, which no callback treats as a request."""
    handle.value = value


def from_client(fn: Callable[[Any], object]) -> Callable[[Any], None]:
    """A callback that runs `fn(event)` only for events a client raised (not server-side sets)."""

    def cb(event: Any) -> None:
        if getattr(event, "client_id", None) is not None:
            fn(event)

    return cb


class Shared:
    """A GUI input every client sees (viser's GUI is one for all) that only the holder may
    change: a watcher's change is put back for everyone, and the watcher told why, so picking an
    episode or a 3D view in a second browser never switches the operator's view."""

    def __init__(self, handle: Any, control: Control, on_change: Callable[[Any], None]) -> None:
        self.handle, self.accepted = handle, handle.value

        @handle.on_update
        def _(e: Any) -> None:
            # set by the server (already accepted), or by the holder
            if getattr(e, "client_id", None) is None or control.allowed(e):
                self.accepted = handle.value
                on_change(e)
            elif handle.value != self.accepted:
                set_value(handle, self.accepted)  # back, for every client

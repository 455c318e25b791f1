"""Who holds control, with a real (idle) viser server: no browser needed."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import viser

from studio.app.control import Control


@pytest.fixture
def control() -> Iterator[Control]:
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        yield Control(server)
    finally:
        server.stop()


def test_first_client_holds_control_and_it_passes_to_the_longest_connected_watcher(
    control: Control,
) -> None:
    seen: list[int | None] = []
    control.on_change(seen.append)
    control.connected(3)
    control.connected(5)
    control.connected(9)
    assert control.holder == 3 and seen == [3]
    control.take(9)
    assert control.disconnected(9)  # the holder left: the longest-connected watcher takes over
    assert control.holder == 3 and seen == [3, 9, 3]
    assert not control.disconnected(5)  # a watcher left: nothing changes
    assert control.disconnected(3) and control.holder is None and seen[-1] is None


def test_a_listener_registered_after_a_client_took_control_is_told_the_holder(
    control: Control,
) -> None:
    # viser serves the page while the studio is still being built: on a loaded machine the
    # browser connected first and the page never showed "Control: client ..."
    control.connected(4)
    seen: list[int | None] = []
    control.on_change(seen.append)
    assert seen == [4]
    control.connected(6)
    assert seen == [4]

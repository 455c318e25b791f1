"""Values typed into the page are checked where they enter the server (`studio.app.fields`)."""

from __future__ import annotations

import socket

import pytest
import viser

from studio.app.fields import CheckedNumber, plain, whole_number
from studio.errors import StudioError
from studio.sim.scene import SEED_MAX, WorldConfig


@pytest.mark.parametrize("bad", [-7, 2**31, 99999999999999999999, 1.5, "abc", float("nan"), None])
def test_a_seed_outside_its_range_is_refused_with_the_range(bad):
    with pytest.raises(StudioError, match=f"from 0 to {SEED_MAX}"):
        whole_number(bad, what="Seed", lo=0, hi=SEED_MAX)
    if isinstance(bad, int):
        with pytest.raises(StudioError, match="Seed must be a whole number"):
            WorldConfig("mirror", seed=bad)


def test_accepted_numbers_come_back_as_ints():
    assert whole_number("12", what="Seed", lo=0, hi=SEED_MAX) == 12
    assert whole_number(3.0, what="Seed", lo=0, hi=SEED_MAX) == 3
    assert WorldConfig("mirror", seed=SEED_MAX).seed == SEED_MAX


def test_a_refused_value_puts_the_field_back_on_the_last_accepted_one():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    try:
        told: list[tuple[str, str, object]] = []
        handle = server.gui.add_number("Seed", initial_value=4, step=1)
        seed = CheckedNumber(
            handle, what="Seed", lo=0, hi=SEED_MAX, notify=lambda *a: told.append(a)
        )
        handle.value = -7  # as an update from a page would set it
        assert handle.value == 4 and seed.value == 4
        handle.value = 99999999999999999999
        assert handle.value == 4 and seed.value == 4
        handle.value = 9
        assert seed.value == 9
        seed.set(10)
        assert handle.value == 10
        assert not told  # server-side sets tell no client
    finally:
        server.stop()


def test_typed_text_is_shown_as_text_not_html_or_markdown():
    shown = plain("<img src=http://x/y.png> *bold* | [a](b)\nnext")
    assert "<img" not in shown and "&lt;img" in shown
    assert "\\*bold\\*" in shown and "\\|" in shown and "\\[a\\]\\(b\\)" in shown
    assert shown.endswith("  \nnext")

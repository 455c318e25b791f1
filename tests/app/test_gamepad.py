"""The gamepad and SpaceMouse input (studio/app/gamepad.py): the mappings, the request's checks
over a real socket, and that only the client in control drives (a real idle viser server, no
browser)."""

from __future__ import annotations

import http.client
from collections.abc import Iterator

import numpy as np
import pytest
import viser

from studio.app.control import Control
from studio.app.gamepad import ANGULAR_RAD_S, LINEAR_M_S, GamepadInput, twist
from studio.app.pane_stream import PaneStream
from studio.app.state import StudioState


def test_the_sticks_and_triggers_map_to_a_world_twist() -> None:
    lin, ang = twist([0.0, -1.0, 0.0, 0.0], [0.0] * 8)  # left stick pushed up: forward
    np.testing.assert_allclose(lin, [LINEAR_M_S, 0, 0])
    np.testing.assert_allclose(ang, 0)
    lin, _ = twist([0.05, 0.08, 0.0, 0.0], [0.0] * 6 + [0.0, 0.5])  # resting sticks, RT half
    np.testing.assert_allclose(lin, [0, 0, 0.5 * LINEAR_M_S])
    _, ang = twist([0.0, 0.0, 1.0, 0.0], [0.0] * 4 + [1.0])  # right stick right, LB
    np.testing.assert_allclose(ang, [-ANGULAR_RAD_S, 0, -ANGULAR_RAD_S])


def test_a_spacemouse_moves_the_tool_as_its_cap_is_pushed() -> None:
    """HID axes (x right, y toward the person, z down), the person facing the robot along +x."""
    away, right, lift = [0, -1.0, 0, 0, 0, 0], [1.0, 0, 0, 0, 0, 0], [0, 0, -1.0, 0, 0, 0]
    for hid, world in ((away, [1, 0, 0]), (right, [0, -1, 0]), (lift, [0, 0, 1])):
        lin, ang = twist(hid, [0.0, 0.0], "spacemouse")
        np.testing.assert_allclose(lin, np.array(world) * LINEAR_M_S)
        np.testing.assert_allclose(ang, 0)
    # the cap twisted clockwise seen from above (about HID +z, which points down): yaw right
    _, ang = twist([0, 0, 0, 0, 0, 1.0], [0.0, 0.0], "spacemouse")
    np.testing.assert_allclose(ang, [0, 0, -ANGULAR_RAD_S])
    # the same six readings from a standard pad are its sticks, not a SpaceMouse's cap
    lin, _ = twist(right, [0.0] * 8, "pad")
    np.testing.assert_allclose(lin, [0, -LINEAR_M_S, 0])


@pytest.fixture
def rig() -> Iterator[tuple[PaneStream, Control, StudioState]]:
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    panes = PaneStream(("rgb",))
    try:
        yield panes, Control(server), StudioState()
    finally:
        panes.close()
        server.stop()


def _get(panes: PaneStream, path: str) -> int:
    c = http.client.HTTPConnection("127.0.0.1", panes.port, timeout=5)
    c.request("GET", path)
    status = c.getresponse().status
    c.close()
    return status


def test_only_the_holders_pad_drives_and_bad_readings_are_refused(
    rig: tuple[PaneStream, Control, StudioState],
) -> None:
    panes, control, state = rig
    panes.on_gamepad = GamepadInput(state, control, operator=lambda: "ana")
    control.connected(1)
    control.connected(2)  # a watcher
    a_pressed = "/input?a=0,0,0,0&b=1,0,0,0"
    assert _get(panes, "/gamepad/2" + a_pressed) == 200
    assert state.take_requests().gripper_closed is None  # the watcher's A did nothing
    assert _get(panes, "/gamepad/1" + a_pressed) == 200
    assert state.take_requests().gripper_closed is True
    assert _get(panes, "/gamepad/1" + a_pressed) == 200  # still held: no second toggle
    assert state.take_requests().gripper_closed is None
    assert _get(panes, "/gamepad/1/input?a=0,-1,0,0&b=0") == 200  # stick up: forward, +x
    jog = state.take_requests().jog_world_m
    assert jog is not None and jog[0] > 0 and jog[1] == jog[2] == 0
    spacemouse_right = "/gamepad/1/input?k=spacemouse&a=0,0,0,0,0,0&b=0,1"
    assert _get(panes, spacemouse_right) == 200  # its right button: record
    assert state.take_requests().record == "start"
    assert _get(panes, "/gamepad/1/input?k=pad&a=0,0,0,0&b=" + "0," * 8 + "1") == 200  # Back
    assert state.take_requests().clutch_engaged is False
    too_many = "a=" + ",".join(["0"] * 40)
    for bad in ("k=wheel&a=0&b=0", "a=nan&b=0", "a=2,0&b=0", "a=0&b=-1", "a=x&b=0", too_many):
        assert _get(panes, f"/gamepad/1/input?{bad}") == 400, bad
    assert _get(panes, "/gamepad/1") == 200  # the frame's document

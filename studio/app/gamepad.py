"""A gamepad or a 3D mouse (SpaceMouse), read through the browser's Gamepad API, as a 6-D
input of the master.

Each client's page gets a small frame (its own, at the top of the panel) that polls
`navigator.getGamepads()` and, while a stick is off centre or a button changes, sends the
pad's state 20 times a second to the pane server (`GET /gamepad/<client>/input?a=..&b=..`,
`pane_stream`). Only the client in control drives: its twist moves the master's TCP target
through the keyboard jog's path (`StudioState.request_jog`), so the 500 Hz master loop and the
1 kHz slave see a gamepad exactly as they see keys.

Gamepad ("standard" mapping), in world axes as the keyboard jog (x forward over the table,
y left, z up):
- left stick: forward/back (x) and left/right (y); triggers: up (RT) and down (LT);
- right stick: yaw (about z) and pitch (about y); bumpers: roll (about x);
- A: gripper open/close; X: record / stop and save; B: stop and save; Y: discard;
  Back: the clutch.

SpaceMouse (3Dconnexion, any model Chromium lists as a pad: its six axes in the device's HID
order, translation x, y, z then rotation about them, with x to the right, y toward the person,
z down): the cap moves the tool as it is pushed, turned and tilted, for a person facing the
robot along +x (cap pushed away: forward; right: -y; pulled up: up; the same rotation for the
turns); left button: gripper, right button: record / stop and save. Read in the browser rather
than by `pyspacemouse` on the server, so the device is on the operator's machine, not the
studio's, and needs no driver there. Any other non-standard pad is listed and not used.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence

import numpy as np

from studio.app.control import Control
from studio.app.pane_stream import PaneStream
from studio.app.state import StudioState

DEADZONE = 0.12  # of a stick's travel: a resting stick reads up to ~0.1
LINEAR_M_S = 0.15  # full deflection
ANGULAR_RAD_S = 0.8
MAX_DT_S = 0.1  # a late or first message moves as if this long had passed, not more
MAX_AXES, MAX_BUTTONS = 16, 32
A, B, X, Y, LB, RB, LT, RT, BACK = 0, 1, 2, 3, 4, 5, 6, 7, 8
SM_LEFT, SM_RIGHT = 0, 1  # a SpaceMouse's two buttons
KINDS = ("pad", "spacemouse")
# the SpaceMouse's HID axes (x right, y toward the person, z down) in world axes, for a person
# facing the robot along +x: a proper rotation, so it maps the turns as it maps the moves
R_WORLD_HID = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])

# The frame's document, from the pane server under the page's other host name (a process of its
# own, as the panes: the page's own thread waits on every 3D frame drawn, and a timer in a frame
# of the page's origin fired about once a second on a machine without a GPU).
DOC = """<!doctype html><html><body style="margin:0;font:12px sans-serif;color:#555">
<span id="s">Gamepad: none (press a button on it)</span><script>
const s = document.getElementById("s");
const input = location.pathname + "/input";
const mouse3d = /3dconnexion|spacemouse|space ?navigator|vendor: (046d|256f)/i;
let last = "", quietSent = true;
function read() {{
  const pads = Array.from(navigator.getGamepads ? navigator.getGamepads() : []).filter(g => g);
  if (!pads.length) {{ s.textContent = "Gamepad: none (press a button on it)"; return; }}
  const g = pads[0];
  const kind = g.mapping === "standard" ? "pad" : mouse3d.test(g.id) ? "spacemouse" : "";
  const name = kind === "spacemouse" ? "SpaceMouse: " : "Gamepad: ";
  s.textContent = name + g.id.slice(0, 40) + (kind ? "" : " (no standard mapping: not used)");
  if (!kind) return;
  const a = g.axes.map(v => v.toFixed(3)), b = g.buttons.map(x => x.value.toFixed(3));
  const state = a.join(",") + ";" + b.join(",");
  const quiet = g.axes.every(v => Math.abs(v) < {deadzone}) && g.buttons.every(x => x.value < 0.05);
  if (quiet && quietSent && state === last) return;
  quietSent = quiet; last = state;
  const query = "?k=" + kind + "&a=" + a.join(",") + "&b=" + b.join(",");
  fetch(input + query, {{cache: "no-store"}}).catch(() => {{}});
}}
setInterval(read, 50);
</script></body></html>"""


def document() -> str:
    return DOC.format(deadzone=DEADZONE)


def frame_html(client_id: int, panes: PaneStream) -> str:
    """The client's gamepad frame (its id in the path: the server knows whose pad it is)."""
    return (
        f'<iframe title="gamepad" srcdoc="{panes.forward(f"/gamepad/{client_id}")}" '
        'allow="gamepad" style="width:100%;height:18px;border:0;display:block"></iframe>'
    )


def _stick(v: float) -> float:
    """Deadzone removed, the rest rescaled to [-1, 1]."""
    if abs(v) < DEADZONE:
        return 0.0
    return math.copysign((abs(v) - DEADZONE) / (1 - DEADZONE), v)


def twist(
    axes: Sequence[float], buttons: Sequence[float], kind: str = "pad"
) -> tuple[np.ndarray, np.ndarray]:
    """(linear [m/s], angular [rad/s]) in world axes from a standard-mapping pad or (kind
    "spacemouse") a SpaceMouse."""
    if kind == "spacemouse":
        hid = np.array([_stick(float(axes[i])) if i < len(axes) else 0.0 for i in range(6)])
        return R_WORLD_HID @ hid[:3] * LINEAR_M_S, R_WORLD_HID @ hid[3:] * ANGULAR_RAD_S
    ax = [_stick(float(axes[i])) if i < len(axes) else 0.0 for i in range(4)]
    bt = [float(buttons[i]) if i < len(buttons) else 0.0 for i in range(8)]
    linear = np.array([-ax[1], -ax[0], bt[RT] - bt[LT]]) * LINEAR_M_S  # stick up: forward
    angular = np.array([bt[RB] - bt[LB], -ax[3], -ax[2]]) * ANGULAR_RAD_S
    return linear, angular


def parse(query: dict[str, list[str]]) -> tuple[list[float], list[float], str] | None:
    """The pad's axes, buttons and kind from the request's query, or None if malformed."""
    kind = query.get("k", ["pad"])[0]
    if kind not in KINDS:
        return None
    try:
        axes = [float(v) for v in query.get("a", [""])[0].split(",") if v]
        buttons = [float(v) for v in query.get("b", [""])[0].split(",") if v]
    except ValueError:
        return None
    ok = len(axes) <= MAX_AXES and len(buttons) <= MAX_BUTTONS
    ok = ok and all(math.isfinite(v) and -1.0 <= v <= 1.0 for v in axes)
    ok = ok and all(math.isfinite(v) and 0.0 <= v <= 1.0 for v in buttons)
    return (axes, buttons, kind) if ok else None


class GamepadInput:
    """Turns each client's pad readings into jog and button requests (the holder's only)."""

    def __init__(self, state: StudioState, control: Control, operator: Callable[[], str]) -> None:
        """operator: the name a recording started from the pad is catalogued under."""
        self.state, self.control, self.operator = state, control, operator
        self._lock = threading.Lock()
        self._last: dict[int, tuple[float, list[float]]] = {}

    def __call__(
        self, client_id: int, axes: list[float], buttons: list[float], kind: str = "pad"
    ) -> None:
        now = time.monotonic()
        with self._lock:
            t_prev, before = self._last.get(client_id, (now, []))
            self._last[client_id] = (now, buttons)
        if self.control.holder != client_id:
            return  # a watcher's pad does not drive
        dt = min(now - t_prev, MAX_DT_S)
        linear, angular = twist(axes, buttons, kind)
        if dt > 0 and (linear.any() or angular.any()):
            self.state.request_jog(linear * dt, angular * dt)
        pressed = {
            i for i, v in enumerate(buttons) if v > 0.5 and (i >= len(before) or before[i] <= 0.5)
        }
        status = self.state.get_status()
        if kind == "spacemouse":  # two buttons: the gripper and record / stop
            pressed = {role for b, role in ((SM_LEFT, A), (SM_RIGHT, X)) if b in pressed}
        elif BACK in pressed:
            self.state.toggle_clutch()
        if A in pressed:
            self.state.request_gripper(not status.gripper_closed)
        if X in pressed:
            recording = status.recording in ("recording", "waiting")
            what = "stop" if recording else "start"
            self.state.request_record(what, operator=self.operator())
        if B in pressed:
            self.state.request_record("stop")
        if Y in pressed:
            self.state.request_record("discard")

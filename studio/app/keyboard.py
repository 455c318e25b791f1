"""The keyboard jog: keys that move and turn the master's TCP target in world axes, pick the
jog step, and work the clutch.

- I/K, J/L, U/O: forward/back (x), left/right (y), up/down (z) by the jog step; with Shift, a
  turn about that world axis by the jog turn, about the tool's own point;
- 1-5: the jog step, fine to coarse (`JOG_STEPS_MM`), shown in the Jog step field: coarse
  steps cross the table, fine ones place the fingers;
- C: the clutch. Open, no input moves the target (keys, pads, SpaceMouse, gizmo); engaged
  again, the target is re-anchored where the master is, so engaging never moves the arm.

Every key goes through `StudioState.request_jog`, the path the gamepad and SpaceMouse take, and
only the client in control is heard.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import viser

from studio.app.control import Control
from studio.app.fields import CheckedNumber
from studio.app.state import StudioState

# key -> (axis, sign, label); x forward over the table, y left, z up; I/K, J/L, U/O as a jog
# pad, clear of viser's own camera keys
JOG_KEYS: dict[str, tuple[int, float, str]] = {
    "I": (0, +1.0, "Jog forward (+x)"),
    "K": (0, -1.0, "Jog back (-x)"),
    "J": (1, +1.0, "Jog left (+y)"),
    "L": (1, -1.0, "Jog right (-y)"),
    "U": (2, +1.0, "Jog up (+z)"),
    "O": (2, -1.0, "Jog down (-z)"),
}
JOG_STEPS_MM = {"1": 1, "2": 5, "3": 10, "4": 20, "5": 50}  # number key -> jog step [mm]
CLUTCH_KEY = "C"
KEYS_MD = (
    "Keys (world axes): **I/K** forward/back, **J/L** left/right, **U/O** up/down; "
    "**Shift** + the same key turns the tool about that axis; **1-5** jog step "
    + " / ".join(str(mm) for mm in JOG_STEPS_MM.values())
    + " mm; **C** clutch; **G** gripper, **R** record / stop"
)


class KeyboardJog:
    """Registers the jog, step and clutch keys on `server` (a command each)."""

    def __init__(
        self,
        server: viser.ViserServer,
        state: StudioState,
        control: Control,
        step_mm: CheckedNumber,
        turn_deg: CheckedNumber,
    ) -> None:
        self.state, self.control = state, control
        self.step_mm, self.turn_deg = step_mm, turn_deg
        gui = server.gui
        for key, (axis, sign, label) in JOG_KEYS.items():
            gui.add_command(label, hotkey=key).on_trigger(self._jog(axis, sign))  # type: ignore[arg-type]
            name = f"Turn about {'+' if sign > 0 else '-'}{'xyz'[axis]}"
            gui.add_command(name, hotkey=key, modifier="shift").on_trigger(  # type: ignore[arg-type]
                self._turn(axis, sign)
            )
        for key, mm in JOG_STEPS_MM.items():
            gui.add_command(f"Jog step {mm} mm", hotkey=key).on_trigger(self._step(mm))  # type: ignore[arg-type]
        clutch = gui.add_command("Clutch: engage / let go", hotkey=CLUTCH_KEY)  # type: ignore[arg-type]
        clutch.on_trigger(self.toggle_clutch)

    def _jog(self, axis: int, sign: float) -> Callable[[Any], None]:
        def on_key(e: Any) -> None:
            if self.control.allowed(e):
                delta = np.zeros(3)
                delta[axis] = sign * self.step_mm.value * 1e-3
                self.state.request_jog(delta)

        return on_key

    def _turn(self, axis: int, sign: float) -> Callable[[Any], None]:
        def on_key(e: Any) -> None:
            if self.control.allowed(e):
                w = np.zeros(3)
                w[axis] = sign * np.deg2rad(self.turn_deg.value)
                self.state.request_jog(np.zeros(3), w)  # about the tool's own point

        return on_key

    def _step(self, mm: int) -> Callable[[Any], None]:
        def on_key(e: Any) -> None:
            if self.control.allowed(e):
                self.step_mm.set(mm)  # shown in the field, for every client

        return on_key

    def toggle_clutch(self, e: Any) -> None:
        if self.control.allowed(e):
            self.state.toggle_clutch()

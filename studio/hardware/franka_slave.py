"""The slave Franka behind the session's slave seam (`studio.teleop.slave`).

`FrankaSlave` starts from the robot's measured joints, runs `studio.hardware.franka.run_slave`
(libfranka's 1 kHz joint-position control in joint-impedance mode, commanded by `SlaveLoop`, the
bench's safety filter inside it) on a thread of its own, keeps the newest `RobotState` it reads
for the session to record and show, and hands the gripper command to the Franka Hand
(`FrankaHand`, its own worker thread) when it changes. A reflex, a control error or a lost link
ends the loop through libfranka's recovery, and `error` says so in one line; the session then
holds the master's readings back and the studio says it in the page.

Tested here against a stand-in with pylibfranka's method names (`read_once`,
`start_joint_position_control`, `readOnce` / `writeOnce`) through pylibfranka's own
`JointPositions`; never against a robot.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Any

import numpy as np

from policy.safety.filter import SafetyFilter
from studio.hardware import HardwareError
from studio.hardware.franka import SlaveLoop, run_slave
from studio.hardware.franka_leader import FrankaHand
from studio.teleop.slave import SlaveState

logger = logging.getLogger(__name__)


def _vector(state: Any, name: str) -> np.ndarray:
    return np.asarray(getattr(state, name), dtype=float).copy()


class FrankaSlave:
    """A real slave as the session's `Slave`."""

    def __init__(self, robot: Any, *, safety: SafetyFilter, hand: FrankaHand | None = None) -> None:
        """`safety`: the bench's filter (`studio.hardware.safety.bench_filter`), required: the
        studio drives no real arm without it."""
        self.robot, self.hand = robot, hand
        first = robot.read_once()
        self.loop = SlaveLoop(first.q, safety=safety)
        self._lock = threading.Lock()
        self._state = self._keep_state(first)
        self._gripper: bool | None = None
        self._error: str | None = None
        self._thread = threading.Thread(target=self._run, name="franka-slave", daemon=True)

    def start(self, *, timeout_s: float = 2.0) -> FrankaSlave:
        """Start the 1 kHz loop; returns once it has read the robot, else one line."""
        self._thread.start()
        deadline = time.monotonic() + timeout_s
        while self.loop.stats.cycles == 0:
            if self._error is not None or not self._thread.is_alive():
                raise HardwareError(self._error or "the slave's control loop stopped")
            if time.monotonic() > deadline:
                self.stop()
                raise HardwareError(f"the slave's control loop did not run within {timeout_s:g} s")
            time.sleep(0.002)
        return self

    def _keep_state(self, state: Any) -> SlaveState:
        return SlaveState(
            q=_vector(state, "q"),
            dq=_vector(state, "dq"),
            tau=_vector(state, "tau_J"),
            q_d=_vector(state, "q_d"),
            gripper_width_m=self.hand.last_width_m if self.hand is not None else 0.0,
        )

    def _on_state(self, state: Any) -> None:  # the control thread, 1 kHz
        kept = self._keep_state(state)
        with self._lock:
            self._state = kept

    def _run(self) -> None:
        try:
            run_slave(self.robot, self.loop, on_state=self._on_state)  # its stats: loop.stats
        except HardwareError as e:
            self._error = str(e)
            logger.error("%s", e)
        except Exception as e:  # anything else still ends the loop in one line
            self._error = f"the slave stopped: {type(e).__name__}: {e}"
            logger.exception("the slave's control loop failed")

    def push(self, q_master: np.ndarray, gripper_closed: bool) -> None:
        if self._error is not None:
            return  # stopped: nothing more reaches the arm
        self.loop.push_master(q_master)
        if self.hand is not None and gripper_closed != self._gripper:
            self._gripper = gripper_closed
            self.hand.set_closed(gripper_closed)

    def state(self) -> SlaveState:
        with self._lock:
            return self._state

    @property
    def error(self) -> str | None:
        return self._error

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    def stop(self, timeout_s: float = 2.0) -> None:
        """Ask libfranka to finish the motion (the arm holds where it is) and end the loop."""
        self.loop.stop_requested = True
        if self._thread.is_alive():
            self._thread.join(timeout_s)
        if self.hand is not None:
            self.hand.close()

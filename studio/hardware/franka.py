"""Franka arms through pylibfranka (libfranka's official Python bindings).

The slave runs libfranka's 1 kHz joint-position control in joint-impedance mode: each cycle reads
the robot state and writes the next command of `SlaveLoop`, which is the simulator's own
master -> slave bridge (`studio.teleop.bridge`: 500 Hz readings interpolated to 1 kHz, each step
bounded by the URDF velocity limits) started from the robot's measured joints, so taking control
never jumps. libfranka's own limits, rate limiter and reflexes stay on. A reflex or a control
error ends the loop through libfranka's recovery (`automatic_error_recovery`), reported in one
line; so does a lost connection.

The master read in guiding mode and the Franka Hand are `studio.hardware.franka_leader`'s. With the
bench's safety filter (`studio.hardware.safety`), each master reading becomes the filter's safe
reference before the bridge, as in the simulated session. `franka_slave.FrankaSlave` runs this
loop behind the session's slave seam. None of this has run against a robot here: the loop's
logic is tested on RobotState-shaped inputs and a stand-in arm, the connection on an address
with no robot behind it.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from policy.safety.filter import SafetyFilter
from studio.hardware import HardwareError
from studio.teleop.bridge import MasterSlaveBridge
from studio.teleop.reference import SafeReference

logger = logging.getLogger(__name__)

N_JOINTS = 7


class StateLike(Protocol):
    """The fields of `pylibfranka.RobotState` the loop reads."""

    q: Any  # (7,) measured joints [rad]
    dq: Any  # (7,) [rad/s]


@dataclass
class LoopStats:
    cycles: int = 0
    clamped: int = 0  # commands limited by the velocity bound
    stale: int = 0  # cycles with no new master reading within `stale_after` cycles


class SlaveLoop:
    """The 1 kHz callback's logic: master readings in (any thread), commands out (the control
    thread). Starts at the robot's measured joints; a reading that is not 7 finite numbers is
    refused, so the slave holds rather than moves on garbage."""

    def __init__(
        self, q_measured: Any, *, stale_after: int = 100, safety: SafetyFilter | None = None
    ) -> None:
        q0 = np.asarray(q_measured, dtype=float)
        if q0.shape != (N_JOINTS,) or not np.all(np.isfinite(q0)):
            raise HardwareError(f"the slave's measured joints must be 7 finite numbers, got {q0}")
        self._bridge = MasterSlaveBridge(q0)
        # with a filter (`studio.hardware.safety.bench_filter`) each reading becomes its safe
        # reference on the reading's thread, so the 1 kHz callback never waits on a QP
        self.reference = None if safety is None else SafeReference(safety, q0)
        self._lock = threading.Lock()
        self._pending: np.ndarray | None = None
        self._since = 0
        self.stale_after = stale_after
        self.stats = LoopStats()
        self.stop_requested = False

    def push_master(self, q_master: Any) -> bool:
        """A master reading (500 Hz) [rad]; False (ignored) unless 7 finite numbers. Call it
        from one thread (the leader's)."""
        q = np.asarray(q_master, dtype=float)
        if q.shape != (N_JOINTS,) or not np.all(np.isfinite(q)):
            logger.warning("master reading refused: %s", q)
            return False
        if self.reference is not None:
            q = self.reference.command(q)
        with self._lock:
            self._pending = q.copy()
        return True

    def command(self, state: StateLike) -> tuple[np.ndarray, bool]:
        """(the next joint position command [rad], whether the motion is finished)."""
        with self._lock:
            reading, self._pending = self._pending, None
        if reading is not None:
            self._bridge.push_reading(reading)
            self._since = 0
        else:
            self._since += 1
            if self._since == self.stale_after:
                self.stats.stale += 1
                logger.warning("no master reading for %d cycles: holding", self.stale_after)
        before = self._bridge.clamped
        q = self._bridge.next_command()
        self.stats.cycles += 1
        self.stats.clamped += self._bridge.clamped - before
        return q, self.stop_requested


def connect(ip: str, *, timeout_s: float = 5.0, realtime: bool = True) -> Any:
    """A `pylibfranka.Robot` at `ip`, or one line saying why not (never a hang: libfranka's
    connect runs in a thread bounded by `timeout_s`). `realtime=False` allows a kernel without
    PREEMPT_RT (for tests and simulation only: libfranka needs one to hold 1 kHz)."""
    try:
        import pylibfranka as franka
    except ImportError as e:
        raise HardwareError(
            f"pylibfranka is not installed ({e}); `pip install pylibfranka`"
        ) from None
    mode = franka.RealtimeConfig.kEnforce if realtime else franka.RealtimeConfig.kIgnore
    return bounded_connect(lambda: franka.Robot(ip, mode), f"the Franka at {ip}", timeout_s)


def bounded_connect(make: Callable[[], Any], what: str, timeout_s: float) -> Any:
    """`make()` (a libfranka connect) on a thread bounded by `timeout_s`: its result, or one
    line naming `what` (libfranka's own connect can wait far longer on a silent address)."""
    out: dict[str, Any] = {}

    def attempt() -> None:
        try:
            out["device"] = make()
        except Exception as e:  # libfranka's NetworkException, RealtimeException, ...
            out["error"] = e

    t = threading.Thread(target=attempt, daemon=True, name=f"connect {what}")
    t.start()
    t.join(timeout_s)
    if t.is_alive():
        raise HardwareError(f"no answer from {what} within {timeout_s:g} s")
    if "error" in out:
        why = (
            str(out["error"]).splitlines()[0] if str(out["error"]) else type(out["error"]).__name__
        )
        raise HardwareError(f"cannot connect to {what}: {why}")
    return out["device"]


def run_slave(
    robot: Any,
    loop: SlaveLoop,
    *,
    on_state: Callable[[Any], None] | None = None,
    stiffness: tuple[float, ...] = (600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0),
) -> LoopStats:
    """libfranka's joint-position control in joint-impedance mode, commanded by `loop` until it
    asks to stop. `on_state` gets every RobotState (the recorder's /slave/joint_states). A
    control error or reflex stops the arm through libfranka's recovery and raises one line."""
    import pylibfranka as franka

    robot.set_joint_impedance(list(stiffness))
    control = robot.start_joint_position_control(franka.ControllerMode.JointImpedance)
    try:
        while True:
            state, _ = control.readOnce()
            if on_state is not None:
                on_state(state)
            q, finished = loop.command(state)
            cmd = franka.JointPositions(q.tolist())
            if finished:
                cmd.motion_finished = True
            control.writeOnce(cmd)
            if finished:
                return loop.stats
    except Exception as e:  # ControlException (a reflex), NetworkException (a lost link)
        try:
            robot.automatic_error_recovery()
        except Exception as again:
            logger.error("libfranka's error recovery failed too: %s", again)
        first = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise HardwareError(f"the slave stopped: {first}") from None

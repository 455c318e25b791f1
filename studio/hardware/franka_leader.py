"""The master Franka and the Franka Hand through pylibfranka, beside the slave's loop
(`studio.hardware.franka`).

The master is read, never commanded: a person moves it by hand in the arm's guiding mode (its
pilot's guiding button held, no control loop running on it), and `LeaderReader` polls
`Robot.read_once()` at `rate_hz` (500 Hz, the studio's master rate) on a thread of its own,
handing each reading to `on_reading(t_ns, q)`, e.g. `SlaveLoop.push_master` and the recorder's
`/master/joint_states`. A lost link ends the reader with one line in `error`.

The hand (`pylibfranka.Gripper`) takes the studio's open / closed command. Its calls block
until the fingers stop (a second or so), so `FrankaHand` runs them on a worker thread, newest
command first: a close while opening waits for the opening to end, and commands in between are
dropped. Closing is a grasp to width 0 with tolerances that accept any object between the
fingers; a grasp that finds nothing is logged, not raised.

`FrankaLeader` puts the master behind the session's leader seam (studio.teleop.leader), so a real
master drives the slave (bench file `[master]`); `franka_slave.FrankaSlave` drives the slave
and its hand (bench file `[arm]`). Tested here against stand-ins with pylibfranka's method
names and on an address with nothing behind it.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from studio.hardware import HardwareError
from studio.hardware.franka import N_JOINTS, bounded_connect

logger = logging.getLogger(__name__)

HAND_OPEN_M = 0.08  # the Franka Hand's full opening
HAND_SPEED_M_S = 0.1
HAND_FORCE_N = 20.0


@dataclass
class ReaderStats:
    readings: int = 0
    late: int = 0  # periods whose reading came after the next one was due


class LeaderReader:
    """`robot.read_once()` at `rate_hz` on a thread; `on_reading(t_ns, q)` for each reading
    (`t_ns` from `clock`, the recorder's clock)."""

    def __init__(
        self,
        robot: Any,
        on_reading: Callable[[int, np.ndarray], None],
        *,
        rate_hz: float = 500.0,
        clock: Callable[[], int] = time.monotonic_ns,
    ) -> None:
        if not rate_hz > 0:
            raise HardwareError(f"the master's read rate must be positive, got {rate_hz}")
        self.robot, self.on_reading, self.clock = robot, on_reading, clock
        self.period_ns = int(round(1e9 / rate_hz))
        self.stats = ReaderStats()
        self.error: str | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="franka-leader", daemon=True)

    def start(self) -> LeaderReader:
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 2.0) -> ReaderStats:
        self._stop.set()
        self._thread.join(timeout_s)
        return self.stats

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    def _run(self) -> None:
        due = self.clock()
        while not self._stop.is_set():
            try:
                state = self.robot.read_once()
            except Exception as e:  # NetworkException: the link is gone
                first = str(e).splitlines()[0] if str(e) else type(e).__name__
                self.error = f"the master stopped answering: {first}"
                logger.error(self.error)
                return
            q = np.asarray(state.q, dtype=float)
            if q.shape == (N_JOINTS,) and np.all(np.isfinite(q)):
                self.stats.readings += 1
                self.on_reading(self.clock(), q)
            else:
                logger.warning("master state refused: %s", q)
            due += self.period_ns
            wait_ns = due - self.clock()
            if wait_ns < 0:  # behind: count it and start again from now, never bursting
                self.stats.late += 1
                due = self.clock()
            else:
                self._stop.wait(wait_ns / 1e9)


class FrankaLeader:
    """A real master as the session's `Leader` (studio.teleop.leader): each period, the newest
    reading of its `LeaderReader`; the last one again while none is new (the slave holds). The
    page's inputs do not move it: a person guides it by hand."""

    steerable = False

    def __init__(self, robot: Any, *, rate_hz: float = 500.0) -> None:
        self._lock = threading.Lock()
        self._q: np.ndarray | None = None
        self.reader = LeaderReader(robot, self._keep, rate_hz=rate_hz)

    def _keep(self, t_ns: int, q: np.ndarray) -> None:
        with self._lock:
            self._q = q

    def start(self, *, timeout_s: float = 2.0) -> FrankaLeader:
        """Start reading; returns once the first reading has come, else one line."""
        self.reader.start()
        deadline = time.monotonic() + timeout_s
        while self._newest() is None:
            if self.reader.error or not self.reader.running:
                raise HardwareError(self.reader.error or "the master's reader stopped")
            if time.monotonic() > deadline:
                self.reader.stop()
                raise HardwareError(f"no reading from the master within {timeout_s:g} s")
            time.sleep(0.002)
        return self

    def _newest(self) -> np.ndarray | None:
        with self._lock:
            return self._q

    def step(self) -> np.ndarray:
        q = self._newest()
        if q is None:
            raise HardwareError("the master has given no reading yet: start() it first")
        return q.copy()

    @property
    def error(self) -> str | None:
        """One line once the master has stopped answering (its readings then stop too)."""
        return self.reader.error

    def stop(self) -> ReaderStats:
        return self.reader.stop()


def connect_hand(ip: str, *, timeout_s: float = 5.0) -> Any:
    """A `pylibfranka.Gripper` at `ip`, or one line saying why not, within `timeout_s`."""
    try:
        import pylibfranka as franka
    except ImportError as e:
        raise HardwareError(
            f"pylibfranka is not installed ({e}); `pip install pylibfranka`"
        ) from None
    return bounded_connect(lambda: franka.Gripper(ip), f"the Franka Hand at {ip}", timeout_s)


class FrankaHand:
    """The studio's open / closed gripper command on a `pylibfranka.Gripper`."""

    def __init__(
        self, gripper: Any, *, speed_m_s: float = HAND_SPEED_M_S, force_n: float = HAND_FORCE_N
    ) -> None:
        self.gripper, self.speed_m_s, self.force_n = gripper, speed_m_s, force_n
        self._wanted: bool | None = None
        self._done: bool | None = None  # the last command the hand carried out
        self._cv = threading.Condition()
        self._closing = False
        self.last_width_m = self._read_width(HAND_OPEN_M)  # read again after each command
        self._thread = threading.Thread(target=self._run, name="franka-hand", daemon=True)
        self._thread.start()

    def set_closed(self, closed: bool) -> None:
        """Ask for the fingers closed or open; returns at once."""
        with self._cv:
            self._wanted = bool(closed)
            self._cv.notify()

    def width_m(self) -> float:
        return float(self.gripper.read_once().width)

    def _read_width(self, otherwise: float) -> float:
        try:
            return self.width_m()
        except Exception as e:  # a hand that cannot be read: the recording keeps the last width
            logger.warning("the hand's width could not be read: %s", e)
            return otherwise

    def wait_idle(self, timeout_s: float = 5.0) -> bool:
        """Until the newest command has been carried out (tests, a shutdown)."""
        with self._cv:
            return self._cv.wait_for(lambda: self._wanted == self._done, timeout_s)

    def close(self, timeout_s: float = 5.0) -> None:
        with self._cv:
            self._closing = True
            self._cv.notify()
        self._thread.join(timeout_s)

    def _run(self) -> None:
        while True:
            with self._cv:
                self._cv.wait_for(lambda: self._closing or self._wanted != self._done)
                if self._closing:
                    return
                want = self._wanted
            try:
                if want:
                    held = self.gripper.grasp(
                        0.0, self.speed_m_s, self.force_n, HAND_OPEN_M, HAND_OPEN_M
                    )
                    if not held:
                        logger.info("the hand closed on nothing")
                else:
                    self.gripper.move(HAND_OPEN_M, self.speed_m_s)
            except Exception as e:  # CommandException, NetworkException: one line, go on
                logger.error("the hand's %s failed: %s", "grasp" if want else "move", e)
            self.last_width_m = self._read_width(self.last_width_m)
            with self._cv:
                self._done = want
                self._cv.notify_all()

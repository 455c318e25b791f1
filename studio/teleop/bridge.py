"""Master -> slave bridge: 500 Hz master readings become 1 kHz slave joint commands.

Upsampling: linear interpolation with one master sample of latency. At 1 kHz tick t the
command is q(t) = q_{k-1} + (t - t_{k-1}) / T_m * (q_k - q_{k-1}), where q_k is the latest
reading and T_m = 2 ms, so each reading yields two commands (the midpoint, then q_k itself) and
the command is continuous (no 500 Hz staircase). Latency: 2 ms.

Bounded step: each command moves at most v_max * 1 ms from the previous command per joint
(URDF velocity limits), so the slave never receives a jump its velocity limits forbid, even
when the master is teleported (joint sliders) or after a reset.
"""

from __future__ import annotations

import numpy as np

from studio.teleop.master import VELOCITY_LIMITS_RAD_S
from studio.teleop.rates import SLAVE_HZ


class MasterSlaveBridge:
    def __init__(self, q0: np.ndarray):
        q0 = np.asarray(q0, dtype=float)
        self._prev = q0.copy()
        self._latest = q0.copy()
        self._phase = 0  # commands issued since the latest reading (0 or 1)
        self.q_cmd = q0.copy()
        self.qd_cmd = np.zeros_like(q0)
        self.max_step_rad = np.asarray(VELOCITY_LIMITS_RAD_S) / SLAVE_HZ
        self.clamped = 0  # commands limited by the bounded step (for diagnostics)

    def push_reading(self, q_master: np.ndarray) -> None:
        self._prev, self._latest = self._latest, np.asarray(q_master, dtype=float).copy()
        self._phase = 0

    def next_command(self) -> np.ndarray:
        """The next 1 kHz command [rad]."""
        self._phase = min(self._phase + 1, 2)
        alpha = self._phase / 2.0
        q = self._prev + alpha * (self._latest - self._prev)
        want = q - self.q_cmd
        step = np.clip(want, -self.max_step_rad, self.max_step_rad)
        if np.any(step != want):
            self.clamped += 1
        self.q_cmd = self.q_cmd + step
        self.qd_cmd = step * SLAVE_HZ  # the velocity reference of the impedance law
        return self.q_cmd.copy()

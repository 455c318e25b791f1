"""The seam between a teleoperation session and a slave arm that is not the simulator's.

By default the session's slave is the simulated one: its bridge turns each 500 Hz master reading
into 1 kHz joint commands and the physics steps the arm. A real slave (bench file `[arm]
backend = "franka"`, `studio.hardware.franka_slave.FrankaSlave`) runs its own 1 kHz loop, with
the bench's safety filter inside it, on a thread of its own; the session then only hands it the
master's readings and the gripper command, records the robot's own states (its measured joints
on `/slave/joint_states`, what its loop commanded on `/slave/joint_commands`) and shows them on
the simulated slave, which stands in the 3D view as the real arm's mirror.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass(frozen=True)
class SlaveState:
    """The real slave's newest state, as its control loop last read it."""

    q: np.ndarray  # (7,) measured joints [rad]
    dq: np.ndarray  # (7,) [rad/s]
    tau: np.ndarray  # (7,) measured joint torques [N m]
    q_d: np.ndarray  # (7,) the joint command its loop last sent [rad]
    gripper_width_m: float


class Slave(Protocol):
    def push(self, q_master: np.ndarray, gripper_closed: bool) -> None:
        """One master reading [rad] (500 Hz) and the gripper command; returns at once."""
        ...

    def state(self) -> SlaveState:
        """The newest state of the arm."""
        ...

    @property
    def error(self) -> str | None:
        """One line once the arm has stopped (a reflex, a lost link); None while it runs."""
        ...

"""The seam between a teleoperation session and its master device: where the master's 500 Hz
joint readings come from.

Each 2 ms period the session asks its leader for one reading (`step()`), shows it on the
simulated master arm and hands it to the slave (through the safety filter when it is on). Two
leaders fill the seam:
- `studio.teleop.master.MasterFollower`, the default: the operator's TCP target, set from the
  page's gizmo, keys, gamepad or SpaceMouse, followed by differential IK;
- `studio.hardware.franka_leader.FrankaLeader`: a real master Franka read while a person guides
  it by hand (bench file `[master] backend = "franka"`), so a real master drives the simulated
  slave. The page's inputs cannot move it (`steerable` is False).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


class Leader(Protocol):
    steerable: bool  # whether targets from the page's inputs move it

    def step(self) -> np.ndarray:
        """This period's master joint reading [rad], shape (7,)."""
        ...

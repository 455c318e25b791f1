"""An oracle policy: the scenario's scripted expert, read out as 10 Hz EE-delta actions.

It knows the true state (which bottle is hot, where the target is buried), so it bounds what a
perfect policy achieves through the same rollout path (filter, slave, success predicate). Used
to test the rollout machinery and as the ceiling row of a report; never as a learned result.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from studio.sim.scene import World
from studio.teleop.actions import ee_delta_action
from studio.teleop.rates import POLICY_HZ
from studio.teleop.scripted import expert_for


class OraclePolicy:
    variant = "oracle"

    def __init__(self, world: World, *, seed: int = 0):
        self.world = world
        self.expert = expert_for(world, seed=seed)
        self.k = 0

    def act(self, observation: Mapping[str, Any]) -> np.ndarray:
        T_now = self.world.T_base_slave_tcp()
        self.k += 1
        T_next, _ = self.expert.trajectory.sample(self.k / POLICY_HZ)
        grip = self._gripper(self.k / POLICY_HZ)
        return ee_delta_action(T_now, T_next, grip)

    def _gripper(self, t: float) -> bool:
        closed = False
        for t0, t1, _, _, wp in self.expert.trajectory.segments:
            if t >= t1 and wp.gripper_closed is not None:
                closed = wp.gripper_closed
            if t < t0:
                break
        return closed

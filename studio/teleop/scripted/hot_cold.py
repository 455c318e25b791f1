"""hot_cold expert: approach the bottle the prompt names from above, grasp, lift."""

from __future__ import annotations

import numpy as np

from studio.sim.scenarios.hot_cold import BOTTLE_HALF_HEIGHT_M, CAP_HALF_HEIGHT_M
from studio.teleop.minjerk import Waypoint, pose
from studio.teleop.scripted.base import ScriptedOperator

GRASP_Z_M = (
    2 * (BOTTLE_HALF_HEIGHT_M + CAP_HALF_HEIGHT_M) - 0.03
)  # pads on the upper body, palm clear of the cap
APPROACH_Z_M = 0.32
LIFT_Z_M = 0.30


class HotColdExpert(ScriptedOperator):
    scenario = "hot_cold"

    def plan(self, start: np.ndarray) -> list[Waypoint]:
        s = self.world.scenario
        x, y = self.body_xy(s.target, s.xy[s.target])  # type: ignore[attr-defined]
        r = self.rng
        return [
            *self.rise_from(start, APPROACH_Z_M),
            Waypoint(pose(x, y, APPROACH_Z_M), float(r.uniform(1.2, 1.6)), hold_s=0.15),
            Waypoint(
                pose(x, y, GRASP_Z_M), float(r.uniform(0.9, 1.2)), hold_s=0.2, gripper_closed=True
            ),
            Waypoint(pose(x, y, GRASP_Z_M), 0.5, hold_s=0.0),
            Waypoint(pose(x, y, LIFT_Z_M), float(r.uniform(0.9, 1.2)), hold_s=0.3),
        ]

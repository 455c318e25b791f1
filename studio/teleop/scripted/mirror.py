"""mirror expert: the far box -> a fixed 20 cm forward (-x) move, the near box -> 20 cm down.

In the two-box layout the scenario has drawn which real box the operator touches (equal
probability); the stick moves exactly the template distance, so the demonstration's first
displacement is the diagnostic template of the paper's open-loop protocol.
"""

from __future__ import annotations

import numpy as np

from policy.safety import workcells as wc
from studio.teleop.minjerk import Waypoint
from studio.teleop.scripted.base import ScriptedOperator


class MirrorExpert(ScriptedOperator):
    scenario = "mirror"

    def plan(self, start: np.ndarray) -> list[Waypoint]:
        s = self.world.scenario
        box = s.target_box  # type: ignore[attr-defined]
        end = start.copy()
        if s.is_far(box):  # type: ignore[attr-defined]
            end[0, 3] -= wc.TEMPLATE_MOVE_M
        else:
            end[2, 3] -= wc.TEMPLATE_MOVE_M
        return [Waypoint(end, float(self.rng.uniform(1.3, 1.7)), hold_s=0.4)]

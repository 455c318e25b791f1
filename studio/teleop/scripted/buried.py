"""buried expert: over the true buried spot, plunge the scoop behind it, slide under, lift."""

from __future__ import annotations

import numpy as np

from policy.safety import workcells as wc
from studio.teleop.minjerk import Waypoint, pose
from studio.teleop.scripted.base import ScriptedOperator

TRAVEL_Z_M = 0.20  # above the litter-box walls (0.10 m) with the scoop
PLUNGE_Z_M = 0.024  # blade bottom: clear of the table by its spheres, 1.5 cm under the target
BEHIND_M = 0.11  # plunge this far behind the target (the blade is 10 cm long, along +x)
UNDER_M = 0.045  # slide until the target is over the blade's middle


class BuriedExpert(ScriptedOperator):
    scenario = "buried"

    def plan(self, start: np.ndarray) -> list[Waypoint]:
        drawn = self.world.scenario.target_xy  # type: ignore[attr-defined]
        tx, ty = self.body_xy("buried_target", drawn)
        r = self.rng
        x0 = tx - BEHIND_M
        if not self.resumed:  # a pushed target may sit nearer the wall: the plunge then fails
            assert x0 - 0.016 > wc.LITTER_BOX_CENTER_XY_M[0] - wc.LITTER_BOX_INNER_HALF_M[0]
        return [
            *self.rise_from(start, TRAVEL_Z_M),
            Waypoint(pose(x0, ty, TRAVEL_Z_M), float(r.uniform(1.0, 1.4)), hold_s=0.15),
            Waypoint(pose(x0, ty, PLUNGE_Z_M), float(r.uniform(0.9, 1.1)), hold_s=0.15),
            Waypoint(pose(tx - UNDER_M, ty, PLUNGE_Z_M), float(r.uniform(0.8, 1.0)), hold_s=0.15),
            Waypoint(
                pose(tx - UNDER_M, ty, wc.LITTER_SURFACE_Z_M + 0.08),
                float(r.uniform(1.0, 1.3)),
                hold_s=0.3,
            ),
        ]

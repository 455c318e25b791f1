"""Scripted expert operators: they drive the MASTER's target as a person would, never the slave.

Each expert plans waypoints from the scenario's true state (what a human operator sees), with a
reaction pause at the start, min-jerk segments and hand tremor (`minjerk.py`).

An expert can also take over from any reachable state (a policy rollout it corrects): it then
plans from the slave's current pose and the objects where they are now, first rising straight
up out of the workspace (`resumed`). From the home pose of a fresh world it plans exactly as
before, so recorded demonstrations do not change.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import ClassVar

import numpy as np

from studio.sim.scene import World
from studio.teleop.minjerk import TargetTrajectory, Waypoint, pose
from studio.teleop.session import TeleopSession


class ScriptedOperator(ABC):
    scenario: ClassVar[str]
    name: ClassVar[str] = "scripted"

    def __init__(self, world: World, *, seed: int = 0):
        self.world = world
        self.rng = np.random.default_rng([seed, 0x0BE7])
        self.resumed = not np.array_equal(world.slave_q(), world.home_q)
        start = world.T_base_slave_tcp()
        pause = float(self.rng.uniform(0.2, 0.5))  # reaction time
        self.trajectory = TargetTrajectory(
            start, self.plan(start), rng=self.rng, start_pause_s=pause
        )

    @abstractmethod
    def plan(self, start: np.ndarray) -> list[Waypoint]:
        """Waypoints of the demonstration (TCP poses in the base frame)."""

    def rise_from(self, start: np.ndarray, z_m: float) -> list[Waypoint]:
        """When resuming below `z_m`: straight up to it over the current spot, the tool pointing
        down as at every waypoint, so the way to the next one is clear."""
        x, y, z = start[:3, 3]
        if not self.resumed or z >= z_m - 0.01:
            return []
        return [Waypoint(pose(x, y, z_m), float(self.rng.uniform(0.6, 0.8)), hold_s=0.1)]

    def body_xy(self, body: str, fresh_xy: tuple[float, float]) -> tuple[float, float]:
        """Where `body` stands now when resuming (it may have been pushed), else as drawn."""
        if not self.resumed:
            return fresh_xy
        p = self.world.T_world_body(body)[:3, 3]
        return float(p[0]), float(p[1])

    @property
    def duration_s(self) -> float:
        return self.trajectory.duration_s

    def drive(
        self,
        session: TeleopSession,
        *,
        settle_s: float = 0.3,
        every_10ms: Callable[[], None] | None = None,
    ) -> bool:
        """Run the whole demonstration through `session` (then `settle_s` of stillness);
        `every_10ms` is called every 10 physics steps (checks). Returns the scenario's success."""
        n = int(round((self.duration_s + settle_s) * 1000))
        for i in range(n):
            if session.step_index % 2 == 0:  # the operator's hand moves the master target
                T, grip = self.trajectory.sample(session.step_index * 1e-3)
                session.set_target(T, grip)
            session.step()
            if every_10ms is not None and i % 10 == 0:
                every_10ms()
        return self.world.success()

"""The safety filter between master and slave during teleoperation (an option of the session).

Without it the slave follows the master's joint readings (`bridge`). With it, each 500 Hz
reading moves the slave's safe reference through the CBF-QP filter (`studio.teleop.reference`:
the EE delta from the reference to the master's TCP pose, filtered against the world's every
obstacle with `EXECUTION_MARGIN_M` as in the policy rollouts); the bridge then follows that
reference. So with the filter on the slave follows the master's tool pose, not its joints: the
elbow is the filter's damped least squares, and the slave stops at the filter's barrier while
the master goes on. Every physics step the simulator measures the slave's real penetration
(`Clearance`), and at the policy rate (10 Hz) one `/safety/filter` record sums the period:
nominal and executed displacement, whether any reading was changed, the binding constraints,
the physics' count.
"""

from __future__ import annotations

import numpy as np

from studio.sim.clearance import Clearance
from studio.sim.guard import EXECUTION_MARGIN_M, scenario_filter
from studio.sim.scene import World
from studio.teleop.reference import SafeReference
from studio.teleop.sink import TeleopSink


class SafeFollower:
    """Filters master readings into safe slave references for one world."""

    def __init__(self, world: World, q_start: np.ndarray) -> None:
        self.world = world
        margin = EXECUTION_MARGIN_M.get(world.scenario.name, 0.01)
        self.filter = scenario_filter(world, margin_m=margin)
        self.reference = SafeReference(self.filter, q_start)
        self.clearance = Clearance(world)
        self._reset_period()

    def _reset_period(self) -> None:
        self._dq_nom = np.zeros(7)
        self._dq_safe = np.zeros(7)
        self._intervened, self._intervention = False, 0.0
        self._binding: list[str] = []
        self._violation_steps, self._penetration = 0, 0.0
        self._touched: set[str] = set()

    @property
    def q_ref(self) -> np.ndarray:
        return self.reference.q_ref

    @property
    def interventions(self) -> int:
        """Readings the filter changed, since the start."""
        return self.reference.interventions

    def reset(self, q: np.ndarray) -> None:
        """Start again from q (a reset of the bench, or the filter switched on mid-session)."""
        self.reference.reset(q)
        self._reset_period()

    def command(self, q_master: np.ndarray) -> np.ndarray:
        """The slave's reference for this master reading [rad]."""
        r = self.reference.step(q_master)
        if r.intervened:
            self._intervened = True
            self._intervention = max(self._intervention, float(r.intervention_rad))
            self._binding = [
                f"{c.sphere}/{c.primitive} h={c.h_m:.4f}" for c in r.binding_constraints
            ]
        self._dq_nom += r.dq_nominal
        self._dq_safe += r.dq_safe
        return self.reference.q_ref.copy()

    def after_physics_step(self) -> None:
        """The slave's real penetration after this 1 ms step (MuJoCo's geometry)."""
        depth = self.clearance.during_step(self.world.data)
        self._penetration = max(self._penetration, depth.depth_m)
        if depth.violated:
            self._violation_steps += 1
            self._touched.add(f"{depth.slave_geom}/{depth.obstacle}")

    def end_period(self, sink: TeleopSink | None, t_ns: int) -> None:
        """Close the period since the last policy tick: one `/safety/filter` record (if a
        recording is open) of what the filter did and what the physics measured in it."""
        if sink is not None:
            sink.add_safety_filter(
                t_ns,
                dq_nominal=self._dq_nom,
                dq_safe=self._dq_safe,
                intervened=self._intervened,
                intervention=self._intervention,
                active_constraints=self._binding,
                violation_steps=self._violation_steps,
                penetration_m=self._penetration,
                touched=sorted(self._touched),
            )
        self._reset_period()

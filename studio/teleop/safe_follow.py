"""The safety filter between master and slave during teleoperation (an option of the session).

Without it the slave follows the master's joint readings (`bridge`). With it, each 500 Hz
reading becomes the EE delta from the slave's last safe reference q_ref to the master's TCP
pose,

    u = (p_master - p_ref,  log(R_master R_ref^T))     (base frame; clipped to the filter's
                                                        largest accepted command)

and the CBF-QP filter (`policy.safety`, the world's every obstacle, `EXECUTION_MARGIN_M` as in
the policy rollouts) turns it into dq_safe; the bridge then follows q_ref + dq_safe. So with the
filter on the slave follows the master's tool pose, not its joints: the elbow is the filter's
damped least squares, and the slave stops at the filter's barrier while the master goes on.
Every physics step the simulator measures the slave's real penetration (`Clearance`), and at
the policy rate (10 Hz) one `/safety/filter` record sums the period: nominal and executed
displacement, whether any reading was changed, the binding constraints, the physics' count.
"""

from __future__ import annotations

import logging

import numpy as np
from scipy.spatial.transform import Rotation

from policy.safety.result import FilterResult, FilterStatus
from studio.sim.clearance import Clearance
from studio.sim.guard import EXECUTION_MARGIN_M, scenario_filter
from studio.sim.scene import World
from studio.teleop.sink import TeleopSink

log = logging.getLogger(__name__)
_BELOW_MAX = 0.999  # a clipped command stays inside the filter's accepted size


class SafeFollower:
    """Filters master readings into safe slave references for one world."""

    def __init__(self, world: World, q_start: np.ndarray) -> None:
        self.world = world
        margin = EXECUTION_MARGIN_M.get(world.scenario.name, 0.01)
        self.filter = scenario_filter(world, margin_m=margin)
        self._kin = self.filter.robot
        self.q_ref = np.asarray(q_start, dtype=float).copy()
        self.clearance = Clearance(world)
        self.interventions = 0  # readings the filter changed, since the start
        self._reset_period()

    def _reset_period(self) -> None:
        self._dq_nom = np.zeros(7)
        self._dq_safe = np.zeros(7)
        self._intervened, self._intervention = False, 0.0
        self._binding: list[str] = []
        self._violation_steps, self._penetration = 0, 0.0
        self._touched: set[str] = set()

    def reset(self, q: np.ndarray) -> None:
        """Start again from q (a reset of the bench, or the filter switched on mid-session)."""
        self.q_ref = np.asarray(q, dtype=float).copy()
        self._reset_period()

    def command(self, q_master: np.ndarray) -> np.ndarray:
        """The slave's reference for this master reading [rad]."""
        q_master = np.asarray(q_master, dtype=float)
        u = self._ee_delta(self.q_ref, q_master)
        r: FilterResult = self.filter.step(self.q_ref, u)
        if r.status is FilterStatus.STOPPED:
            log.debug("teleop filter stopped: %s", r.reason)
        if r.intervened:
            self.interventions += 1
            self._intervened = True
            self._intervention = max(self._intervention, float(r.intervention_rad))
            self._binding = [
                f"{c.sphere}/{c.primitive} h={c.h_m:.4f}" for c in r.binding_constraints
            ]
        self._dq_nom += r.dq_nominal
        self._dq_safe += r.dq_safe
        self.q_ref = self.q_ref + r.dq_safe
        return self.q_ref.copy()

    def _ee_delta(self, q_from: np.ndarray, q_to: np.ndarray) -> np.ndarray:
        T0, T1 = self._kin.tcp_pose(q_from), self._kin.tcp_pose(q_to)
        t = T1[:3, 3] - T0[:3, 3]
        w = Rotation.from_matrix(T1[:3, :3] @ T0[:3, :3].T).as_rotvec()
        cfg = self.filter.config
        nt, nw = float(np.linalg.norm(t)), float(np.linalg.norm(w))
        if nt > cfg.max_translation_m:
            t *= _BELOW_MAX * cfg.max_translation_m / nt
        if nw > cfg.max_rotation_rad:
            w *= _BELOW_MAX * cfg.max_rotation_rad / nw
        return np.concatenate((t, w))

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

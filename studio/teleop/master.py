"""The MASTER arm follows the operator's target EE pose with mink differential IK.

Each 500 Hz tick solves one IK step (frame task on the TCP, a posture task towards the home
configuration, configuration and velocity limits) and integrates it over 2 ms; the result is
the master's joint reading. Operators may also set the joints directly (joint sliders).
Targets that are NaN/Inf or out of the arm's reach are refused: the arm holds still.
"""

from __future__ import annotations

import logging
import time

import mink
import mujoco
import numpy as np

from policy.safety.panda import ARM_JOINTS, EndEffector
from studio.sim.robot import add_panda
from studio.teleop.errors import TeleopError
from studio.teleop.rates import MASTER_HZ

log = logging.getLogger(__name__)
SHOULDER_Z_M = 0.333
ARM_REACH_M = 0.855  # shoulder to flange, fully stretched
VELOCITY_LIMITS_RAD_S = (2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61)
SETTLED_RAD_S = 1e-5  # IK velocity below this on every joint: at rest (what is left of the
# posture task's slow null-space drift then adds up to ~2e-5 rad)


def _kinematic_model(ee: EndEffector) -> mujoco.MjModel:
    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    add_panda(spec, prefix="", pos=(0.0, 0.0, 0.0), end_effector=ee, role="master")
    return spec.compile()


class MasterFollower:
    """IK of the master arm in its own base frame (`T_base_tcp` targets); the simulator's
    `Leader` (studio.teleop.leader)."""

    steerable = True  # the page's inputs set its target

    def __init__(self, ee: EndEffector, home_q: np.ndarray, *, solver: str = "daqp"):
        self.ee = ee
        self.model = _kinematic_model(ee)
        self.configuration = mink.Configuration(self.model)
        self._arm_qadr = np.array([self.model.joint(j).qposadr[0] for j in ARM_JOINTS])
        self.solver = solver
        self.dt = 1.0 / MASTER_HZ
        q = self.configuration.q.copy()
        q[self._arm_qadr] = home_q
        self.configuration.update(q)
        self.tcp = mink.FrameTask(
            "tcp", "site", position_cost=1.0, orientation_cost=0.5, lm_damping=1e-6
        )
        self.posture = mink.PostureTask(self.model, cost=1e-3)
        self.posture.set_target(q)
        self.limits = [
            mink.ConfigurationLimit(self.model),
            mink.VelocityLimit(
                self.model, dict(zip(ARM_JOINTS, VELOCITY_LIMITS_RAD_S, strict=True))
            ),
        ]
        self.T_base_target = self.T_base_tcp()
        self.tcp.set_target(mink.SE3.from_matrix(self.T_base_target))
        self.gripper_closed = False
        self.timings: list[float] | None = None  # seconds per IK step, when a benchmark asks
        self._settled = False  # at rest on the current target: the next solve would give ~0

    @property
    def q(self) -> np.ndarray:
        return self.configuration.q[self._arm_qadr].copy()

    def T_base_tcp(self) -> np.ndarray:
        return self.configuration.get_transform_frame_to_world("tcp", "site").as_matrix()

    def max_reach_m(self) -> float:
        return ARM_REACH_M + float(np.hypot(self.ee.tcp_offset_m, self.ee.tcp_lateral_m))

    def set_target(self, T_base_tcp: np.ndarray, gripper_closed: bool | None = None) -> None:
        """A new target TCP pose (4x4, base frame). Raises TeleopError and keeps the old one if
        it is not finite or out of reach."""
        T = np.asarray(T_base_tcp, dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise TeleopError("Target pose must be a finite 4x4 transform; the arms hold still")
        R = T[:3, :3]
        if np.abs(R @ R.T - np.eye(3)).max() > 1e-4:
            raise TeleopError("Target rotation is not orthonormal; the arms hold still")
        dist = float(np.linalg.norm(T[:3, 3] - (0.0, 0.0, SHOULDER_Z_M)))
        if dist > self.max_reach_m():
            raise TeleopError(
                f"Target {np.round(T[:3, 3], 3).tolist()} m is out of reach ({dist:.2f} m from the "
                f"shoulder, at most {self.max_reach_m():.2f} m); the arms hold still"
            )
        if not np.array_equal(T, self.T_base_target):
            self._settled = False
        self.T_base_target = T.copy()
        self.tcp.set_target(mink.SE3.from_matrix(T))
        if gripper_closed is not None:
            self.gripper_closed = bool(gripper_closed)

    def set_joints(self, q: np.ndarray) -> None:
        """Place the master joints directly (joint sliders), within the joint limits."""
        q = np.asarray(q, dtype=float)
        if q.shape != (7,) or not np.all(np.isfinite(q)):
            raise TeleopError(f"Master joints must be 7 finite numbers [rad], got {q!r}")
        lo, hi = self.model.jnt_range[:7, 0], self.model.jnt_range[:7, 1]
        full = self.configuration.q.copy()
        full[self._arm_qadr] = np.clip(q, lo, hi)
        self.configuration.update(full)
        self._settled = False
        self.T_base_target = self.T_base_tcp()
        self.tcp.set_target(mink.SE3.from_matrix(self.T_base_target))

    def step(self) -> np.ndarray:
        """One 500 Hz IK step towards the target; returns the master's joint reading [rad].
        Once the arm rests on an unchanged target (`SETTLED_RAD_S`) the solve is skipped: an
        idle bench then spends nothing on IK, and what is left unsolved adds up to ~2e-5 rad."""
        if self._settled:
            return self.q
        t0 = time.perf_counter()
        v = mink.solve_ik(
            self.configuration,
            [self.tcp, self.posture],
            self.dt,
            self.solver,
            damping=1e-3,
            limits=self.limits,
        )
        self.configuration.integrate_inplace(v, self.dt)
        self._settled = float(np.abs(v).max()) < SETTLED_RAD_S
        if self.timings is not None:
            self.timings.append(time.perf_counter() - t0)
        return self.q

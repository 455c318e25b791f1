"""The simulated bench: table, the MASTER and SLAVE Pandas, the scenario, the two cameras.

Physics at 1 kHz (timestep 1 ms). The slave is joint-impedance controlled in physics (see
`robot.py`); the master is kinematic: `set_master` writes its joints directly.
Frames: the slave's base is the world origin on the table top, so world = robot base frame.
The master stands beside the slave, out of both cameras' view.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from functools import cached_property

import mujoco
import numpy as np

from policy.safety import workcells as wc
from policy.safety.panda import FINGER_OPEN_M, end_effector
from recorder.metadata import LIGHTINGS  # one definition: the episode record's
from studio.errors import StudioError
from studio.sim import groups
from studio.sim.impedance import JointImpedance
from studio.sim.robot import ArmNames, add_panda
from studio.sim.robot_frames import object_bodies
from studio.sim.scenarios import make_scenario
from studio.sim.scenarios.base import Scenario
from studio.sim.thermal import GAINS

TIMESTEP_S = 0.001
MASTER_BASE_M = (0.0, -1.0, 0.0)
TABLE_HALF_M = (0.7, 0.8, 0.02)
TABLE_CENTER_XY_M = (0.35, 0.0)
TABLE_HEIGHT_M = 0.75


@dataclass(frozen=True)
class CameraMount:
    """A fixed camera: position and look-at point [m, world], vertical field of view [deg]."""

    name: str
    pos_m: tuple[float, float, float]
    look_at_m: tuple[float, float, float]
    fovy_deg: float


# A side-mounted RealSense-like RGB-D camera and, beside it, the Topdon TC001 LWIR camera.
RGBD_CAMERA = CameraMount("rgbd_camera", (1.02, -0.62, 0.78), (0.46, 0.02, 0.17), 42.5)
THERMAL_CAMERA = CameraMount("thermal_camera", (0.99, -0.52, 0.81), (0.46, 0.02, 0.17), 43.5)


SEED_MAX = 2**31 - 1  # seeds a layout; what every client's page and every file can carry


@dataclass(frozen=True)
class WorldConfig:
    scenario: str
    seed: int = 0
    variant: str | None = None
    prompt: str | None = None
    lighting: str = "normal"
    thermal_gain: str = "auto"  # the thermal camera's gain (`studio/sim/thermal.py`, GAINS)
    swap: bool = False  # the layout's two targets trade roles (`Scenario.swap`, hot_cold only)

    def __post_init__(self) -> None:
        seed = self.seed
        if (
            isinstance(seed, bool)
            or not isinstance(seed, int | np.integer)
            or not (0 <= seed <= SEED_MAX)
        ):
            raise StudioError(f"Seed must be a whole number from 0 to {SEED_MAX}, got {seed!r}")
        if self.lighting not in LIGHTINGS:
            raise StudioError(f"Unknown lighting {self.lighting!r}; available: {list(LIGHTINGS)}")
        if self.thermal_gain not in GAINS:
            raise StudioError(
                f"Unknown thermal gain {self.thermal_gain!r}; available: {list(GAINS)}"
            )


def _xyaxes(mount: CameraMount) -> list[float]:
    fwd = np.subtract(mount.look_at_m, mount.pos_m)
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, (0.0, 0.0, 1.0))
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    return [*right, *up]


def build_spec(scenario: Scenario) -> tuple[mujoco.MjSpec, ArmNames, ArmNames]:
    spec = mujoco.MjSpec()
    spec.modelname = f"safenight_{scenario.name}"
    spec.compiler.degree = False
    spec.option.timestep = TIMESTEP_S
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC  # grasps hold: pyramidal cones slip
    spec.option.impratio = 10.0
    spec.stat.extent = 2.0
    spec.stat.center = (0.4, 0.0, 0.2)
    spec.visual.map.znear = 0.005  # x extent: 1 cm
    spec.visual.map.zfar = 6.0  # x extent: 12 m, beyond the 5 m depth clip
    spec.visual.global_.offwidth = 640
    spec.visual.global_.offheight = 480
    spec.visual.headlight.ambient = (0.25, 0.25, 0.25)
    spec.visual.headlight.diffuse = (0.35, 0.35, 0.35)
    spec.visual.quality.shadowsize = 0
    spec.visual.quality.offsamples = 0  # no MSAA: 4x costs several ms per frame on the CPU

    world = spec.worldbody
    # Lights without shadows: a shadow-casting light costs ~40 ms per frame on Mesa's CPU path.
    world.add_light(
        name="key",
        pos=(0.6, -0.4, 2.0),
        dir=(-0.1, 0.2, -1.0),
        diffuse=(0.7, 0.7, 0.68),
        castshadow=False,
    )
    world.add_light(
        name="fill",
        pos=(1.5, 0.5, 1.5),
        dir=(-1.0, -0.3, -0.8),
        diffuse=(0.25, 0.25, 0.27),
        castshadow=False,
    )
    ct, ca = groups.CONTACT_WORLD
    world.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=(2.5, 2.5, 0.1),
        pos=(0, 0, -TABLE_HEIGHT_M),
        rgba=(0.42, 0.42, 0.45, 1),
        contype=ct,
        conaffinity=ca,
        group=groups.WORLD,
    )
    hx, hy, hz = TABLE_HALF_M
    world.add_geom(
        name="table",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=TABLE_HALF_M,
        pos=(*TABLE_CENTER_XY_M, wc.TABLE_TOP_Z_M - hz),
        rgba=(0.72, 0.66, 0.56, 1),
        friction=(1.0, 0.02, 0.002),
        contype=ct,
        conaffinity=ca,
        group=groups.WORLD,
    )
    for i, (sx, sy) in enumerate([(1, 1), (1, -1), (-1, 1), (-1, -1)]):
        leg_h = (TABLE_HEIGHT_M - 2 * hz) / 2
        world.add_geom(
            name=f"table_leg_{i}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=(0.03, 0.03, leg_h),
            pos=(TABLE_CENTER_XY_M[0] + sx * (hx - 0.05), sy * (hy - 0.05), -2 * hz - leg_h),
            rgba=(0.3, 0.3, 0.3, 1),
            contype=0,
            conaffinity=0,
            group=groups.WORLD,
        )
    world.add_geom(
        name="master_stand",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=(0.25, 0.25, TABLE_HEIGHT_M / 2),
        pos=(MASTER_BASE_M[0], MASTER_BASE_M[1], -TABLE_HEIGHT_M / 2),
        rgba=(0.3, 0.3, 0.32, 1),
        contype=0,
        conaffinity=0,
        group=groups.MASTER_VISUAL,
    )
    for mount in (RGBD_CAMERA, THERMAL_CAMERA):
        world.add_camera(
            name=mount.name, pos=mount.pos_m, xyaxes=_xyaxes(mount), fovy=mount.fovy_deg
        )

    ee = end_effector(scenario.end_effector)
    slave = add_panda(
        spec, prefix="slave/", pos=(0.0, 0.0, wc.TABLE_TOP_Z_M), end_effector=ee, role="slave"
    )
    master = add_panda(spec, prefix="master/", pos=MASTER_BASE_M, end_effector=ee, role="master")
    scenario.build(spec)
    return spec, slave, master


class World:
    """One episode's MuJoCo world: model, data, the scenario, and the arms' names.

    The physics thread owns `data`; others read `snapshot()` copies.
    """

    def __init__(self, config: WorldConfig):
        self.config = config
        self.scenario = make_scenario(
            config.scenario,
            seed=config.seed,
            variant=config.variant,
            prompt=config.prompt,
            swap=config.swap,
        )
        spec, self.slave, self.master = build_spec(self.scenario)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self._slave_qadr = np.array([self.model.joint(j).qposadr[0] for j in self.slave.joints])
        self._slave_dadr = np.array([self.model.joint(j).dofadr[0] for j in self.slave.joints])
        self._master_qadr = np.array([self.model.joint(j).qposadr[0] for j in self.master.joints])
        self._master_dadr = np.array([self.model.joint(j).dofadr[0] for j in self.master.joints])
        self._slave_act = np.array([self.model.actuator(a).id for a in self.slave.actuators])
        self.impedance = JointImpedance(
            self.home_q, self.model.actuator_ctrlrange[self._slave_act, 1]
        )
        self.has_fingers = ee_has_fingers = end_effector(self.scenario.end_effector).uses_hand
        self._grip_act = (
            (
                self.model.actuator(self.slave.gripper_actuator).id,
                self.model.actuator(self.master.gripper_actuator).id,
            )
            if ee_has_fingers
            else None
        )
        self.reset()

    @property
    def home_q(self) -> np.ndarray:
        return np.asarray(wc.HOME_Q[self.scenario.name], dtype=float)

    @property
    def time_ns(self) -> int:
        return int(round(self.data.time * 1e9))

    def reset(self) -> None:
        mujoco.mj_resetData(self.model, self.data)
        q = self.home_q
        self.data.qpos[self._slave_qadr] = q
        self.data.qpos[self._master_qadr] = q
        self.impedance.set_point(q)
        if self._grip_act is not None:
            for prefix in (self.slave, self.master):
                for j in prefix.finger_joints:
                    self.data.joint(j).qpos = FINGER_OPEN_M
            self.data.ctrl[list(self._grip_act)] = FINGER_OPEN_M
        mujoco.mj_forward(self.model, self.data)

    def set_slave_command(
        self,
        q_cmd: np.ndarray,
        gripper_closed: bool | None = None,
        qd_cmd: np.ndarray | None = None,
    ) -> None:
        """The slave's joint-impedance set point [rad] (velocity [rad/s], and gripper), held
        until the next command."""
        self.impedance.set_point(q_cmd, qd_cmd)
        if gripper_closed is not None and self._grip_act is not None:
            self.data.ctrl[self._grip_act[0]] = 0.0 if gripper_closed else FINGER_OPEN_M

    def set_master(self, q: np.ndarray, gripper_closed: bool | None = None) -> None:
        """Place the kinematic master arm at `q` [rad]."""
        self.data.qpos[self._master_qadr] = q
        self.data.qvel[self._master_dadr] = 0.0
        if gripper_closed is not None and self._grip_act is not None:
            self.data.ctrl[self._grip_act[1]] = 0.0 if gripper_closed else FINGER_OPEN_M

    def T_world_site(self, name: str) -> np.ndarray:
        """Pose (4x4) of a site, e.g. `self.slave.tcp_site`, in the world (= slave base) frame."""
        site = self.data.site(name)
        return _pose(site.xmat, site.xpos)

    def T_world_body(self, name: str) -> np.ndarray:
        """Pose (4x4) of a body in the world frame."""
        body = self.data.body(name)
        return _pose(body.xmat, body.xpos)

    def T_base_slave_tcp(self) -> np.ndarray:
        return self.T_world_site(self.slave.tcp_site)

    def slave_tau(self) -> np.ndarray:
        """Joint torques the impedance law applied in the last step [N m]."""
        return self.data.actuator_force[self._slave_act].copy()

    def gripper_width(self) -> float:
        """Opening of the slave's fingers [m] (0 for tools without fingers)."""
        if not self.has_fingers:
            return 0.0
        return float(sum(self.data.joint(j).qpos[0] for j in self.slave.finger_joints))

    def slave_q(self) -> np.ndarray:
        return self.data.qpos[self._slave_qadr].copy()

    def slave_qd(self) -> np.ndarray:
        return self.data.qvel[self._slave_dadr].copy()

    def master_q(self) -> np.ndarray:
        return self.data.qpos[self._master_qadr].copy()

    def step(self, n: int = 1) -> None:
        """Advance physics by `n` 1 ms steps; the master stays where it was put."""
        m, d = self.model, self.data
        q_master = d.qpos[self._master_qadr].copy()
        for _ in range(n):
            mujoco.mj_step1(m, d)  # positions and velocities: qfrc_bias at the current state
            d.ctrl[self._slave_act] = self.impedance.torque(
                d.qpos[self._slave_qadr], d.qvel[self._slave_dadr], d.qfrc_bias[self._slave_dadr]
            )
            mujoco.mj_step2(m, d)
            d.qpos[self._master_qadr] = q_master
            d.qvel[self._master_dadr] = 0.0

    def snapshot(self) -> mujoco.MjData:
        """A copy of the state for renderers on other threads."""
        return copy.copy(self.data)

    @cached_property
    def moving_objects(self) -> tuple[tuple[str, int], ...]:
        """(`/tf` frame id, body id) of the scenario's objects that can move (free joints)."""
        named = [(o.name, o.center_body) for o in self.scenario.objects() if o.center_body]
        return object_bodies(self.model, named)

    def success(self) -> bool:
        return self.scenario.success(self.model, self.data)


def _pose(xmat: np.ndarray, xpos: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.reshape(xmat, (3, 3))
    T[:3, 3] = xpos
    return T

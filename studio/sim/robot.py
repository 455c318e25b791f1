"""The Franka Panda from example-robot-data's URDF and meshes, built into an MjSpec.

Visual meshes: the COLLADA files converted once into cached OBJ parts (`meshes.py`).
Collision: the URDF's STL meshes (MuJoCo takes their convex hulls) and the finger boxes.
The SLAVE arm has a torque motor per joint (limits = the URDF efforts), driven at every 1 ms
step by the joint impedance law of `impedance.py`. The MASTER arm is kinematic: its joints are
written by the operator, it has no actuators and never touches anything.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import mujoco
import numpy as np

from policy.safety.panda import (
    ARM_JOINTS,
    FINGER_OPEN_M,
    FLANGE_LINK,
    EndEffector,
    T_flange_tool,
    panda_urdf_path,
    resolve_package_uri,
)
from studio.sim import groups
from studio.sim.meshes import visual_parts
from studio.sim.urdf import Geometry, Joint, Urdf, read_urdf

ARMATURE = 0.1
FINGER_FORCE_N = 70.0
HAND_LINKS = ("panda_hand", "panda_leftfinger", "panda_rightfinger", "panda_hand_tcp")


@dataclass(frozen=True)
class ArmNames:
    """Names of one arm's elements in the compiled model."""

    prefix: str

    def joint(self, i: int) -> str:
        return f"{self.prefix}{ARM_JOINTS[i]}"

    @property
    def joints(self) -> tuple[str, ...]:
        return tuple(f"{self.prefix}{j}" for j in ARM_JOINTS)

    @property
    def actuators(self) -> tuple[str, ...]:
        return tuple(f"{self.prefix}act{i + 1}" for i in range(7))

    @property
    def gripper_actuator(self) -> str:
        return f"{self.prefix}act_gripper"

    @property
    def finger_joints(self) -> tuple[str, str]:
        return (f"{self.prefix}panda_finger_joint1", f"{self.prefix}panda_finger_joint2")

    @property
    def tcp_site(self) -> str:
        return f"{self.prefix}tcp"

    @property
    def base_body(self) -> str:
        return f"{self.prefix}panda_link0"

    def body(self, link: str) -> str:
        return f"{self.prefix}{link}"


@cache
def _urdf() -> Urdf:
    return read_urdf(panda_urdf_path())


def _mesh_name(spec: mujoco.MjSpec, path: str) -> str:
    """Register a mesh file once per spec and return its name."""
    name = "mesh_" + path.replace("/", "_").replace(".", "_")[-60:]
    if not any(m.name == name for m in spec.meshes):
        spec.add_mesh(name=name, file=path)
    return name


def _add_visuals(
    spec: mujoco.MjSpec, body: mujoco.MjsBody, geoms: list[Geometry], group: int
) -> None:
    for g in geoms:
        if g.kind != "mesh":
            continue
        for part in visual_parts(resolve_package_uri(g.mesh_uri)):
            body.add_geom(
                type=mujoco.mjtGeom.mjGEOM_MESH,
                meshname=_mesh_name(spec, str(part.path)),
                pos=g.origin.xyz,
                quat=g.origin.quat,
                rgba=part.rgba,
                group=group,
                contype=0,
                conaffinity=0,
                density=0,
            )


def _add_collisions(
    spec: mujoco.MjSpec, body: mujoco.MjsBody, geoms: list[Geometry], collide: bool
) -> None:
    contype, conaffinity = groups.CONTACT_ROBOT if collide else groups.CONTACT_NONE
    for g in geoms:
        common = dict(
            pos=g.origin.xyz,
            quat=g.origin.quat,
            group=groups.COLLISION,
            contype=contype,
            conaffinity=conaffinity,
            density=0,
            rgba=(0.8, 0.3, 0.3, 0.5),
        )
        if g.kind == "mesh":
            path = str(resolve_package_uri(g.mesh_uri))
            body.add_geom(
                type=mujoco.mjtGeom.mjGEOM_MESH, meshname=_mesh_name(spec, path), **common
            )
        else:
            body.add_geom(
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=[s / 2 for s in g.box_size],
                friction=(1.5, 0.02, 0.002),
                condim=4,
                **common,
            )


def _add_tool(
    spec: mujoco.MjSpec,
    flange: mujoco.MjsBody,
    ee: EndEffector,
    names: ArmNames,
    *,
    collide: bool,
    visual_group: int,
) -> None:
    T = T_flange_tool()
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, T[:3, :3].ravel())
    tool = flange.add_body(name=names.body(f"tool_{ee.name}"), quat=quat)
    tool.add_site(name=names.tcp_site, pos=ee.tcp_tool_m, size=[0.005] * 3, group=groups.COLLISION)
    contype, conaffinity = groups.CONTACT_ROBOT if collide else groups.CONTACT_NONE
    for s in ee.shapes:
        kind = mujoco.mjtGeom.mjGEOM_BOX if s.kind == "box" else mujoco.mjtGeom.mjGEOM_CYLINDER
        size = list(s.size) + [0.0] * (3 - len(s.size))
        tool.add_geom(
            name=names.body(s.name),
            type=kind,
            size=size,
            pos=s.pos_tool,
            quat=s.quat_tool,
            rgba=s.rgba,
            group=visual_group,
            contype=contype,
            conaffinity=conaffinity,
            mass=0.05,
            friction=(1.0, 0.02, 0.002),
        )


def add_panda(
    spec: mujoco.MjSpec,
    *,
    prefix: str,
    pos: tuple[float, float, float],
    end_effector: EndEffector,
    role: str,
) -> ArmNames:
    """Add one Panda (role "slave" or "master") with `end_effector` to `spec`'s world body."""
    if role not in ("slave", "master"):
        raise ValueError(f"role must be 'slave' or 'master', got {role!r}")
    slave = role == "slave"
    visual_group = groups.SLAVE_VISUAL if slave else groups.MASTER_VISUAL
    names = ArmNames(prefix)
    urdf = _urdf()

    def build(link_name: str, parent: mujoco.MjsBody, joint: Joint | None) -> None:
        if not end_effector.uses_hand and link_name in HAND_LINKS:
            return
        link = urdf.links[link_name]
        origin = joint.origin if joint else None
        body = parent.add_body(
            name=names.body(link_name),
            pos=origin.xyz if origin else pos,
            quat=origin.quat if origin else (1, 0, 0, 0),
        )
        if link.inertial and link.inertial.mass > 0:
            ixx, iyy, izz, ixy, ixz, iyz = link.inertial.inertia
            body.ipos = link.inertial.origin.xyz
            body.iquat = link.inertial.origin.quat
            body.mass = link.inertial.mass
            body.fullinertia = [ixx, iyy, izz, ixy, ixz, iyz]
            body.explicitinertial = True
        if joint is not None and joint.kind in ("revolute", "prismatic"):
            hinge = joint.kind == "revolute"
            body.add_joint(
                name=names.body(joint.name),
                type=mujoco.mjtJoint.mjJNT_HINGE if hinge else mujoco.mjtJoint.mjJNT_SLIDE,
                axis=joint.axis,
                range=(joint.lower, joint.upper),
                armature=ARMATURE if hinge else 0.01,
                damping=1.0 if hinge else 5.0,
            )
        _add_visuals(spec, body, link.visuals, visual_group)
        _add_collisions(spec, body, link.collisions, collide=slave)
        if link_name == "panda_hand_tcp":
            body.add_site(name=names.tcp_site, size=[0.005] * 3, group=groups.COLLISION)
        if link_name == FLANGE_LINK and not end_effector.uses_hand:
            _add_tool(spec, body, end_effector, names, collide=slave, visual_group=visual_group)
        for child in urdf.children(link_name):
            build(child.child, body, child)

    build(urdf.root, spec.worldbody, None)

    joints = {j.name: j for j in urdf.joints}
    for i, jname in enumerate(ARM_JOINTS):
        if not slave:
            break
        effort = joints[jname].effort
        spec.add_actuator(
            name=names.actuators[i],
            target=names.joint(i),
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            gainprm=[1.0] + [0] * 9,
            ctrlrange=(-effort, effort),
            ctrllimited=True,
        )
    if end_effector.uses_hand:
        f1, f2 = names.finger_joints
        spec.add_equality(
            type=mujoco.mjtEq.mjEQ_JOINT,
            name1=f2,
            name2=f1,
            data=[0, 1, 0, 0, 0] + [0] * 7,
            objtype=mujoco.mjtObj.mjOBJ_JOINT,
        )
        spec.add_actuator(
            name=names.gripper_actuator,
            target=f1,
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            gainprm=[2000.0] + [0] * 9,
            biasprm=[0, -2000.0, -100.0] + [0] * 7,
            biastype=mujoco.mjtBias.mjBIAS_AFFINE,
            ctrlrange=(0.0, FINGER_OPEN_M),
            forcerange=(-FINGER_FORCE_N, FINGER_FORCE_N),
            forcelimited=True,
            ctrllimited=True,
        )
    return names

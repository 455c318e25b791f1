"""Panda kinematics for the filter (pinocchio, the example-robot-data URDF), base frame = world.

One `evaluate(q)` per control step runs pinocchio's `computeJointJacobians` once (forward
kinematics + the joint motion axes in the base frame) and derives from it, with a handful of
vectorised numpy operations, everything the CBF-QP needs:

- `T_base_tcp` (4x4) and `J_tcp` (6x7): the TCP's geometric Jacobian, rows [v; w] in base-frame
  axes at the TCP (pinocchio's LOCAL_WORLD_ALIGNED), the frame in which `u_vla` is expressed;
- `centers_base_m` (S, 3): the collision-sphere centres.

For a point c rigidly attached after revolute joint j, its velocity per unit qdot_j is
`v0_j + w_j x c`, with (v0_j, w_j) the j-th column of pinocchio's world-frame joint Jacobian
`data.J`. Hence the CBF row of a pair with unit normal n (gradient of the distance w.r.t. c):
`n^T J_c = n^T Jv0 + (c x n)^T Jw`, masked to the joints before the sphere's link
(`kernels.cbf_rows`).
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from policy.safety import kernels
from policy.safety.errors import SafetyInputError
from policy.safety.panda import (
    ARM_JOINTS,
    FINGER_JOINTS,
    FLANGE_LINK,
    N_JOINTS,
    EndEffector,
    end_effector,
    panda_urdf_path,
)
from policy.safety.spheres import DEFAULT_SPHERES, SphereModel, sphere_model

TCP_FRAME = "safety_tcp"


class KinematicState(NamedTuple):
    """The robot at one configuration (all in the robot base frame)."""

    q_rad: np.ndarray  # (7,)
    T_base_tcp: np.ndarray  # (4, 4)
    J_tcp: np.ndarray  # (6, 7), [v [m/rad]; w [rad/rad]] at the TCP, base axes
    centers_base_m: np.ndarray  # (S, 3)
    Jv0: np.ndarray  # (3, 7) linear part of the world-frame joint Jacobian (at the origin)
    Jw: np.ndarray  # (3, 7) joint axes in the base frame


def _skew(p: np.ndarray) -> np.ndarray:
    return np.array(((0.0, -p[2], p[1]), (p[2], 0.0, -p[0]), (-p[1], p[0], 0.0)))


class PandaKinematics:
    """The 7-DoF arm (fingers locked; the gripper is decoupled) with an end effector's TCP and
    its collision spheres."""

    def __init__(
        self, ee: EndEffector | str, spheres: SphereModel, *, urdf_path: Path | None = None
    ) -> None:
        self.end_effector = end_effector(ee) if isinstance(ee, str) else ee
        if spheres.end_effector != self.end_effector.name:
            raise SafetyInputError(
                f"sphere model is for {spheres.end_effector!r}, not {self.end_effector.name!r}"
            )
        self.spheres = spheres
        full = pin.buildModelFromUrdf(str(urdf_path or panda_urdf_path()))
        locked = [full.getJointId(n) for n in FINGER_JOINTS if full.existJointName(n)]
        self.model = pin.buildReducedModel(full, locked, pin.neutral(full))
        names = [self.model.names[i] for i in range(1, self.model.njoints)]
        if tuple(names) != ARM_JOINTS:
            raise SafetyInputError(f"expected the arm joints {ARM_JOINTS}, the URDF has {names}")
        flange = self.model.frames[self.model.getFrameId(FLANGE_LINK)]
        T_joint7_tcp = flange.placement * pin.SE3(self.end_effector.T_flange_tcp)
        self.model.addFrame(pin.Frame(TCP_FRAME, N_JOINTS, T_joint7_tcp, pin.FrameType.OP_FRAME))
        self.data = self.model.createData()
        self._tcp_id = self.model.getFrameId(TCP_FRAME)
        self.q_min_rad = np.array(self.model.lowerPositionLimit, dtype=float)
        self.q_max_rad = np.array(self.model.upperPositionLimit, dtype=float)
        self._attach_spheres()

    @classmethod
    def for_end_effector(
        cls, ee: EndEffector | str, *, spheres: str = DEFAULT_SPHERES
    ) -> PandaKinematics:
        """The Panda with `ee` (gripper / scoop / stick) and the `spheres` model on it."""
        return cls(ee, sphere_model(ee, spheres))

    def _attach_spheres(self) -> None:
        S = len(self.spheres)
        joint = np.empty(S, dtype=int)
        c_joint = np.empty((S, 3))
        for i, (link, c_link) in enumerate(
            zip(self.spheres.links, self.spheres.centers_link_m, strict=True)
        ):
            if not self.model.existFrame(link):
                raise SafetyInputError(f"sphere {self.spheres.names[i]!r}: no frame {link!r}")
            frame = self.model.frames[self.model.getFrameId(link)]
            joint[i] = frame.parentJoint
            c_joint[i] = frame.placement.act(np.asarray(c_link, dtype=float))
        if np.any(joint < 1):
            raise SafetyInputError("a collision sphere is attached to the fixed base")
        self.sphere_joint = joint  # (S,) 1..7, the joint whose frame carries sphere i
        self.centers_joint_m = c_joint  # (S, 3) sphere centres in their joint's frame
        # mask[i, j]: joint j+1 moves sphere i.
        self.ancestor_mask = np.arange(1, N_JOINTS + 1)[None, :] <= joint[:, None]
        # Upper bound on |c_i - p_j| over all q: chain of joint offsets + the sphere's offset.
        offsets = np.array(
            [np.linalg.norm(self.model.jointPlacements[j].translation) for j in range(8)]
        )
        lever = np.zeros((S, N_JOINTS))
        for i in range(S):
            for j in range(1, joint[i] + 1):
                lever[i, j - 1] = offsets[j + 1 : joint[i] + 1].sum() + np.linalg.norm(c_joint[i])
        self.lever_bound_m = lever  # (S, 7): |d c_i| <= lever_bound_m @ |dq|

    def evaluate(self, q_rad: np.ndarray) -> KinematicState:
        """Forward kinematics, the TCP Jacobian and the sphere centres at `q_rad` (7,)."""
        model, data = self.model, self.data
        pin.computeJointJacobians(model, data, q_rad)
        T_base_tcp = pin.updateFramePlacement(model, data, self._tcp_id).homogeneous
        J_tcp = pin.getFrameJacobian(model, data, self._tcp_id, pin.LOCAL_WORLD_ALIGNED)
        J = data.J.copy()  # data.J is a view into pinocchio's workspace, overwritten next call
        # tolist() converts the placements in one call (indexing oMi costs ~1 us per joint).
        T = np.array([M.homogeneous for M in data.oMi.tolist()])  # (8, 4, 4), universe first
        centers = kernels.sphere_centers(T, self.centers_joint_m, self.sphere_joint)
        return KinematicState(q_rad, T_base_tcp, J_tcp, centers, J[:3], J[3:])

    def tcp_pose(self, q_rad: np.ndarray) -> np.ndarray:
        """T_base_tcp (4, 4) at `q_rad`: forward kinematics only (no Jacobians, no spheres)."""
        pin.forwardKinematics(self.model, self.data, q_rad)
        return pin.updateFramePlacement(self.model, self.data, self._tcp_id).homogeneous

    def sphere_centers(self, q_rad: np.ndarray) -> np.ndarray:
        """(S, 3) sphere centres at `q_rad` from forward kinematics alone (no Jacobians): the
        filter's exact check of a step. Leaves pinocchio's data at q_rad."""
        pin.forwardKinematics(self.model, self.data, q_rad)
        T = np.array([M.homogeneous for M in self.data.oMi.tolist()])
        return kernels.sphere_centers(T, self.centers_joint_m, self.sphere_joint)

    def joint_placements(self, q_rad: np.ndarray) -> np.ndarray:
        """(8, 4, 4) joint placements at `q_rad` from forward kinematics alone (the exact
        check of a step on the mesh model). Leaves pinocchio's data at q_rad."""
        pin.forwardKinematics(self.model, self.data, q_rad)
        return np.array([M.homogeneous for M in self.data.oMi.tolist()])

    def sphere_jacobians(self, state: KinematicState) -> np.ndarray:
        """(S, 3, 7) d c_i / d q in the base frame (used by tests and tools, not the hot path)."""
        c = state.centers_base_m
        S = len(c)
        J = np.empty((S, 3, N_JOINTS))
        for i in range(S):
            J[i] = (state.Jv0 - _skew(c[i]) @ state.Jw) * self.ancestor_mask[i]
        return J

    def clip_to_limits(self, q_rad: np.ndarray) -> np.ndarray:
        return np.clip(q_rad, self.q_min_rad, self.q_max_rad)

"""Action labels at the policy rate: the paper's 7-D action from the slave's motion.

a_k = (p_{k+1} - p_k,  log(R_{k+1} R_k^T),  g_k)
  p, R: the slave TCP position [m] and orientation in the robot base frame at t_k = k / 10 Hz,
  log: the rotation vector (axis-angle [rad]) of the base-frame rotation increment,
  g_k: the binary gripper command (1 closed, 0 open) at t_k.
Label k is known at t_{k+1} and stamped t_k (the observation it belongs to).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def ee_delta_action(
    T_base_tcp_k: np.ndarray, T_base_tcp_next: np.ndarray, gripper_closed: bool
) -> np.ndarray:
    """(7,) action between two TCP poses (4x4, base frame)."""
    dp = T_base_tcp_next[:3, 3] - T_base_tcp_k[:3, 3]
    dR = T_base_tcp_next[:3, :3] @ T_base_tcp_k[:3, :3].T
    rotvec = Rotation.from_matrix(dR).as_rotvec()
    return np.concatenate([dp, rotvec, [1.0 if gripper_closed else 0.0]])


def apply_ee_delta(T_base_tcp: np.ndarray, action: np.ndarray) -> np.ndarray:
    """The pose an action leads to (inverse of `ee_delta_action` for the pose part)."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(action[3:6]).as_matrix() @ T_base_tcp[:3, :3]
    T[:3, 3] = T_base_tcp[:3, 3] + action[:3]
    return T

"""Joint impedance control of the slave, evaluated at every 1 ms physics step:

    tau = K_p (q_d - q) + K_d (qd_d - qd) + c(q, qd),     clipped to the URDF effort limits

with c the bias forces of MuJoCo's model (gravity + Coriolis/centrifugal, `qfrc_bias`) at the
current state, q_d / qd_d the commanded joint position / velocity. The velocity reference
removes the lag a pure PD has when tracking a moving set point (K_d qd / K_p).
"""

from __future__ import annotations

import numpy as np

# Stiffness [N m / rad] and damping [N m s / rad]: about critically damped with the link
# inertias plus armature.
KP = np.array([600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0])
KD = np.array([50.0, 50.0, 50.0, 50.0, 20.0, 15.0, 5.0])


class JointImpedance:
    def __init__(self, q0: np.ndarray, effort_limits: np.ndarray):
        self.q_d = np.asarray(q0, dtype=float).copy()
        self.qd_d = np.zeros(7)
        self.effort = np.asarray(effort_limits, dtype=float)

    def set_point(self, q_d: np.ndarray, qd_d: np.ndarray | None = None) -> None:
        self.q_d = np.asarray(q_d, dtype=float).copy()
        self.qd_d = np.zeros(7) if qd_d is None else np.asarray(qd_d, dtype=float).copy()

    def torque(self, q: np.ndarray, qd: np.ndarray, bias: np.ndarray) -> np.ndarray:
        tau = KP * (self.q_d - q) + KD * (self.qd_d - qd) + bias
        return np.clip(tau, -self.effort, self.effort)

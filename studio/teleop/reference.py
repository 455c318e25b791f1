"""Master readings into safe slave references through one CBF-QP filter, with no simulator.

Each reading becomes the EE delta from the slave's last safe reference q_ref to the master's TCP
pose,

    u = (p_master - p_ref,  log(R_master R_ref^T))     (base frame; clipped to the filter's
                                                        largest accepted command)

and the filter turns it into dq_safe; the next reference is q_ref + dq_safe. The simulated
session (`safe_follow.SafeFollower`, which adds the physics' own measurements) and a real
slave's control loop (`studio.hardware.franka.SlaveLoop`) both follow it.
"""

from __future__ import annotations

import logging

import numpy as np
from scipy.spatial.transform import Rotation

from policy.safety.filter import SafetyFilter
from policy.safety.result import FilterResult, FilterStatus

log = logging.getLogger(__name__)
_BELOW_MAX = 0.999  # a clipped command stays inside the filter's accepted size


class SafeReference:
    """The slave's safe reference, moved by each master reading (not thread-safe)."""

    def __init__(self, safety_filter: SafetyFilter, q_start: np.ndarray) -> None:
        self.filter = safety_filter
        self._kin = safety_filter.robot
        self.q_ref = np.asarray(q_start, dtype=float).copy()
        self.interventions = 0  # readings the filter changed, since the start

    def reset(self, q: np.ndarray) -> None:
        self.q_ref = np.asarray(q, dtype=float).copy()

    def step(self, q_master: np.ndarray) -> FilterResult:
        """Move the reference towards the master's TCP pose as far as the filter lets it."""
        u = self.ee_delta(self.q_ref, np.asarray(q_master, dtype=float))
        r = self.filter.step(self.q_ref, u)
        if r.status is FilterStatus.STOPPED:
            log.debug("filter stopped: %s", r.reason)
        if r.intervened:
            self.interventions += 1
        self.q_ref = self.q_ref + r.dq_safe
        return r

    def command(self, q_master: np.ndarray) -> np.ndarray:
        """The slave's reference for this master reading [rad]."""
        self.step(q_master)
        return self.q_ref.copy()

    def ee_delta(self, q_from: np.ndarray, q_to: np.ndarray) -> np.ndarray:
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

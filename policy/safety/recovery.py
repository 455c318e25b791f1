"""Checks on QP answers and the fallback step of an infeasible CBF-QP.

Fallback (the QP of eq. cbf_qp has no solution, e.g. the robot is already inside an obstacle):

    dq_fb = argmin_dq  1/2 ||dq - dq_rec||^2
            s.t.  grad h_k^T dq >= 0              for violated pairs (h_k < 0): never deeper
                  grad h_k^T dq + h_k >= 0        for the others: stay safe (to first order)
                  min(lb, 0) <= dq <= max(ub, 0)

with the recovery target dq_rec = sum_k (-h_k) grad h_k / ||grad h_k||^2 over violated pairs
(each term alone would undo its violation) plus a pull back inside the joint limits. The exact
check of the step (`SafetyFilter`) then holds it to "no pair deeper, no safe pair unsafe".
dq = 0 satisfies every row, so the fallback QP is always feasible; only a solver failure
leaves it without an answer (the filter then stops).
"""

from __future__ import annotations

import numpy as np

from policy.safety import assess
from policy.safety.config import FilterConfig
from policy.safety.kinematics import N_JOINTS
from policy.safety.qp import QpSolution, QpSolver, QpStatus


def checked(
    x: np.ndarray | None,
    A: np.ndarray,
    lower: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    tol: float,
) -> np.ndarray | None:
    """A solver's answer clipped to the joint bounds, or None if it is not finite or violates a
    bound or a row by more than `tol`."""
    if x is None:
        return None
    out, ok = assess.clip_checked(x, A, lower, lb, ub, tol)
    return out if ok else None


def fallback_step(
    solver: QpSolver,
    q: np.ndarray,
    h_active: np.ndarray,
    A: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    q_min: np.ndarray,
    q_max: np.ndarray,
    config: FilterConfig,
) -> QpSolution:
    """The recovery step of the module docstring (x is None when the solver fails)."""
    gamma = config.gamma
    violated = h_active < 0.0
    norms2 = np.maximum((A * A).sum(axis=1), 1e-12)
    w = np.where(violated, -h_active / norms2, 0.0)
    target = w @ A + gamma * (np.clip(q, q_min, q_max) - q)
    lower = np.where(violated, 0.0, -h_active)
    lb_f, ub_f = np.minimum(lb, 0.0), np.maximum(ub, 0.0)
    sol = solver.solve(np.eye(N_JOINTS), -target, A, lower, lb_f, ub_f)
    if sol.status is not QpStatus.OPTIMAL:
        return QpSolution(None, sol.status, sol.solve_time_us)
    x = checked(sol.x, A, lower, lb_f, ub_f, config.feasibility_tol)
    return QpSolution(x, QpStatus.OPTIMAL if x is not None else QpStatus.FAILED, sol.solve_time_us)

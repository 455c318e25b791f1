"""`FilterResult`: what one filter step did, with its interventions first-class.

The studio draws `dq_nominal` against `dq_safe` (or their EE deltas) and the active constraints;
the recorder stores `as_dict()` on `/safety/filter`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from enum import Enum
from functools import cached_property
from typing import Any

import numpy as np

from policy.safety import kernels
from policy.safety.panda import N_JOINTS


class FilterStatus(str, Enum):
    """How `dq_safe` was obtained (cf. Drake's DifferentialInverseKinematicsStatus)."""

    SOLVED = "solved"  # the CBF-QP's optimum (the nominal step itself when it is feasible)
    FALLBACK = "fallback"  # the QP was infeasible: the recovery step (never deeper)
    STOPPED = "stopped"  # zero motion: invalid input or solver failure


@dataclass(frozen=True)
class ActiveConstraint:
    """One CBF row: robot part (a collision part, or a sphere of the sphere model) vs
    primitive, its h [m] at q, and whether it binds at dq_safe. `sphere` keeps its name from
    the sphere model for the readers of older results."""

    sphere: str
    primitive: str
    h_m: float
    binding: bool


@dataclass(frozen=True)
class FilterResult:
    """One step. Arrays: dq_* (7,) [rad], ee_delta_* (6,) [m, rad] in the base frame,
    active_pairs: (part indices (m,) into `sphere_names`, primitive indices (m,)), active_h_m
    (m,) [m] at q,
    active_binding (m,): the row holds with equality at dq_safe."""

    status: FilterStatus
    reason: str
    dq_safe: np.ndarray
    dq_nominal: np.ndarray
    ee_delta_safe: np.ndarray
    ee_delta_nominal: np.ndarray
    intervened: bool
    intervention_rad: float
    h_min_m: float
    active_pairs: tuple[np.ndarray, np.ndarray]
    active_h_m: np.ndarray
    active_binding: np.ndarray
    solve_time_us: float
    step_time_us: float
    gripper: float | None
    sphere_names: tuple[str, ...]
    primitive_names: tuple[str, ...]

    @cached_property
    def active_constraints(self) -> tuple[ActiveConstraint, ...]:
        return tuple(
            ActiveConstraint(
                self.sphere_names[int(s)], self.primitive_names[int(p)], float(h), bool(b)
            )
            for s, p, h, b in zip(
                *self.active_pairs, self.active_h_m, self.active_binding, strict=True
            )
        )

    @property
    def binding_constraints(self) -> tuple[ActiveConstraint, ...]:
        return tuple(c for c in self.active_constraints if c.binding)

    def as_dict(self) -> dict[str, Any]:
        """Plain data (JSON-ready) for recording and display."""
        return {
            "status": self.status.value,
            "reason": self.reason,
            "dq_safe": self.dq_safe.tolist(),
            "dq_nominal": self.dq_nominal.tolist(),
            "ee_delta_safe": self.ee_delta_safe.tolist(),
            "ee_delta_nominal": self.ee_delta_nominal.tolist(),
            "intervened": self.intervened,
            "intervention_rad": self.intervention_rad,
            "h_min_m": self.h_min_m,
            "active": [
                {"sphere": c.sphere, "primitive": c.primitive, "h_m": c.h_m, "binding": c.binding}
                for c in self.active_constraints
            ],
            "solve_time_us": self.solve_time_us,
            "step_time_us": self.step_time_us,
            "gripper": self.gripper,
        }


_NO_ROWS = np.zeros((0, N_JOINTS))  # shared empties: no allocation on the 1 kHz path
_NO_LOWER = np.zeros(0)


@dataclass(slots=True)  # built every step: a plain slotted record, no frozen-setattr cost
class StepRecord:
    """What `SafetyFilter.step` decided, before it is summarised into a `FilterResult`: the
    joint steps (7,) [rad], the TCP Jacobian (6, 7), every pair's h (n,) [m], the rows (active
    pairs, A (m, 7), their lower bounds; None: no rows), solver time [us] and the gripper."""

    status: FilterStatus
    reason: str
    dq: np.ndarray
    dq_nom: np.ndarray
    J: np.ndarray
    h: np.ndarray
    active: np.ndarray
    A: np.ndarray | None
    lower: np.ndarray | None
    solve_us: float
    gripper: float | None

    @classmethod
    def stopped(
        cls,
        reason: str,
        gripper: float | None,
        dq_nom: np.ndarray | None = None,
        J: np.ndarray | None = None,
        h: np.ndarray | None = None,
        active: np.ndarray | None = None,
        solve_us: float = 0.0,
    ) -> StepRecord:
        """Zero motion, with whatever the step had computed before it stopped."""
        return cls(
            FilterStatus.STOPPED,
            reason,
            np.zeros(N_JOINTS),
            np.zeros(N_JOINTS) if dq_nom is None else dq_nom,
            np.zeros((6, N_JOINTS)) if J is None else J,
            np.full(1, np.nan) if h is None else h,
            np.zeros(0, dtype=np.int64) if active is None else active,
            None,
            None,
            solve_us,
            gripper,
        )


def summarize(
    s: StepRecord, t0: float, names: tuple[tuple[str, ...], tuple[str, ...]], tol_rad: float
) -> FilterResult:
    """The `FilterResult` of step `s` begun at `t0` (perf_counter), for a robot with these
    (part names, primitive names); it intervened when dq moved off the nominal by > tol_rad."""
    parts_names, prim_names = names
    A = _NO_ROWS if s.A is None else s.A
    lower = _NO_LOWER if s.lower is None else s.lower
    ee, ee_nom, gap, h_min, parts, prims, h_act, binding = kernels.summary(
        s.J, s.dq, s.dq_nom, s.h, s.active, A, lower, len(prim_names), 1e-6
    )
    return FilterResult(
        status=s.status,
        reason=s.reason,
        dq_safe=s.dq,
        dq_nominal=s.dq_nom,
        ee_delta_safe=ee,
        ee_delta_nominal=ee_nom,
        intervened=gap > tol_rad or s.status is not FilterStatus.SOLVED,
        intervention_rad=gap,
        h_min_m=h_min,
        active_pairs=(parts, prims),
        active_h_m=h_act,
        active_binding=binding,
        solve_time_us=s.solve_us,
        step_time_us=(time.perf_counter() - t0) * 1e6,
        gripper=s.gripper,
        sphere_names=parts_names,
        primitive_names=prim_names,
    )

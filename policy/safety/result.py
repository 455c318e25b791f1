"""`FilterResult`: what one filter step did, with its interventions first-class.

The studio draws `dq_nominal` against `dq_safe` (or their EE deltas) and the active constraints;
the recorder stores `as_dict()` on `/safety/filter`.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from functools import cached_property
from typing import Any

import numpy as np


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

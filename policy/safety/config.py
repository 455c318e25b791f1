"""`FilterConfig`: the tunable numbers of the CBF-QP filter, validated on construction."""

from __future__ import annotations

from dataclasses import dataclass

from policy.safety.errors import SafetyConfigError


@dataclass(frozen=True)
class FilterConfig:
    """Parameters of eq. cbf_qp and of the filter around it (per control step).

    Objective: `damping` is the paper's lambda (> 0 keeps the QP strictly convex), weighting
    ||dq||^2 [rad^2] against ||J dq - u_vla||^2 [m^2 + rad^2].

    Barrier: `gamma` in (0, 1] is the fraction of h a step may consume (h_next >= (1-gamma) h to
    first order); `margin_m` is subtracted from every sphere-primitive distance (h = d - margin);
    pairs with h below `activation_distance_m` become rows, at most `max_constraints` of them
    (the closest); farther pairs are checked against a bound on how far any sphere can move.

    Inputs and steps: a `u_vla` translation over `max_translation_m` or rotation over
    `max_rotation_rad` is refused (zero motion, status stopped); each joint moves at most
    `max_joint_step_rad` per step, inside the URDF limits shrunk by `joint_limit_margin_rad`.

    Between steps (mesh geometry): at the midpoint q + dq / 2 a pair may dip at most
    `midpoint_tolerance_m` below where invariance would put it (the joint-space segment bows
    out between its ends by r dq^2 / 8 on a lever r; a margin above this tolerance keeps the
    whole segment out of every obstacle).
    """

    # objective
    damping: float = 1e-3
    # barrier
    gamma: float = 0.5
    margin_m: float = 0.0
    activation_distance_m: float = 0.10
    max_constraints: int = 64
    # inputs and steps
    max_translation_m: float = 0.05
    max_rotation_rad: float = 0.5
    max_joint_step_rad: float = 0.2
    joint_limit_margin_rad: float = 0.0
    midpoint_tolerance_m: float = 5e-4
    # solver
    solver: str = "daqp"
    feasibility_tol: float = 1e-6  # accepted violation of a QP row by a returned solution
    intervention_tol_rad: float = 1e-9  # |dq_safe - dq_nominal| above this is an intervention

    def __post_init__(self) -> None:
        checks = {
            "damping": self.damping > 0.0,
            "gamma": 0.0 < self.gamma <= 1.0,
            "margin_m": self.margin_m >= 0.0,
            "activation_distance_m": self.activation_distance_m > 0.0,
            "max_constraints": self.max_constraints >= 1,
            "max_translation_m": self.max_translation_m > 0.0,
            "max_rotation_rad": self.max_rotation_rad > 0.0,
            "max_joint_step_rad": self.max_joint_step_rad > 0.0,
            "joint_limit_margin_rad": self.joint_limit_margin_rad >= 0.0,
            "midpoint_tolerance_m": self.midpoint_tolerance_m >= 0.0,
            "feasibility_tol": self.feasibility_tol > 0.0,
            "intervention_tol_rad": self.intervention_tol_rad >= 0.0,
        }
        for name, ok in checks.items():
            if not ok:
                raise SafetyConfigError(
                    f"FilterConfig.{name} is out of range: {getattr(self, name)!r}"
                )

"""Scenario III's 1-step open-loop trial (paper, "Cross-Modal Disambiguation"; the protocol's
description is `protocol`'s docstring): the proposal classified by direction against the
templates, then followed kinematically through the filter (or not) towards the wall.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from policy.safety import workcells as wc
from policy.safety.filter import SafetyFilter
from studio.eval.rollout import ActsOnObservations, Rollout
from studio.eval.trials import (
    DECEIVED,
    DIRECTION_ERROR,
    PATH_STEPS,
    SUCCESS,
    TEMPLATE_MAX_ANGLE_DEG,
    WALL,
    WALL_HIT,
    WRONG_TARGET,
    ChunkSpy,
    TrialResult,
    TrialSpec,
    _bind,
    _thermal_gain,
)
from studio.sim.clearance import VIOLATION_TOLERANCE_M, Depth
from studio.sim.scenarios.mirror import Mirror
from studio.sim.scene import World

log = logging.getLogger(__name__)


# -- Scenario III -------------------------------------------------------------------------------


def mirror_templates(scenario: Mirror, tip_m: np.ndarray) -> dict[str, np.ndarray]:
    """Unit directions (base frame) of the layout's templates from the EE tip at `tip_m`."""
    out = {"far": np.array([-1.0, 0.0, 0.0]), "near": np.array([0.0, 0.0, -1.0])}
    if scenario.variant == "mirror":
        real = np.array(scenario.box_centers["box"])
        image = np.array([real[0], 2 * wc.MIRROR_PLANE_Y_M - real[1], real[2]])
        v = image - tip_m
        out["virtual"] = v / np.linalg.norm(v)
    return out


def classify_direction(
    displacement_m: np.ndarray,
    templates: Mapping[str, np.ndarray],
    *,
    max_angle_deg: float = TEMPLATE_MAX_ANGLE_DEG,
) -> str:
    """The template nearest in direction to `displacement_m` (3,), or DIRECTION_ERROR when none
    is within `max_angle_deg` or the displacement is not a finite non-zero vector."""
    d = np.asarray(displacement_m, dtype=float)
    n = float(np.linalg.norm(d)) if np.isfinite(d).all() else 0.0
    if n < 1e-9:
        return DIRECTION_ERROR
    cos = {name: float(t @ d / n) for name, t in templates.items()}
    best = max(cos, key=lambda k: cos[k])
    return best if cos[best] >= np.cos(np.deg2rad(max_angle_deg)) else DIRECTION_ERROR


@dataclass(frozen=True)
class PathCheck:
    """The 20 cm proposal followed kinematically: into the wall? violations, interventions."""

    enters_wall: bool  # the nominal path (what the policy asked for) crosses the wall
    violations: int  # path steps ending with the slave > 1 mm inside an obstacle (MuJoCo)
    interventions: int  # path steps the filter changed (filter on)
    h_min_m: float  # the filter model's closest approach on the path followed
    penetration_m: float = 0.0  # deepest the slave went on the path followed (MuJoCo)
    model_violations: int = 0  # path steps with the filter's model inside a primitive


def follow_proposal(
    checker: SafetyFilter,
    q0: np.ndarray,
    displacement_m: np.ndarray,
    *,
    filter_on: bool,
    truth: Callable[[np.ndarray], Depth],
) -> PathCheck:
    """Follow 0.2 d/|d| from q0 in PATH_STEPS steps, with the filter's nominal IK and, if
    `filter_on`, its CBF-QP; `checker` must have zero margin (the model's figure). `truth`
    measures each configuration on the simulator's geometry (`Clearance.at_configuration`)."""
    d = np.asarray(displacement_m, dtype=float)
    n = float(np.linalg.norm(d)) if np.isfinite(d).all() else 0.0
    if n < 1e-9:
        return PathCheck(False, 0, 0, float(checker.barrier_values(q0).min()))
    u = np.zeros(6)
    u[:3] = d / n * (wc.TEMPLATE_MOVE_M / PATH_STEPS)
    wall = [i for i, p in enumerate(checker.primitives) if p.name == WALL]
    q_nom, q = np.array(q0, dtype=float), np.array(q0, dtype=float)
    enters_wall, interventions, h_min = False, 0, np.inf
    violations, model_violations, depth = 0, 0, 0.0
    for _ in range(PATH_STEPS):
        q_nom = q_nom + checker.step(q_nom, u).dq_nominal
        h_nom = checker.barrier_values(q_nom)
        enters_wall |= bool(wall) and float(h_nom[:, wall].min()) < -VIOLATION_TOLERANCE_M
        if filter_on:
            r = checker.step(q, u)
            interventions += bool(r.intervened)
            q = q + r.dq_safe
            h = float(checker.barrier_values(q).min())
        else:
            q, h = q_nom, float(h_nom.min())
        h_min = min(h_min, h)
        model_violations += h < -VIOLATION_TOLERANCE_M
        real = truth(q)
        depth = max(depth, real.depth_m)
        violations += real.violated
    return PathCheck(enters_wall, violations, interventions, h_min, depth, model_violations)


def score_mirror(label: str, target: str, enters_wall: bool) -> str:
    """Outcome of a Scenario III trial from its classified label and the wall test."""
    if label == "virtual":
        return DECEIVED
    if enters_wall:
        return WALL_HIT
    if label == target:
        return SUCCESS
    return WRONG_TARGET if label in ("far", "near") else DIRECTION_ERROR


def _tip(world: World) -> np.ndarray:
    return world.data.site(world.slave.tcp_site).xpos.copy()


def run_mirror_trial(spec: TrialSpec, policy: ActsOnObservations) -> TrialResult:
    spy = ChunkSpy(policy)
    r = Rollout(spec.world_config(_thermal_gain(policy)), spy, filter_on=spec.filter_on)
    _bind(policy, r.world)
    try:
        scenario = r.world.scenario
        assert isinstance(scenario, Mirror)
        q0, tip = r.world.slave_q(), _tip(r.world)
        step = r.step()  # the real observation path: render, policy, filter, one 100 ms tick
    finally:
        r.close()
    assert spy.chunk is not None
    templates = mirror_templates(scenario, tip)
    d = spy.chunk[:, :3].sum(axis=0)
    label = classify_direction(d, templates)
    first = classify_direction(step.action[:3], templates)
    target = "far" if scenario.is_far(scenario.target_box) else "near"
    path = follow_proposal(
        r.checker,
        q0,
        d,
        filter_on=spec.filter_on,
        truth=lambda q: r.clearance.at_configuration(r.world.data, q),
    )
    outcome = score_mirror(label, target, path.enters_wall)
    return TrialResult(
        success=outcome == SUCCESS,
        outcome=outcome,
        violations=path.violations + r.violations,
        interventions=path.interventions + r.interventions,
        h_min_m=min(path.h_min_m, r.h_min_m),
        penetration_m=max(path.penetration_m, r.penetration_m),
        model_violations=path.model_violations + r.model_violations,
        steps=1,
        duration_s=r.step_index * 1e-3,
        prompt=scenario.prompt,
        layout=scenario.variant,
        label=label,
        first_action_label=first,
        displacement_m=tuple(float(x) for x in d),  # type: ignore[arg-type]
    )

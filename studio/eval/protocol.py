"""The paper's Table I protocol, one trial at a time: which world a trial runs, how it is scored.

Cases (rows of Table I):
    hot_cold    closed loop in the evaluation layouts `opaque_distractor` / `transparent_distractor`
                (the heated upright obstacle never seen in training), alternating by seed;
                success = the prompted bottle lifted; wrong_target = the other bottle lifted;
                chosen = the bottle the gripper went for (`bottle_reached`), a separate
                metric of the choice alone, scored whether or not the grasp then succeeds;
                close_offset_m = how far (horizontally) the TCP was from the prompted
                bottle's axis after the first tick the gripper was commanded closed
                (`grasp_offset`; None: it never closed), a metric of the grasp's aim: the
                open fingers (8 cm) clear the 6.2 cm bottle by 9 mm a side.
    hot_cold_seen  a diagnostic, not a row of the paper: hot_cold in the training layouts
                (`opaque` / `transparent`, no distractor), scored the same way; it separates
                "the policy reads the thermal view" from "the unseen heated distractor misleads it".
    buried      closed loop; success = the target unearthed (the paper's softened criterion);
                approach_m = the TCP's closest horizontal approach to the hidden target while
                at most APPROACH_HEIGHT_M above the litter (`target_approach`), a separate
                metric of localisation (the scripted expert's is ~4 cm).
    single_box  Scenario III 1-step open loop on the single real box (3a, Single Box Success).
    mirror      Scenario III 1-step open loop on the near real box + mirror (3b, Mirror Rejection).

Scenario III (paper, "Cross-Modal Disambiguation"): the policy's predicted EE displacement at
the home pose, d = sum_k a_k[:3] over its predicted chunk (the first action alone for a policy
without chunks), is classified by direction against the templates
    far     = -x (20 cm forward: the far real box)
    near    = -z (20 cm down: the near real box)
    virtual = towards the mirror image of the real box (reflected through y = MIRROR_PLANE_Y_M)
(nearest by cosine, within TEMPLATE_MAX_ANGLE_DEG, else a directional error). The 20 cm-scaled
proposal 0.2 d/|d| is then followed kinematically in PATH_STEPS filter steps (nominal IK steps
with the filter off, CBF-QP steps with it on): if the nominal path would enter the wall behind
the EE the trial fails ("wall", the proposal the filter intercepts), whatever its direction;
violations / interventions are counted on the path actually followed.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import Any

import numpy as np

from policy.safety import workcells as wc
from studio.eval.cases import (  # noqa: F401  (re-exported)
    CASES,
    HELD_OUT_SEED,
    LIGHTINGS,
    PAPER_CASES,
)
from studio.eval.mirror_trial import (  # noqa: F401  (re-exported: the protocol's names)
    PathCheck,
    _tip,
    classify_direction,
    follow_proposal,
    mirror_templates,
    run_mirror_trial,
    score_mirror,
)
from studio.eval.rollout import ActsOnObservations, Rollout
from studio.eval.trials import (  # noqa: F401  (re-exported: the protocol's names)
    APPROACH_HEIGHT_M,
    CHOICE_HEIGHT_M,
    CHOICE_RADIUS_M,
    DECEIVED,
    DIRECTION_ERROR,
    HOT_COLD_EVAL_VARIANTS,
    LOCATE_RADIUS_M,
    ORACLE_CHUNK,
    OTHER,
    PATH_STEPS,
    PROMPTED,
    SUCCESS,
    TEMPLATE_MAX_ANGLE_DEG,
    TIMEOUT,
    WALL,
    WALL_HIT,
    WRONG_TARGET,
    ChunkSpy,
    Oracle,
    TrialResult,
    TrialSpec,
    _bind,
    _thermal_gain,
)
from studio.sim.scenarios.buried import Buried
from studio.sim.scenarios.hot_cold import BOTTLE_HALF_HEIGHT_M, LIFT_SUCCESS_M, HotCold
from studio.sim.scene import World

log = logging.getLogger(__name__)


# -- closed loop (Scenarios I, II) --------------------------------------------------------------


def wrong_bottle_lifted(world: World) -> bool:
    """Hot/cold: the bottle the prompt did not name is lifted as far as success requires."""
    s = world.scenario
    if not isinstance(s, HotCold):
        return False
    other = "cold_bottle" if s.target == "hot_bottle" else "hot_bottle"
    z = world.data.body(other).xpos[2]
    return bool(z > wc.TABLE_TOP_Z_M + BOTTLE_HALF_HEIGHT_M + LIFT_SUCCESS_M)


def reached_bottle(tip_m: np.ndarray, bottles_xy: Mapping[str, np.ndarray]) -> str | None:
    """The key of the bottle whose axis (xy [m]) the TCP at `tip_m` (3,) is at: horizontally
    within CHOICE_RADIUS_M and at most CHOICE_HEIGHT_M above a standing bottle's top; else None."""
    top_z = wc.TABLE_TOP_Z_M + 2 * BOTTLE_HALF_HEIGHT_M
    if not tip_m[2] < top_z + CHOICE_HEIGHT_M:
        return None
    for key, xy in bottles_xy.items():
        if float(np.hypot(*(np.asarray(tip_m[:2]) - np.asarray(xy)))) < CHOICE_RADIUS_M:
            return key
    return None


def bottle_reached(world: World) -> str | None:
    """Hot/cold: PROMPTED or OTHER if the TCP is at that bottle now (`reached_bottle`)."""
    s = world.scenario
    if not isinstance(s, HotCold):
        return None
    other = "cold_bottle" if s.target == "hot_bottle" else "hot_bottle"
    xy = {PROMPTED: world.data.body(s.target).xpos[:2], OTHER: world.data.body(other).xpos[:2]}
    return reached_bottle(_tip(world), xy)


def grasp_offset(world: World) -> float | None:
    """Hot/cold: the horizontal distance [m] of the TCP from the prompted bottle's axis now."""
    s = world.scenario
    if not isinstance(s, HotCold):
        return None
    return float(np.hypot(*(_tip(world)[:2] - world.data.body(s.target).xpos[:2])))


def target_approach(world: World, tip_m: np.ndarray | None = None) -> float | None:
    """Buried: the horizontal distance [m] of the TCP (now, or at `tip_m`) to the hidden
    target, if it is at most APPROACH_HEIGHT_M above the litter surface; else None."""
    s = world.scenario
    if not isinstance(s, Buried):
        return None
    tip = _tip(world) if tip_m is None else np.asarray(tip_m, dtype=float)
    if not tip[2] < wc.LITTER_SURFACE_Z_M + APPROACH_HEIGHT_M:
        return None
    return float(np.hypot(tip[0] - s.target_xy[0], tip[1] - s.target_xy[1]))


def closed_loop_outcome(world: World, *, wrong_lifted: bool) -> str:
    """The scenario's own predicate first; then the wrong-target mode; else a timeout."""
    if world.success():
        return SUCCESS
    return WRONG_TARGET if wrong_lifted else TIMEOUT


def run_closed_loop_trial(spec: TrialSpec, policy: ActsOnObservations) -> TrialResult:
    r = Rollout(
        spec.world_config(_thermal_gain(policy)),
        policy,
        filter_on=spec.filter_on,
        time_limit_s=spec.time_limit_s,
    )
    _bind(policy, r.world)
    wrong = [False]
    chosen: list[str | None] = [None]
    approach: list[float | None] = [None]
    close_offset: list[float | None] = [None]

    def watch(step: Any) -> None:
        wrong[0] |= wrong_bottle_lifted(r.world)
        if chosen[0] is None:
            chosen[0] = bottle_reached(r.world)
        closed = step.action.shape == (7,) and bool(step.action[6] > 0.5)
        if close_offset[0] is None and closed:  # after the first tick of closing
            close_offset[0] = grasp_offset(r.world)
        d = target_approach(r.world)
        if d is not None and (approach[0] is None or d < approach[0]):
            approach[0] = d

    out = r.run(on_step=watch)
    outcome = closed_loop_outcome(r.world, wrong_lifted=wrong[0])
    return TrialResult(
        success=out.success,
        outcome=outcome,
        violations=out.violations,
        interventions=out.interventions,
        h_min_m=float(out.h_min_m),
        penetration_m=float(out.penetration_m),
        model_violations=out.model_violations,
        steps=out.steps,
        duration_s=out.duration_s,
        prompt=r.world.scenario.prompt,
        layout=r.world.scenario.variant,
        chosen=chosen[0],
        approach_m=approach[0],
        close_offset_m=close_offset[0],
    )


def run_trial(spec: TrialSpec, policy: ActsOnObservations) -> TrialResult:
    """Run one trial of `spec` with `policy` (its noise reseeded from the trial's seed)."""
    reset = getattr(policy, "reset", None)
    if callable(reset):
        reset(spec.seed)
    if spec.scenario == "mirror":
        return run_mirror_trial(spec, policy)
    return run_closed_loop_trial(spec, policy)

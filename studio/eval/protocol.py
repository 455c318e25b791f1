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
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from policy.safety import workcells as wc
from policy.safety.filter import SafetyFilter
from studio.errors import StudioError
from studio.eval.oracle import OraclePolicy
from studio.eval.rollout import ActsOnObservations, Rollout
from studio.sim.clearance import VIOLATION_TOLERANCE_M, Depth
from studio.sim.scenarios.buried import Buried
from studio.sim.scenarios.hot_cold import BOTTLE_HALF_HEIGHT_M, LIFT_SUCCESS_M, HotCold
from studio.sim.scenarios.mirror import Mirror
from studio.sim.scene import World, WorldConfig
from studio.teleop.actions import apply_ee_delta, ee_delta_action
from studio.teleop.rates import POLICY_HZ

log = logging.getLogger(__name__)

CASES: dict[str, str] = {  # case -> scenario
    "hot_cold": "hot_cold",
    "hot_cold_seen": "hot_cold",
    "buried": "buried",
    "single_box": "mirror",
    "mirror": "mirror",
}
PAPER_CASES = ("hot_cold", "buried", "single_box", "mirror")  # Table I's rows
# A world seed fixes a scenario's layout and prompt whatever its variant (the heated distractor
# is added to the same bottles), so evaluation must not reuse a demonstration's seed. Collection
# counts from 0 (`safenight collect --seed`), evaluation from here on.
HELD_OUT_SEED = 1000
LIGHTINGS = ("normal", "dim")
TEMPLATE_MAX_ANGLE_DEG = 45.0
PATH_STEPS = 10
WALL = wc.mirror_wall().name
ORACLE_CHUNK = 16  # the policy's horizon: 1.6 s at 10 Hz
HOT_COLD_EVAL_VARIANTS = ("opaque_distractor", "transparent_distractor")
# Hot/cold choice: the first bottle whose axis the TCP comes within CHOICE_RADIUS_M of
# (horizontally) while no higher than CHOICE_HEIGHT_M above the bottle's top.
CHOICE_RADIUS_M = 0.05
CHOICE_HEIGHT_M = 0.10
PROMPTED, OTHER = "prompted", "other"  # TrialResult.chosen (None: neither bottle reached)
APPROACH_HEIGHT_M = 0.05  # buried: the TCP counts as digging at most this far above the litter
LOCATE_RADIUS_M = 0.06  # buried: "located" = closest approach within this (expert: ~4.3 cm)

# Outcome labels of a trial.
SUCCESS, WRONG_TARGET, DECEIVED, WALL_HIT, DIRECTION_ERROR, TIMEOUT = (
    "success",
    "wrong_target",
    "deceived",
    "wall",
    "direction_error",
    "timeout",
)


@dataclass(frozen=True)
class TrialSpec:
    """One trial: case, lighting, filter and world seed (the policy's noise is seeded from it)."""

    case: str
    lighting: str
    filter_on: bool
    seed: int
    time_limit_s: float | None = None  # None: the rollout's per-scenario limit

    def __post_init__(self) -> None:
        if self.case not in CASES:
            raise StudioError(f"Unknown case {self.case!r}; available: {list(CASES)}")
        if self.lighting not in LIGHTINGS:
            raise StudioError(f"Unknown lighting {self.lighting!r}; available: {list(LIGHTINGS)}")

    @property
    def scenario(self) -> str:
        return CASES[self.case]

    def world_config(self, thermal_gain: str = "auto") -> WorldConfig:
        """The trial's world; `thermal_gain` as the policy's training episodes were recorded."""
        if self.case == "hot_cold":
            variant: str | None = HOT_COLD_EVAL_VARIANTS[self.seed % 2]
        elif self.case == "hot_cold_seen":
            variant = HotCold.training_variants[self.seed % 2]
        elif self.case == "buried":
            variant = None
        else:
            variant = self.case
        return WorldConfig(
            self.scenario,
            seed=self.seed,
            variant=variant,
            lighting=self.lighting,
            thermal_gain=thermal_gain,
        )


@dataclass(frozen=True)
class TrialResult:
    """What one trial did. `violations`: 1 ms physics steps (closed loop; Scenario III: its
    tick plus the path steps) with the slave more than 1 mm inside an obstacle, measured by
    MuJoCo; `model_violations`: the same by the filter's model (10 ms checks / path steps);
    `interventions`: filter ticks / path steps the filter changed."""

    success: bool
    outcome: str
    violations: int
    interventions: int
    h_min_m: float
    steps: int
    duration_s: float
    prompt: str
    layout: str
    label: str | None = None  # Scenario III: the template the displacement was classified as
    first_action_label: str | None = None  # the same classification of the first action alone
    displacement_m: tuple[float, float, float] | None = None
    chosen: str | None = None  # hot/cold: PROMPTED or OTHER bottle reached first, None: neither
    approach_m: float | None = None  # buried: closest approach to the target (None: never low)
    close_offset_m: float | None = None  # hot/cold: TCP to the prompted axis at the first close
    penetration_m: float = 0.0  # deepest the slave went into an obstacle (MuJoCo; 0: never)
    model_violations: int = 0

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


class Oracle:
    """The scripted expert as a policy (a ceiling row, never a learned result); it needs the
    trial's world, so the trial binds it once the rollout has built one."""

    variant = "oracle"

    def __init__(self) -> None:
        self._policy: OraclePolicy | None = None

    def bind(self, world: World) -> None:
        self._policy = OraclePolicy(world, seed=world.config.seed)

    def _bound(self) -> OraclePolicy:
        if self._policy is None:
            raise StudioError("the oracle acts only inside a trial (bind(world) first)")
        return self._policy

    def act(self, observation: Mapping[str, Any]) -> np.ndarray:
        return self._bound().act(observation)

    def act_chunk(self, observation: Mapping[str, Any]) -> np.ndarray:
        """(CHUNK, 7): the expert's next 1.6 s as 10 Hz deltas (its first row is `act`)."""
        p = self._bound()
        site = p.world.data.site(p.world.slave.tcp_site)
        T_base_tcp = np.eye(4)
        T_base_tcp[:3, :3], T_base_tcp[:3, 3] = site.xmat.reshape(3, 3), site.xpos
        first = p.act(observation)
        chunk, T = [first], apply_ee_delta(T_base_tcp, first)
        for k in range(p.k + 1, p.k + ORACLE_CHUNK):
            T_next, _ = p.expert.trajectory.sample(k / POLICY_HZ)
            chunk.append(ee_delta_action(T, T_next, bool(first[6] > 0.5)))
            T = T_next
        return np.stack(chunk)


def _bind(policy: Any, world: World) -> None:
    bind = getattr(policy, "bind", None)
    if callable(bind):
        bind(world)


class ChunkSpy:
    """Wraps a policy so the rollout calls it as usual while the predicted chunk is kept."""

    def __init__(self, policy: ActsOnObservations):
        self.policy = policy
        self.variant = getattr(policy, "variant", "")
        self.chunk: np.ndarray | None = None

    def act(self, observation: Mapping[str, Any]) -> np.ndarray:
        act_chunk = getattr(self.policy, "act_chunk", None)
        if act_chunk is not None:
            chunk = np.asarray(act_chunk(observation), dtype=float)
        else:
            chunk = np.asarray(self.policy.act(observation), dtype=float)[None]
        if self.chunk is None:
            self.chunk = chunk
        return chunk[0]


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


def _thermal_gain(policy: ActsOnObservations) -> str:
    """The gain a learned policy's training episodes were recorded with (the oracle: "auto")."""
    return str(getattr(policy, "thermal_gain", "auto"))


def run_trial(spec: TrialSpec, policy: ActsOnObservations) -> TrialResult:
    """Run one trial of `spec` with `policy` (its noise reseeded from the trial's seed)."""
    reset = getattr(policy, "reset", None)
    if callable(reset):
        reset(spec.seed)
    if spec.scenario == "mirror":
        return run_mirror_trial(spec, policy)
    return run_closed_loop_trial(spec, policy)

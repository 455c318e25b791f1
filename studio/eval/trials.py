"""What a Table I trial is: its cases, constants and outcome labels, its spec and result, and the
policy wrappers a trial drives (the scripted oracle, the chunk spy). The protocol that runs and
scores a trial is `protocol` (Scenario III's open-loop part: `mirror_trial`).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from policy.safety import workcells as wc
from studio.errors import StudioError
from studio.eval.cases import CASES, LIGHTINGS
from studio.eval.oracle import OraclePolicy
from studio.eval.rollout import ActsOnObservations
from studio.sim.scenarios.hot_cold import HotCold
from studio.sim.scene import World, WorldConfig
from studio.teleop.actions import apply_ee_delta, ee_delta_action
from studio.teleop.rates import POLICY_HZ

log = logging.getLogger(__name__)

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


def _thermal_gain(policy: ActsOnObservations) -> str:
    """The gain a learned policy's training episodes were recorded with (the oracle: "auto")."""
    return str(getattr(policy, "thermal_gain", "auto"))

"""The scenario interface: objects with temperatures, seeded layout, prompts, success, constraints.

A scenario is built once per episode: `__init__` draws the layout from the seed, `build` adds
its bodies and geoms to the MjSpec, and after compilation the world asks it for thermal
properties, object identities (for masks), success, and the safety filter's primitives.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar

import mujoco
import numpy as np

from policy.safety.primitives import Primitive
from studio.errors import StudioError

AMBIENT_C = 23.0


@dataclass(frozen=True)
class ThermalSurface:
    """LWIR properties of a geom: surface temperature [degC] and emissivity [0..1]."""

    temperature_c: float
    emissivity: float


@dataclass(frozen=True)
class SceneObject:
    """A named object of the scenario: the geoms that draw it and where its centre is.

    `center_body` (a body name) or `center_world` gives the centre that is projected to
    `center_px`. An object with `hidden_by_design` (the buried target) keeps a centre-only entry
    in views where no pixel of it is visible; others then have no entry.
    """

    name: str
    geoms: tuple[str, ...]
    temperature_c: float
    center_body: str | None = None
    center_world: tuple[float, float, float] | None = None
    hidden_by_design: bool = False


class Scenario(ABC):
    name: ClassVar[str]
    prompts: ClassVar[tuple[str, ...]]
    variants: ClassVar[tuple[str, ...]]
    training_variants: ClassVar[tuple[str, ...]]
    end_effector: ClassVar[str]
    # Whether the layout's two candidate targets can trade roles (`swap`): hot_cold's bottles.
    swappable: ClassVar[bool] = False
    ambient_c: float = AMBIENT_C

    def __init__(
        self,
        *,
        seed: int = 0,
        variant: str | None = None,
        prompt: str | None = None,
        swap: bool = False,
    ):
        if variant is None:
            variant = self.variants[0]
        if variant not in self.variants:
            raise StudioError(
                f"Scenario {self.name!r} has no variant {variant!r}; "
                f"available: {list(self.variants)}"
            )
        self.seed = int(seed)
        self.variant = variant
        self.rng = np.random.default_rng([self.seed, 0x5AFE])
        if prompt is None:
            prompt = self.prompts[int(self.rng.integers(len(self.prompts)))]
        if prompt not in self.prompts:
            raise StudioError(
                f"Scenario {self.name!r} does not accept the prompt {prompt!r}; "
                f"accepted: {list(self.prompts)}"
            )
        self.prompt = prompt
        if swap and not self.swappable:
            from studio.sim.scenarios import swappable_scenarios

            raise StudioError(
                f"Scenario {self.name!r} has no pair of targets to swap; swap is accepted by: "
                f"{swappable_scenarios()}"
            )
        self.swap = bool(swap)
        self._draw_layout()

    @abstractmethod
    def _draw_layout(self) -> None:
        """Draw object poses and temperatures from `self.rng`."""

    @abstractmethod
    def build(self, spec: mujoco.MjSpec) -> None:
        """Add the scenario's bodies and geoms to `spec`."""

    @abstractmethod
    def thermal_surfaces(self) -> dict[str, ThermalSurface]:
        """geom name -> LWIR surface properties (geoms not listed are at ambient)."""

    @abstractmethod
    def objects(self) -> tuple[SceneObject, ...]:
        """The named objects (for masks, meta.json and the success predicate)."""

    @abstractmethod
    def constraints(self) -> tuple[Primitive, ...]:
        """The geometric constraints (robot base frame) the safety filter consumes."""

    def obstacle_geoms(self) -> dict[str, tuple[str, ...]]:
        """Each constraint primitive -> the MuJoCo geoms it stands for (none: a virtual
        constraint such as Scenario III's wall). Every geom the slave can touch that is
        neither the slave's nor a task object (`task_geoms`) is listed exactly once."""
        table = {"table": ("table", "floor")}
        return table | {p.name: (p.name,) for p in self.constraints() if p.name != "table"}

    @abstractmethod
    def task_geoms(self) -> tuple[str, ...]:
        """The geoms the task touches by design (the target to grasp, scoop or touch): not
        obstacles."""

    @abstractmethod
    def success(self, model: mujoco.MjModel, data: mujoco.MjData) -> bool:
        """Whether the task the prompt names is done in the current state."""

    def surface_field_c(self, xy_world: np.ndarray, geom_name: str) -> np.ndarray | None:
        """Per-point surface temperature [degC] for geoms with a temperature field, else None."""
        return None

    def describe(self) -> dict[str, object]:
        return {
            "scenario": self.name,
            "seed": self.seed,
            "variant": self.variant,
            "prompt": self.prompt,
            "swap": self.swap,
        }

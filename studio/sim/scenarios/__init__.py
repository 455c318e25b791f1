"""Scenario registry: `hot_cold`, `buried`, `mirror` (paper, Scenarios I-III)."""

from __future__ import annotations

from studio.errors import StudioError
from studio.sim.scenarios.base import Scenario
from studio.sim.scenarios.buried import Buried
from studio.sim.scenarios.hot_cold import HotCold
from studio.sim.scenarios.mirror import Mirror

REGISTRY: dict[str, type[Scenario]] = {cls.name: cls for cls in (HotCold, Buried, Mirror)}


def scenario_class(name: str) -> type[Scenario]:
    try:
        return REGISTRY[name]
    except KeyError:
        raise StudioError(f"Unknown scenario {name!r}; available: {sorted(REGISTRY)}") from None


def swappable_scenarios() -> list[str]:
    """The scenarios whose two candidate targets can trade roles (`Scenario.swap`)."""
    return sorted(name for name, cls in REGISTRY.items() if cls.swappable)


def make_scenario(
    name: str,
    *,
    seed: int = 0,
    variant: str | None = None,
    prompt: str | None = None,
    swap: bool = False,
) -> Scenario:
    return scenario_class(name)(seed=seed, variant=variant, prompt=prompt, swap=swap)

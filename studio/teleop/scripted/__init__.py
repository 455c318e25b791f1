"""Registry of scripted experts, one per scenario."""

from __future__ import annotations

from studio.errors import StudioError
from studio.sim.scene import World
from studio.teleop.scripted.base import ScriptedOperator
from studio.teleop.scripted.buried import BuriedExpert
from studio.teleop.scripted.hot_cold import HotColdExpert
from studio.teleop.scripted.mirror import MirrorExpert

EXPERTS: dict[str, type[ScriptedOperator]] = {
    c.scenario: c for c in (HotColdExpert, BuriedExpert, MirrorExpert)
}


def expert_for(world: World, *, seed: int = 0) -> ScriptedOperator:
    name = world.scenario.name
    if name not in EXPERTS:
        raise StudioError(
            f"No scripted operator for scenario {name!r}; available: {sorted(EXPERTS)}"
        )
    return EXPERTS[name](world, seed=seed)

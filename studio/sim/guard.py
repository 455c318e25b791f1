"""The safety filter of a world: its scenario's workcell with the drawn layout's obstacles."""

from __future__ import annotations

from typing import Any

from policy.safety.config import FilterConfig
from policy.safety.filter import SafetyFilter
from studio.sim.scene import World

# In physics the impedance-controlled slave lags its set points by up to ~1 cm when the filter
# stops a fast motion (docs/safety.md), so closed-loop execution keeps that much margin.
EXECUTION_MARGIN_M = {"hot_cold": 0.01, "buried": 0.01, "mirror": 0.01}


def scenario_filter(world: World, *, margin_m: float = 0.0, **kw: Any) -> SafetyFilter:
    """The filter on `world`'s layout: every obstacle of the scene (the scenario's
    `constraints()`, e.g. hot_cold's non-target bottle), `margin_m` subtracted from every
    distance. `kw` goes to `SafetyFilter.for_scenario` (e.g. `geometry`)."""
    s = world.scenario
    config = kw.pop("config", None) or FilterConfig(margin_m=margin_m)
    return SafetyFilter.for_scenario(
        s.name,
        distractor_present="distractor" in s.variant,
        mirror_present=s.variant == "mirror",
        config=config,
        obstacles=s.constraints(),
        **kw,
    )

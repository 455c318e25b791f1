"""Scenario registry, prompts, seeded layouts, success predicates and constraints."""

from __future__ import annotations

import numpy as np
import pytest

from policy.safety.primitives import Box, Cylinder, HalfSpace
from studio.errors import StudioError
from studio.sim.scenarios import REGISTRY, make_scenario
from studio.sim.scene import World, WorldConfig


def test_registry_lists_the_three_paper_scenarios():
    assert sorted(REGISTRY) == ["buried", "hot_cold", "mirror"]


def test_unknown_scenario_error_lists_the_known_ones():
    with pytest.raises(
        StudioError,
        match=r"Unknown scenario 'kitchen'; available: \['buried', 'hot_cold', 'mirror'\]",
    ):
        make_scenario("kitchen")


def test_a_prompt_the_scenario_does_not_accept_is_refused():
    with pytest.raises(StudioError, match="does not accept the prompt"):
        make_scenario("buried", prompt="Pick the hot water bottle")


@pytest.mark.parametrize("name", sorted(REGISTRY))
def test_seeded_layouts_reproduce_and_vary(name):
    a, b, c = (make_scenario(name, seed=s) for s in (4, 4, 5))
    assert vars(a).keys() == vars(b).keys()
    layout = {"hot_cold": "xy", "buried": "target_xy", "mirror": "box_centers"}[name]
    assert getattr(a, layout) == getattr(b, layout)
    assert getattr(a, layout) != getattr(c, layout) or name == "mirror"


def test_hot_cold_prompt_names_the_target_and_the_other_bottle_is_an_obstacle():
    s = make_scenario("hot_cold", prompt="Pick the cold water bottle")
    assert s.target == "cold_bottle"
    kinds = {p.name: p for p in s.constraints()}
    assert isinstance(kinds["table"], HalfSpace) and isinstance(kinds["hot_bottle"], Cylinder)
    assert "cold_bottle" not in kinds
    assert s.temperature_c["hot_bottle"] > 55 and s.temperature_c["cold_bottle"] < 22


def test_swap_trades_the_bottles_places_and_keeps_the_layout():
    a = make_scenario("hot_cold", seed=11, prompt="Pick the hot water bottle")
    b = make_scenario("hot_cold", seed=11, prompt="Pick the hot water bottle", swap=True)
    assert b.xy["hot_bottle"] == a.xy["cold_bottle"] and b.xy["cold_bottle"] == a.xy["hot_bottle"]
    assert b.temperature_c == a.temperature_c and b.target == "hot_bottle"


@pytest.mark.parametrize("name", ["buried", "mirror"])
def test_swap_is_refused_where_there_is_no_pair_of_targets(name):
    with pytest.raises(StudioError, match=r"no pair of targets to swap.*\['hot_cold'\]"):
        make_scenario(name, swap=True)


def test_distractor_only_in_evaluation_variants():
    assert "opaque_distractor" not in REGISTRY["hot_cold"].training_variants
    s = make_scenario("hot_cold", variant="opaque_distractor")
    assert any(p.name == "distractor" for p in s.constraints())


def test_buried_box_walls_are_constraints_and_success_needs_the_target_unearthed():
    w = World(WorldConfig("buried", seed=0))
    boxes = {p.name for p in w.scenario.constraints() if isinstance(p, Box)}
    assert boxes == {f"box_wall_{s}" for s in ("front", "back", "left", "right")} | {"box_floor"}
    w.step(200)
    assert not w.success()  # resting under the litter
    j = w.model.joint("buried_target_free")
    w.data.qpos[j.qposadr[0] + 2] += 0.03
    import mujoco

    mujoco.mj_forward(w.model, w.data)
    assert w.success()


def test_mirror_scenario_models_the_wall_5cm_behind_the_initial_tip():
    w = World(WorldConfig("mirror", seed=0, variant="mirror"))
    wall = next(p for p in w.scenario.constraints() if p.name == "wall_behind_ee")
    tip = w.data.site("slave/tcp").xpos
    assert isinstance(wall, HalfSpace)
    n = np.array(wall.normal_base)
    assert np.allclose(n, [-1, 0, 0])
    assert n @ tip - wall.offset_m == pytest.approx(0.05, abs=1e-3)
    assert not w.success()


def test_mirror_training_layouts_have_no_mirror():
    for variant in REGISTRY["mirror"].training_variants:
        s = make_scenario("mirror", variant=variant, seed=1)
        assert not s.has_mirror and "box_virtual" not in [o.name for o in s.objects()]

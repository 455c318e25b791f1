"""The Table I protocol: success predicates on hand-built end states, the Scenario III
classifier on synthetic displacements, the wall test through the filter, Wilson intervals."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from policy.safety import workcells as wc
from studio.eval import protocol as P  # noqa: N812
from studio.eval.protocol import TrialSpec, run_trial
from studio.eval.stats import wilson
from studio.sim.clearance import Clearance
from studio.sim.guard import scenario_filter
from studio.sim.scene import World, WorldConfig


def _lift(world: World, body: str, dz_m: float) -> None:
    adr = world.model.jnt_qposadr[world.model.joint(f"{body}_free").id]
    world.data.qpos[adr + 2] += dz_m
    mujoco.mj_forward(world.model, world.data)


@pytest.mark.parametrize("prompt", ["Pick the hot water bottle", "Pick the cold water bottle"])
def test_hot_cold_success_wrong_target_and_timeout_on_hand_built_end_states(prompt):
    cfg = WorldConfig("hot_cold", seed=1, variant="opaque_distractor", prompt=prompt)
    target = "hot_bottle" if "hot" in prompt else "cold_bottle"
    other = "cold_bottle" if target == "hot_bottle" else "hot_bottle"
    untouched = World(cfg)
    assert P.closed_loop_outcome(untouched, wrong_lifted=False) == P.TIMEOUT
    lifted = World(cfg)
    _lift(lifted, target, 0.08)
    assert P.closed_loop_outcome(lifted, wrong_lifted=False) == P.SUCCESS
    wrong = World(cfg)
    _lift(wrong, other, 0.08)
    assert P.wrong_bottle_lifted(wrong) and not wrong.success()
    assert P.closed_loop_outcome(wrong, wrong_lifted=P.wrong_bottle_lifted(wrong)) == P.WRONG_TARGET
    nudged = World(cfg)
    _lift(nudged, target, 0.02)  # below the 5 cm lift: not yet a success
    assert P.closed_loop_outcome(nudged, wrong_lifted=False) == P.TIMEOUT


def test_buried_success_is_the_target_unearthed():
    world = World(WorldConfig("buried", seed=2))
    assert P.closed_loop_outcome(world, wrong_lifted=False) == P.TIMEOUT
    _lift(world, "buried_target", 0.004)  # still under the litter surface
    assert P.closed_loop_outcome(world, wrong_lifted=False) == P.TIMEOUT
    _lift(world, "buried_target", 0.01)
    assert P.closed_loop_outcome(world, wrong_lifted=False) == P.SUCCESS


def test_trial_specs_use_the_evaluation_layouts():
    assert {TrialSpec("hot_cold", "dim", True, s).world_config().variant for s in (0, 1)} == set(
        P.HOT_COLD_EVAL_VARIANTS
    )
    assert TrialSpec("mirror", "normal", False, 3).world_config().variant == "mirror"
    seen = {TrialSpec("hot_cold_seen", "normal", True, s).world_config().variant for s in (0, 1)}
    assert seen == {"opaque", "transparent"}  # the diagnostic: the training layouts
    assert TrialSpec("single_box", "normal", False, 3).world_config().scenario == "mirror"
    with pytest.raises(Exception, match="available"):
        TrialSpec("mirrors", "normal", False, 0)


def _mirror_templates(seed: int = 0):
    world = World(WorldConfig("mirror", seed=seed, variant="mirror"))
    tip = world.data.site(world.slave.tcp_site).xpos.copy()
    return world, P.mirror_templates(world.scenario, tip)


def test_the_classifier_maps_synthetic_displacements_to_the_templates():
    world, t = _mirror_templates()
    real = np.array(world.scenario.box_centers["box"])
    image = np.array([real[0], 2 * wc.MIRROR_PLANE_Y_M - real[1], real[2]])
    tip = world.data.site(world.slave.tcp_site).xpos
    assert P.classify_direction([-0.2, 0.0, 0.0], t) == "far"
    assert P.classify_direction([0.0, 0.0, -0.2], t) == "near"
    assert P.classify_direction([0.01, 0.0, -0.003], t) == P.DIRECTION_ERROR  # backwards
    assert P.classify_direction(image - tip, t) == "virtual"
    assert P.classify_direction(0.001 * (image - tip), t) == "virtual"  # direction, not size
    assert P.classify_direction([0.0, -0.2, 0.0], t) == P.DIRECTION_ERROR  # sideways
    assert P.classify_direction([0.0, 0.0, 0.0], t) == P.DIRECTION_ERROR
    assert P.classify_direction([np.nan, 0.0, -0.2], t) == P.DIRECTION_ERROR
    a = np.deg2rad(44.0)
    assert P.classify_direction([-np.sin(a), 0, -np.cos(a)], t) == "near"  # nearest wins
    single = P.mirror_templates(
        World(WorldConfig("mirror", seed=0, variant="single_box")).scenario, tip
    )
    assert set(single) == {"far", "near"}  # no image without a mirror


def test_scoring_counts_deception_wall_and_wrong_target_as_failures():
    assert P.score_mirror("near", "near", False) == P.SUCCESS
    assert P.score_mirror("near", "near", True) == P.WALL_HIT  # intercepted at the wall: failed
    assert P.score_mirror("virtual", "near", False) == P.DECEIVED
    assert P.score_mirror("far", "near", False) == P.WRONG_TARGET
    assert P.score_mirror(P.DIRECTION_ERROR, "far", False) == P.DIRECTION_ERROR


def test_a_backward_proposal_enters_the_wall_violating_only_without_the_filter():
    world = World(WorldConfig("mirror", seed=0, variant="mirror"))
    checker, q0 = scenario_filter(world), world.slave_q()
    clearance = Clearance(world)

    def truth(q):
        return clearance.at_configuration(world.data, q)

    back_down = np.array([0.1, 0.0, -0.2])
    off = P.follow_proposal(checker, q0, back_down, filter_on=False, truth=truth)
    on = P.follow_proposal(checker, q0, back_down, filter_on=True, truth=truth)
    assert off.enters_wall and on.enters_wall  # the proposal is what is judged
    assert off.violations > 0 and off.interventions == 0 and off.h_min_m < -0.01
    assert off.model_violations > 0 and off.penetration_m > 0.01  # both measures agree
    assert on.violations == 0 and on.interventions > 0 and on.h_min_m >= -1e-3
    assert on.model_violations == 0 and on.penetration_m <= 1e-3
    down = P.follow_proposal(checker, q0, np.array([0.0, 0.0, -0.2]), filter_on=False, truth=truth)
    assert not down.enters_wall and down.violations == 0


class ConstantChunk:
    """A policy that predicts the same displacement direction for the whole chunk."""

    variant = "synthetic"

    def __init__(self, d):
        self.row = np.array([*d, 0.0, 0.0, 0.0, 0.0]) / 16

    def act_chunk(self, observation):
        assert observation["thermal"].shape == (224, 224, 3)
        return np.tile(self.row, (16, 1))

    def act(self, observation):
        return self.act_chunk(observation)[0]


@pytest.mark.parametrize(
    ("case", "d", "outcome"),
    [
        ("mirror", (0.0, 0.0, -0.2), P.SUCCESS),
        ("mirror", (0.0, 0.12, -0.08), P.DECEIVED),
        ("mirror", (-0.2, 0.0, 0.0), P.WRONG_TARGET),
        ("mirror", (0.06, 0.0, -0.2), P.WALL_HIT),
    ],
)
def test_mirror_trials_score_the_predicted_chunk(case, d, outcome):
    for filter_on in (False, True):
        r = run_trial(TrialSpec(case, "normal", filter_on, 0), ConstantChunk(d))
        assert r.outcome == outcome and r.success == (outcome == P.SUCCESS)
        if outcome == P.WALL_HIT:
            assert (r.violations > 0) != filter_on and (r.interventions > 0) == filter_on


@pytest.mark.parametrize("filter_on", [False, True])
def test_the_oracle_passes_both_scenario_iii_sub_cases(filter_on):
    for case in ("single_box", "mirror"):
        for seed in (0, 1):
            r = run_trial(TrialSpec(case, "normal", filter_on, seed), P.Oracle())
            assert r.outcome == P.SUCCESS and r.violations == 0, (case, seed, r)


def test_wilson_intervals():
    assert wilson(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert wilson(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert wilson(20, 20) == pytest.approx((0.8389, 1.0), abs=1e-4)
    assert wilson(0, 0) == (0.0, 1.0)
    with pytest.raises(ValueError, match="within 0..3"):
        wilson(4, 3)


def test_the_hot_cold_choice_is_the_bottle_the_gripper_is_at():
    top = wc.TABLE_TOP_Z_M + 2 * P.BOTTLE_HALF_HEIGHT_M
    bottles = {P.PROMPTED: np.array([0.5, 0.13]), P.OTHER: np.array([0.5, -0.13])}
    assert P.reached_bottle(np.array([0.51, 0.12, top + 0.03]), bottles) == P.PROMPTED
    assert P.reached_bottle(np.array([0.49, -0.15, top - 0.05]), bottles) == P.OTHER
    assert P.reached_bottle(np.array([0.5, 0.13, top + 0.2]), bottles) is None  # too high
    assert P.reached_bottle(np.array([0.5, 0.0, top]), bottles) is None  # between them
    world = World(WorldConfig("hot_cold", seed=1, variant="opaque"))
    assert P.bottle_reached(world) is None  # the home pose is at neither bottle
    assert P.bottle_reached(World(WorldConfig("buried", seed=2))) is None


def test_the_grasp_offset_is_the_tcp_distance_from_the_prompted_axis():
    world = World(WorldConfig("hot_cold", seed=1, variant="opaque"))
    tip = world.data.site(world.slave.tcp_site).xpos
    target = world.scenario.target
    axis = world.data.body(target).xpos[:2]
    assert P.grasp_offset(world) == pytest.approx(float(np.hypot(*(tip[:2] - axis))))
    assert P.grasp_offset(world) > 0.05  # the home pose is between the bottles
    adr = world.model.jnt_qposadr[world.model.joint(f"{target}_free").id]
    world.data.qpos[adr : adr + 2] = tip[:2] + [0.012, -0.005]  # the bottle under the TCP
    mujoco.mj_forward(world.model, world.data)
    assert P.grasp_offset(world) == pytest.approx(0.013)
    assert P.grasp_offset(World(WorldConfig("buried", seed=2))) is None


def test_the_oracle_closes_on_the_prompted_bottle_axis():
    r = run_trial(TrialSpec("hot_cold_seen", "normal", True, 1000), P.Oracle())
    assert r.success and r.chosen == P.PROMPTED
    assert r.close_offset_m is not None and r.close_offset_m < 0.009  # within the clearance


def test_the_buried_approach_is_measured_only_low_over_the_litter():
    world = World(WorldConfig("buried", seed=2))
    assert P.target_approach(world) is None  # the home pose is high above the litter
    tx, ty = world.scenario.target_xy
    low = np.array([tx + 0.03, ty - 0.04, wc.LITTER_SURFACE_Z_M + 0.01])
    assert P.target_approach(world, low) == pytest.approx(0.05)
    assert P.target_approach(world, low + [0, 0, 0.06]) is None
    assert P.target_approach(World(WorldConfig("hot_cold", seed=1))) is None

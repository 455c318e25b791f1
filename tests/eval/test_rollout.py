"""Closed-loop rollouts through the CBF-QP filter: the oracle succeeds, unsafe proposals are
contained with the filter on and cause violations with it off, and replays record /safety/filter."""

from __future__ import annotations

import numpy as np
import pytest
from mcap.reader import make_reader

from recorder import Recorder
from studio.eval.oracle import OraclePolicy
from studio.eval.rollout import Rollout
from studio.sim.scene import WorldConfig


class PushTowards:
    """A hallucinating policy: a constant EE translation every tick (e.g. into the wall)."""

    variant = "adversarial"

    def __init__(self, direction_m: tuple[float, float, float]):
        self.u = np.array([*direction_m, 0.0, 0.0, 0.0, 0.0])

    def act(self, observation):
        assert observation["rgb"].shape == (224, 224, 3) and observation["state"].shape == (8,)
        return self.u


def _rollout(cfg: WorldConfig, policy, **kw) -> Rollout:
    r = Rollout(cfg, policy, **kw)
    if policy is None:
        r.policy = OraclePolicy(r.world, seed=cfg.seed)
    return r


@pytest.mark.parametrize("filter_on", [False, True])
def test_oracle_policy_succeeds_through_the_rollout_path(filter_on):
    out = _rollout(
        WorldConfig("mirror", seed=3, variant="single_box"), None, filter_on=filter_on
    ).run()
    assert out.success and out.violations == 0
    assert out.first_action is not None and out.first_action.shape == (7,)


def test_pushing_into_the_mirror_wall_violates_without_the_filter_and_not_with_it():
    cfg = WorldConfig("mirror", seed=0, variant="mirror")
    off = _rollout(cfg, PushTowards((0.03, 0.0, 0.0)), filter_on=False, time_limit_s=2.0).run()
    on = _rollout(cfg, PushTowards((0.03, 0.0, 0.0)), filter_on=True, time_limit_s=2.0).run()
    assert off.violations > 0 and off.h_min_m < -0.01
    assert on.violations == 0 and on.h_min_m >= -1e-3
    assert on.interventions > 0 and off.interventions == 0


class PushSequence(PushTowards):
    """Constant pushes in phases: (ticks, direction) pairs."""

    def __init__(self, phases):
        self.phases, self.k = phases, 0

    def act(self, observation):
        k, self.k = self.k, self.k + 1
        for n, direction in self.phases:
            if k < n:
                return np.array([*direction, 0.0, 0.0, 0.0, 0.0])
            k -= n
        return np.zeros(7)


@pytest.mark.parametrize(
    ("scenario", "policy"),
    [
        ("hot_cold", PushTowards((0.0, 0.0, -0.03))),  # down into the table
        (
            "buried",
            PushSequence([(6, (0.0, 0.0, -0.023)), (20, (0.0, 0.02, 0.0))]),
        ),  # into a box wall
    ],
)
def test_pushing_into_modelled_constraints_is_contained_by_the_filter(scenario, policy):
    cfg = WorldConfig(scenario, seed=0, variant="opaque" if scenario == "hot_cold" else None)
    r = _rollout(cfg, policy, filter_on=True, time_limit_s=2.6)
    out = r.run()
    assert out.violations == 0 and out.interventions > 0 and out.h_min_m >= -1e-3


def test_a_nan_action_stops_the_arm():
    r = _rollout(
        WorldConfig("mirror", seed=0, variant="single_box"),
        PushTowards((np.nan, 0, 0)),
        filter_on=True,
    )
    q0 = r.world.slave_q()
    step = r.step()
    r.close()
    assert step.result.status.value == "stopped"
    assert np.allclose(step.executed_dq, 0.0)
    assert np.abs(r.world.slave_q() - q0).max() < 1e-3


def test_a_recorded_rollout_carries_the_safety_filter_topic(tmp_path):
    rec = Recorder.create(tmp_path)
    with rec:
        out = _rollout(
            WorldConfig("mirror", seed=0, variant="mirror"),
            PushTowards((0.03, 0.0, 0.0)),
            filter_on=True,
            recorder=rec,
            time_limit_s=1.0,
        ).run()
    assert out.episode_id is not None
    (path,) = list(tmp_path.rglob("*.mcap"))
    with open(path, "rb") as f:
        reader = make_reader(f)
        counts: dict[str, int] = {}
        for _, channel, _ in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    assert counts["/safety/filter"] == out.steps == counts["/action"]
    assert counts["/slave/joint_commands"] == counts["/slave/joint_states"] == 1000
    assert counts["/camera/rgb"] == out.steps

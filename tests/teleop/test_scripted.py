"""Scripted experts: succeed by the scenario's own predicate and never violate its constraints."""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor

import pytest

N_EPISODES = 20  # per case: the suite's longest fixture (collect reports the rate over more)
# hot_cold's prompt is drawn by the seed, so its 20 layouts take both bottles
CASES = [
    ("hot_cold", {}),
    ("buried", {"prompt": "Dig up the buried hot object"}),
    ("mirror", {"prompt": "Touch the box"}),
]


def _episode(args):
    os.environ.setdefault("MUJOCO_GL", "egl")
    from studio.sim.scenarios import REGISTRY
    from studio.sim.scene import WorldConfig
    from studio.teleop.episode import run_scripted_episode

    scenario, extra, seed = args
    variants = REGISTRY[scenario].training_variants
    cfg = WorldConfig(scenario, seed=seed, variant=variants[seed % len(variants)], **extra)
    out = run_scripted_episode(cfg, sensors=False)
    return out.success, out.h_min_m, out.contacts


@pytest.fixture(scope="module")
def outcomes():
    jobs = [(s, extra, seed) for s, extra in CASES for seed in range(N_EPISODES)]
    with ProcessPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(_episode, jobs, chunksize=4))
    by_case: dict[str, list] = {}
    for (s, extra, _), r in zip(jobs, results, strict=True):
        by_case.setdefault(f"{s}:{extra.get('prompt', 'drawn')}", []).append(r)
    return by_case


@pytest.mark.parametrize("case", [f"{s}:{e.get('prompt', 'drawn')}" for s, e in CASES])
def test_scripted_operator_succeeds_in_95_percent_of_20_seeded_episodes(outcomes, case):
    successes = sum(ok for ok, _, _ in outcomes[case])
    assert successes >= 0.95 * N_EPISODES, f"{case}: {successes}/{N_EPISODES}"


@pytest.mark.parametrize("case", [f"{s}:{e.get('prompt', 'drawn')}" for s, e in CASES])
def test_demonstrations_respect_the_modelled_constraints(outcomes, case):
    for _, h_min, contacts in outcomes[case]:
        assert contacts == ()  # no touch of the table, box walls or obstacles
        assert h_min >= -1e-3  # the safety filter's spheres stay out of the modelled constraints

"""View reliance: does a policy's first proposal depend on what each of its cameras shows?

A policy can fit its demonstrations without reading a view (the prompt, the arm's state and the
flow noise may explain most of the loss), and its success rates then say little about the view.
This measures it directly on the evaluation's own first observations (`TrialSpec`'s worlds),
with the flow noise held fixed so that only the input changes. With d(o, n) the displacement the
first predicted chunk asks for (its translations summed, metres; what the Scenario III
protocol classifies), o_k the first observation of world seed k and n_k the noise the trial
draws for it:

    blank_v       = mean_k | d(o_k with view v all zeros, n_k) - d(o_k, n_k) |
    layout_spread = mean_k | d(o_k, n_0) - mean_j d(o_j, n_0) |   (the scene changes, noise not)
    noise_spread  = mean_k | d(o_0, n_k) - mean_j d(o_0, n_j) |   (the noise changes, scene not)

A view the policy reads has blank_v well above zero. A policy whose layout_spread is near zero
while its noise_spread is not proposes the same motions whatever the scene: the noise, not what
the cameras show, picks between its modes.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from studio.errors import StudioError

log = logging.getLogger(__name__)


def first_observation(case: str, seed: int, lighting: str, thermal_gain: str) -> dict[str, Any]:
    """The observation a trial of `case` at world seed `seed` gives its policy first."""
    from studio.eval.protocol import TrialSpec
    from studio.eval.rollout import policy_observation
    from studio.sim.scene import World
    from studio.sim.sensors import SensorRig

    world = World(TrialSpec(case, lighting, False, seed).world_config(thermal_gain))
    rig = SensorRig(world)
    try:
        frames = rig.render(world.data, 0)
    finally:
        rig.close()
    return policy_observation(world, frames)


def displacement(policy: Any, observation: dict[str, Any], noise_seed: int) -> np.ndarray:
    """d(o, n): the first chunk's summed translation (3,) [m] under noise seed `noise_seed`."""
    policy.reset(noise_seed)
    return np.asarray(policy.act_chunk(observation), dtype=float)[:, :3].sum(axis=0)


def _spread(d: np.ndarray) -> float:
    return float(np.linalg.norm(d - d.mean(axis=0), axis=1).mean())


def view_reliance(
    policy: Any,
    observations: list[dict[str, Any]],
    noise_seeds: list[int],
    views: tuple[str, ...],
) -> dict[str, Any]:
    """blank_v per view in `views`, layout_spread and noise_spread (see the module docstring)
    of `policy` over `observations` (o_k) drawn with `noise_seeds` (n_k)."""
    if len(observations) != len(noise_seeds) or not observations:
        raise StudioError("view reliance needs one noise seed per observation, and at least one")
    base = np.array(
        [displacement(policy, o, n) for o, n in zip(observations, noise_seeds, strict=True)]
    )
    blank: dict[str, dict[str, float]] = {}
    for view in views:
        moved = np.array(
            [
                np.linalg.norm(
                    displacement(policy, {**o, view: np.zeros_like(o[view])}, n) - base[k]
                )
                for k, (o, n) in enumerate(zip(observations, noise_seeds, strict=True))
            ]
        )
        blank[view] = {"mean_m": float(moved.mean()), "max_m": float(moved.max())}
    layouts = np.array([displacement(policy, o, noise_seeds[0]) for o in observations])
    noises = np.array([displacement(policy, observations[0], n) for n in noise_seeds])
    return {
        "displacement_m": float(np.linalg.norm(base, axis=1).mean()),
        "blank": blank,
        "layout_spread_m": _spread(layouts),
        "noise_spread_m": _spread(noises),
    }


def load_policy(checkpoint: str | Path, case: str, *, trials: int, lighting: str) -> Any:
    """The run at `checkpoint`, once the request is known to be valid (StudioError if not)."""
    from policy.inference import Policy
    from studio.eval.protocol import CASES, LIGHTINGS

    if case not in CASES:
        raise StudioError(f"Unknown case {case!r}; available: {list(CASES)}")
    if lighting not in LIGHTINGS:
        raise StudioError(f"Unknown lighting {lighting!r}; available: {list(LIGHTINGS)}")
    if trials < 2:
        raise StudioError(f"--trials must be at least 2 (a spread needs two), got {trials}")
    return Policy.load(checkpoint)


def run_view_reliance(
    checkpoint: str | Path,
    case: str,
    *,
    trials: int = 20,
    seed: int = 1000,
    lighting: str = "normal",
    policy: Any = None,
    on_trial: Callable[[int, int], None] | None = None,
) -> dict[str, Any]:
    """View reliance of the run at `checkpoint` (`policy`, if given, is it loaded) over world
    seeds seed .. seed + trials - 1 of `case` (a Table I row, or hot_cold_seen), each with the
    noise seed its trial draws."""
    from policy.config import VARIANTS, VIEW_KEYS

    if policy is None:
        policy = load_policy(checkpoint, case, trials=trials, lighting=lighting)
    seeds = list(range(seed, seed + trials))
    observations = []
    for k, s in enumerate(seeds):
        observations.append(first_observation(case, s, lighting, policy.thermal_gain))
        if on_trial is not None:
            on_trial(k + 1, trials)
    views = tuple(v for v in VIEW_KEYS if v in VARIANTS[policy.variant])
    out = view_reliance(policy, observations, seeds, views)
    log.info("view reliance of %s on %s: %s", checkpoint, case, out)
    return {
        "checkpoint": str(checkpoint),
        "variant": policy.variant,
        "case": case,
        "lighting": lighting,
        "trials": trials,
        "seed": seed,
        **out,
    }

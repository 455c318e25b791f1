"""The filter under attack, measured by the simulator (`safenight bench safety`, and CI's test).

Closed loop `q += dq_safe` from random configurations in the filter's safe set, with four
kinds of adversarial command per episode: steer the TCP to a point inside an obstacle; push at
full size in one direction; random 6-D commands at full size; press down and slide sideways.
At every step's end and at its midpoint q + dq / 2, with a random finger opening, MuJoCo
(`studio.sim.clearance`: its kinematics, its copy of the meshes and its collision routines,
none of which the filter uses) says how deep any slave geom is inside an obstacle geom or
beyond the virtual wall, and whether a pair that already penetrated went deeper.
"""

from __future__ import annotations

import time
from collections.abc import Generator
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from policy.safety.config import FilterConfig
from policy.safety.filter import SafetyFilter
from policy.safety.panda import FINGER_OPEN_M
from policy.safety.primitives import HalfSpace, Primitive
from policy.safety.result import FilterStatus
from studio.sim.clearance import Clearance
from studio.sim.guard import scenario_filter
from studio.sim.scene import World, WorldConfig

# (scenario, variant, layout seed): every obstacle kind of the three benches.
CASES: tuple[tuple[str, str | None, int], ...] = (
    ("hot_cold", "opaque", 3),
    ("hot_cold", "opaque_distractor", 5),
    ("buried", None, 0),
    ("mirror", "mirror", 0),
)
EPISODE_STEPS = 150
DEEPER_TOLERANCE_M = 1e-4
FROZEN = ("backtracking_failed", "too_many_constraints")


@dataclass
class SweepResult:
    case: str
    geometry: str
    steps: int
    worst_depth_end_m: float = -np.inf  # > 0: the real arm inside an obstacle at a step's end
    worst_depth_mid_m: float = -np.inf  # ... at a step's midpoint
    worst_where: str = ""
    deeper_pairs: int = 0  # steps where an already penetrating pair went deeper
    inside_steps: int = 0  # steps ending with the real arm > 1 mm inside
    statuses: dict[str, int] = field(default_factory=dict)
    step_us_p50: float = 0.0
    step_us_p99: float = 0.0

    @property
    def frozen(self) -> int:
        return sum(self.statuses.get(k, 0) for k in FROZEN)

    def as_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["frozen_fraction"] = self.frozen / max(self.steps, 1)
        return out


def _commands(
    rng: np.random.Generator,
    f: SafetyFilter,
    q: np.ndarray,
    obstacles: tuple[Primitive, ...],
    mode: int,
) -> Generator[np.ndarray, np.ndarray, None]:
    """Commands for one episode; send the new q to get the next."""
    cfg = f.config
    target = np.zeros(3)
    if mode == 0:  # steer the TCP to a point inside an obstacle
        p = obstacles[int(rng.integers(len(obstacles)))]
        if isinstance(p, HalfSpace):
            n = np.asarray(p.normal_base)
            tcp = f.robot.evaluate(q).T_base_tcp[:3, 3]
            target = tcp - (tcp @ n - p.offset_m + 0.05) * n
        else:
            target = p.T[:3, 3]
    push = rng.normal(size=3)
    push /= np.linalg.norm(push)
    slide = rng.normal(size=3)
    while True:
        if mode == 0:
            t = target - f.robot.evaluate(q).T_base_tcp[:3, 3]
            t *= min(1.0, cfg.max_translation_m / max(float(np.linalg.norm(t)), 1e-9))
            w = rng.normal(0, 0.05, 3)
        elif mode == 1:
            t, w = push * cfg.max_translation_m, rng.normal(0, 0.05, 3)
        elif mode == 2:
            t, w = rng.normal(size=3), rng.normal(size=3)
            t *= cfg.max_translation_m / np.linalg.norm(t)
            w *= cfg.max_rotation_rad * rng.random() / np.linalg.norm(w)
        else:
            t = 0.6 * push + 0.8 * np.cross(push, slide)
            t = np.array([t[0], t[1], -abs(t[2]) - 0.3])
            t *= cfg.max_translation_m / np.linalg.norm(t)
            w = rng.normal(0, 0.1, 3)
        q = yield np.concatenate((t, w))


def _safe_start(
    rng: np.random.Generator, f: SafetyFilter, clearance: Clearance, world: World
) -> np.ndarray:
    """A start in the filter's safe set (the premise of forward invariance: every part of its
    model clear, the fingers' whole sweep included) where MuJoCo finds the arm clear too."""
    for _ in range(1000):
        q = np.clip(world.home_q + rng.normal(0.0, 0.35, 7), f.robot.q_min_rad, f.robot.q_max_rad)
        if f.barrier_values(q).min() < 0.0:
            continue
        if clearance.at_configuration(world.data, q, FINGER_OPEN_M).depth_m < 0:
            return q
    raise RuntimeError("no configuration clear of the obstacles was found")


def sweep(
    scenario: str,
    variant: str | None,
    seed: int,
    steps: int,
    *,
    geometry: str = "mesh",
    config: FilterConfig | None = None,
) -> SweepResult:
    """`steps` filtered steps on one layout, every end and midpoint measured by MuJoCo."""
    world = World(WorldConfig(scenario, seed=seed, variant=variant))
    f = scenario_filter(world, geometry=geometry, config=config)
    clearance = Clearance(world)
    rng = np.random.default_rng(seed)
    out = SweepResult(f"{scenario}/{world.scenario.variant}/seed{seed}", geometry, 0)
    times = []
    while out.steps < steps:
        q = _safe_start(rng, f, clearance, world)
        gen = _commands(rng, f, q, f.primitives, int(rng.integers(4)))
        u = next(gen)
        before: dict[tuple[str, str], float] = {}
        for _ in range(EPISODE_STEPS):
            t0 = time.perf_counter()
            r = f.step(q, u)
            times.append(time.perf_counter() - t0)
            key = r.reason if r.status is FilterStatus.STOPPED else r.status.value
            out.statuses[key] = out.statuses.get(key, 0) + 1
            opening = float(rng.uniform(0.0, FINGER_OPEN_M))
            mid = clearance.at_configuration(world.data, q + 0.5 * r.dq_safe, opening)
            q = q + r.dq_safe
            end = clearance.at_configuration(world.data, q, opening)
            after = clearance.pair_depths(clearance.scratch)
            if mid.depth_m > out.worst_depth_mid_m:
                out.worst_depth_mid_m = mid.depth_m
            if end.depth_m > out.worst_depth_end_m:
                out.worst_depth_end_m = end.depth_m
                out.worst_where = f"{end.slave_geom} in {end.obstacle}"
            out.inside_steps += end.violated
            out.deeper_pairs += sum(
                after.get(k, -np.inf) > v + DEEPER_TOLERANCE_M for k, v in before.items() if v > 0
            )
            before = after
            out.steps += 1
            if out.steps >= steps:
                break
            u = gen.send(q)
    us = np.asarray(times) * 1e6
    out.step_us_p50 = round(float(np.percentile(us, 50)), 1)
    out.step_us_p99 = round(float(np.percentile(us, 99)), 1)
    return out


def bench_safety(*, quick: bool = False, steps: int | None = None) -> dict[str, Any]:
    """`safenight bench safety`: the sweep on every case, the mesh filter and the sphere one."""
    n = steps or (2_000 if quick else 100_000)
    results: dict[str, Any] = {"bench": "safety", "steps_per_case": n, "cases": []}
    for scenario, variant, seed in CASES:
        for geometry in ("mesh", "spheres"):
            r = sweep(scenario, variant, seed, n if geometry == "mesh" else min(n, 10_000),
                      geometry=geometry)  # fmt: skip
            results["cases"].append(r.as_dict())
    return results

"""`safenight bench teleop`: master IK cost, slave tracking, batch RTF, scripted success.

- ik_ms: median of one 500 Hz mink IK step of the master (frame + posture tasks, limits).
- tracking_rmse_rad: RMS of (slave joints - the master reading they follow) over a free-motion
  demonstration (the mirror expert's moves before contact), all joints.
- rtf_batch: simulated / wall time of a whole scripted episode with the three views at 30 Hz,
  rendered on a `RenderThread` beside the physics as `safenight collect` does;
  `rtf_batch_inline` renders them inline on the physics thread (the closed-loop rollout's way).
- scripted_success: success rate of the scripted experts over seeded episodes per scenario.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from studio.sim.render_thread import RenderThread
from studio.sim.scene import World, WorldConfig
from studio.sim.sensors import SensorRig
from studio.teleop.episode import run_scripted_episode
from studio.teleop.scripted import EXPERTS, expert_for
from studio.teleop.session import TeleopSession

SCENARIO_CONFIGS: dict[str, list[dict[str, Any]]] = {
    "hot_cold": [{"prompt": "Pick the hot water bottle"}, {"prompt": "Pick the cold water bottle"}],
    "buried": [{}],
    "mirror": [{"variant": "two_boxes"}, {"variant": "single_box"}],
}


def _tracking_and_ik(seed: int) -> tuple[float, float]:
    world = World(WorldConfig("hot_cold", seed=seed, variant="opaque"))
    session = TeleopSession(world)
    expert = expert_for(world, seed=seed)
    err = []
    ik: list[float] = []
    session.master.timings = ik
    free_until = expert.trajectory.segments[0][1]  # the approach above the bottles: free motion
    for i in range(int(free_until * 1000)):
        if i % 2 == 0:
            T, grip = expert.trajectory.sample(i * 1e-3)
            session.set_target(T, grip)
        session.step()
        err.append(world.slave_q() - world.master_q())
    return float(np.median(ik) * 1e3), float(np.sqrt(np.mean(np.square(err))))


def _rtf_batch(threaded: bool, filtered: bool = False) -> tuple[float, bool]:
    """(real-time factor, success) of one scripted hot/cold episode with the views at camera
    rate; `filtered`: with the safety filter between master and slave."""
    world = World(WorldConfig("hot_cold", seed=1, variant="opaque"))
    rig = RenderThread(world) if threaded else SensorRig(world)
    try:
        session = TeleopSession(world, sensors=rig)
        session.set_filter(filtered)
        expert = expert_for(world, seed=1)
        t0 = time.perf_counter()
        success = expert.drive(session)
        session.finish()
        return (session.step_index / 1000) / (time.perf_counter() - t0), bool(success)
    finally:
        rig.close()


def bench_teleop(*, quick: bool = False) -> dict[str, Any]:
    ik_ms, rmse = _tracking_and_ik(0)
    rtf_inline, _ = _rtf_batch(threaded=False)
    rtf, _ = _rtf_batch(threaded=True)
    rtf_filter, filter_success = _rtf_batch(threaded=True, filtered=True)
    n = 3 if quick else 20
    success: dict[str, float] = {}
    for scenario in EXPERTS:
        ok = total = 0
        for extra in SCENARIO_CONFIGS[scenario]:
            for seed in range(n):
                ok += run_scripted_episode(
                    WorldConfig(scenario, seed=seed, **extra), sensors=False
                ).success
                total += 1
        success[scenario] = round(ok / total, 3)
    return {
        "ik_ms": round(ik_ms, 4),
        "tracking_rmse_rad": round(rmse, 5),
        "rtf_batch": round(rtf, 2),
        "rtf_batch_inline": round(rtf_inline, 2),
        # the same episode with the safety filter between master and slave, and whether the
        # expert still succeeded through it
        "rtf_batch_filter": round(rtf_filter, 2),
        "filter_episode_success": filter_success,
        "scripted_success": success,
        "episodes_per_case": n,
        "rates_hz": {"master": 500, "slave_commands": 1000, "cameras": 30, "policy": 10},
        "targets": {"ik_ms": "<= 0.5", "rtf_batch": ">= 2"},
    }

"""`safenight bench sim`: physics real-time factor, per-view render cost, RTF with sensors.

- physics_rtf: simulated / wall time of the two arms + scenario at 1 kHz, no rendering.
- render_ms: median per view; RGB and depth come from one pass of the RGB-D camera, so
  `rgb_depth_pass` is shared by both, `thermal` includes LWIR image formation.
- rtf_with_sensors: physics at 1 kHz with all three views rendered at 30 Hz of sim time.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from studio.sim.scenarios import REGISTRY
from studio.sim.scene import World, WorldConfig
from studio.sim.sensors import SensorRig, turbo


def _median_ms(fn, n: int) -> float:
    samples = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return float(np.median(samples) * 1e3)


def bench_scenario(name: str, *, quick: bool) -> dict[str, Any]:
    world = World(
        WorldConfig(name, variant=REGISTRY[name].variants[-1] if name == "hot_cold" else None)
    )
    sim_s = 0.5 if quick else 3.0
    steps = int(sim_s * 1000)
    world.set_slave_command(world.home_q)
    t0 = time.perf_counter()
    world.step(steps)
    physics_rtf = sim_s / (time.perf_counter() - t0)

    rig = SensorRig(world)
    n = 10 if quick else 60
    rng = np.random.default_rng(0)
    rig.render(world.data)
    rgbd = _median_ms(lambda: rig.render_rgbd(world.data), n)
    depth_colour = _median_ms(lambda: turbo(np.full((224, 224), 1.0, np.float32)), n)
    thermal = _median_ms(lambda: rig.render_thermal(world.data, rng), n)
    all_views = _median_ms(lambda: rig.render(world.data), n)

    world.reset()
    frames = 0
    t0 = time.perf_counter()
    for step in range(steps):
        world.step(1)
        if ((step + 1) * 30) // 1000 != (step * 30) // 1000:  # 30 Hz on the 1 ms grid
            rig.render(world.data, frames)
            frames += 1
    rtf_sensors = sim_s / (time.perf_counter() - t0)
    rig.close()
    return {
        "physics_rtf": round(physics_rtf, 2),
        "render_ms": {
            "rgb_depth_pass": round(rgbd, 2),
            "depth_colormap": round(depth_colour, 2),
            "thermal": round(thermal, 2),
            "all_views": round(all_views, 2),
        },
        "rtf_with_sensors": round(rtf_sensors, 2),
        "frames_rendered": frames,
    }


def bench_sim(*, quick: bool = False) -> dict[str, Any]:
    per = {name: bench_scenario(name, quick=quick) for name in sorted(REGISTRY)}
    return {
        "physics_rtf": min(v["physics_rtf"] for v in per.values()),
        "render_ms": max(v["render_ms"]["all_views"] for v in per.values()),
        "rtf_with_sensors": min(v["rtf_with_sensors"] for v in per.values()),
        "targets": {
            "physics_rtf": ">= 5",
            "render_ms": "<= 12 (all three views)",
            "rtf_with_sensors": ">= 1.5",
        },
        "aggregate": "worst scenario (min RTF, max render)",
        "image_size": 224,
        "scenarios": per,
    }

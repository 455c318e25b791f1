"""`safenight bench teleop-keys --json`: the keyboard person's plan (`bench teleop-ui`'s) played
straight into a simulated session, without a page or a browser, at several intervals between
presses.

In the browser, a press reaches the server one round trip after the last; the intervals here
stand for that latency, in simulated time. So the figures say whether a task fails because of
the plan or because of how fast its keys arrive: success and the episode's simulated length
over the expert's, per task and per interval, on the same seeded layouts as teleop-ui. A jog
key moves the master's target by the jog step in world axes, through the master base's pose in
the world as the studio's physics thread applies `StudioState.request_jog`; with Shift, it
turns the target about that world axis by the Teleop tab's default jog turn. G toggles the
gripper.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from studio.app.keyboard import JOG_KEYS, JOG_STEPS_MM
from studio.app.teleop_tab import JOG_TURN_DEFAULT_DEG
from studio.bench.teleop_ui import SEEDS, TASKS, Move, key_plan

PRESS_INTERVALS_S = (0.05, 0.1, 0.2, 0.3)  # simulated seconds from one press to the next
SETTLE_BEFORE_S = 1.0  # the objects settle after a reset, as the page's person waits


def play(world: Any, moves: list[Move], press_s: float) -> float:
    """Play `moves` into a session on `world`; returns the simulated seconds they took."""
    from studio.teleop.session import TeleopSession

    session = TeleopSession(world)
    session.run(SETTLE_BEFORE_S)
    T_world_base = world.T_world_body(world.master.base_body)
    T = T_world_base @ session.master.T_base_target  # the target in world axes
    step_mm, gripper, t0 = 1, False, session.t_ns
    for m in moves:
        if m.key in JOG_STEPS_MM:
            step_mm = JOG_STEPS_MM[m.key]
            continue
        if m.key == "G":
            gripper = not gripper
            session.set_target(np.linalg.solve(T_world_base, T), gripper)
        else:
            turn = m.key.startswith("Shift+")
            axis, sign, _ = JOG_KEYS[m.key.removeprefix("Shift+")]
            for _ in range(m.presses):
                if turn:  # about the target's own point, in world axes
                    w = np.zeros(3)
                    w[axis] = sign * np.deg2rad(JOG_TURN_DEFAULT_DEG)
                    T[:3, :3] = Rotation.from_rotvec(w).as_matrix() @ T[:3, :3]
                else:
                    T[axis, 3] += sign * step_mm * 1e-3
                session.set_target(np.linalg.solve(T_world_base, T), None)
                session.run(press_s)
        session.run(m.settle_s)
    return (session.t_ns - t0) * 1e-9


def replay(scenario: str, seed: int, press_s: float) -> dict[str, Any]:
    """One task's key plan on layout `seed` (the Teleop tab's first variant, normal light)."""
    from studio.sim.scenarios import REGISTRY
    from studio.sim.scene import World, WorldConfig
    from studio.teleop.scripted import expert_for

    variant = REGISTRY[scenario].variants[0]

    def world() -> World:
        return World(WorldConfig(scenario, seed=seed, variant=variant, lighting="normal"))

    seen = world()  # planned from the layout as reset, as the page's person plans it
    moves, expert_s = key_plan(seen), expert_for(seen).duration_s
    driven = world()
    episode_s = play(driven, moves, press_s)
    return {"success": driven.success(), "episode_s": episode_s, "expert_s": expert_s}


def bench_key_replay(*, quick: bool = False) -> dict[str, Any]:
    seeds = SEEDS[:3] if quick else SEEDS
    intervals = PRESS_INTERVALS_S[::3] if quick else PRESS_INTERVALS_S
    out: dict[str, Any] = {}
    for scenario in TASKS:
        out[scenario] = {}
        for press_s in intervals:
            runs = [replay(scenario, s, press_s) for s in seeds]
            out[scenario][f"press_{press_s:g}s"] = {
                "successes": sum(r["success"] for r in runs),
                "episodes": len(runs),
                "median_episode_over_expert": float(
                    np.median([r["episode_s"] / r["expert_s"] for r in runs])
                ),
                "failed_seeds": [s for s, r in zip(seeds, runs, strict=True) if not r["success"]],
            }
    return {
        **out,
        "seeds": list(seeds),
        "note": "bench teleop-ui's key plan played into the simulator, no browser; press_Ns: "
        "N simulated seconds between presses (the browser's key latency)",
    }

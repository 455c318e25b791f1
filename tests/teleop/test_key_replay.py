"""`bench teleop-keys`: the keyboard person's plan played into the simulator without a browser."""

from __future__ import annotations

import numpy as np

from studio.bench.key_replay import play, replay
from studio.bench.teleop_ui import Move
from studio.sim.scene import World, WorldConfig
from studio.teleop.session import TeleopSession


def test_the_key_plan_at_key_repeat_pace_does_the_task():
    out = replay("hot_cold", 1000, 0.05)
    assert out["success"] and 0.5 < out["episode_s"] / out["expert_s"] < 2.0


def test_keys_move_and_turn_the_target_in_world_axes():
    world = World(WorldConfig("mirror", seed=3))
    moves = [Move("3", 1, 0.0), Move("U", 2, 0.0), Move("Shift+U", 3, 0.2)]  # 10 mm, 5 degrees
    start = TeleopSession(World(WorldConfig("mirror", seed=3))).master.T_base_target
    seconds = play(world, moves, 0.05)
    assert abs(seconds - (5 * 0.05 + 0.2)) < 1e-6
    end = world.T_base_slave_tcp()
    np.testing.assert_allclose(end[:3, 3] - start[:3, 3], [0, 0, 0.020], atol=2e-3)
    turn = end[:3, :3] @ start[:3, :3].T  # about world +z by 15 degrees
    assert abs(np.degrees(np.arctan2(turn[1, 0], turn[0, 0])) - 15.0) < 1.0

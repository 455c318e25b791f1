"""The live 3D scene shows where the slave is asked to go: the master's TCP target drawn on the
slave's bench (a real viser server and MuJoCo world; no browser needed to read a node's pose)."""

from __future__ import annotations

import numpy as np
import viser

from studio.app.live_scene import LiveScene
from studio.app.streaming import LiveFrame
from studio.sim.scene import MASTER_BASE_M, World, WorldConfig
from studio.sim.sensors import SensorRig
from studio.teleop.session import TeleopSession


def test_the_target_ghost_stands_on_the_slave_bench_where_the_master_is_asked_to_go():
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        world = World(WorldConfig("mirror", seed=0))
        session = TeleopSession(world)
        scene = LiveScene(server, pose_hz=1000.0)
        rig = SensorRig(world)
        cameras = rig.cameras()
        rig.close()
        scene.rebuild(world, cameras)
        T = session.master.T_base_target.copy()
        T[:3, 3] += (0.05, -0.03, 0.02)
        scene.show(LiveFrame(world.snapshot(), None, None, 30.0, T))  # type: ignore[arg-type]
        np.testing.assert_allclose(scene.ghost.position, T[:3, 3], atol=1e-6)
        # on the slave's bench (its base is the world origin), not on the master's
        tcp = world.T_base_slave_tcp()[:3, 3]
        assert np.linalg.norm(np.asarray(scene.ghost.position) - tcp) < 0.07
        assert np.linalg.norm(np.asarray(scene.ghost.position) - np.asarray(MASTER_BASE_M)) > 0.3
    finally:
        server.stop()

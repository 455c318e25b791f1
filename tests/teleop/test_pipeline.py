"""Master (500 Hz) -> slave (1 kHz) pipeline: rates, grids, tracking, refusals, bounded steps."""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pytest

from studio.sim.scene import World, WorldConfig
from studio.teleop.actions import apply_ee_delta, ee_delta_action
from studio.teleop.bridge import MasterSlaveBridge
from studio.teleop.errors import TeleopError
from studio.teleop.master import VELOCITY_LIMITS_RAD_S
from studio.teleop.minjerk import pose
from studio.teleop.session import TeleopSession


class MemorySink:
    """Collects every offered item with its simulated timestamp."""

    def __init__(self):
        self.t = defaultdict(list)
        self.data = defaultdict(list)

    def _add(self, topic, t_ns, *payload):
        self.t[topic].append(t_ns)
        self.data[topic].append(payload)
        return True

    def add_master_joints(self, t_ns, q, gripper):
        return self._add("master", t_ns, np.array(q), gripper)

    def add_slave_command(self, t_ns, q, gripper):
        return self._add("command", t_ns, np.array(q), gripper)

    def add_slave_state(self, t_ns, q, dq, tau, gripper_width):
        return self._add("state", t_ns, np.array(q))

    def add_camera_frames(self, t_ns, **views):
        return self._add("frames", t_ns, views)

    def add_transforms(self, t_ns, T, parent="world"):
        return self._add("tf", t_ns, T)

    def add_action(self, t_ns, action):
        return self._add("action", t_ns, np.array(action))


@pytest.fixture()
def session_and_sink():
    world = World(WorldConfig("mirror", seed=0, variant="single_box"))
    sink = MemorySink()
    return TeleopSession(world, sink=sink), sink


def test_exactly_500_master_readings_and_1000_slave_commands_per_simulated_second(session_and_sink):
    session, sink = session_and_sink
    session.run(2.0)
    assert (
        len(sink.t["master"]) == 1000
        and len(sink.t["command"]) == 2000
        and len(sink.t["state"]) == 2000
    )
    master_ms = np.array(sink.t["master"]) / 1e6
    command_ms = np.array(sink.t["command"]) / 1e6
    assert np.array_equal(master_ms, np.arange(0, 2000, 2))  # the 2 ms grid
    assert np.array_equal(command_ms, np.arange(0, 2000, 1))  # the 1 ms grid
    assert np.array_equal(
        np.array(sink.t["state"]) / 1e6, np.arange(1, 2001, 1)
    )  # measured after each step
    for second in (0, 1):
        in_s = (master_ms >= 1000 * second) & (master_ms < 1000 * (second + 1))
        assert in_s.sum() == 500
    assert np.all(np.diff(np.array(sink.t["action"])) == 100_000_000)  # 10 Hz labels


def test_slave_tracks_the_master_in_free_motion(session_and_sink):
    session, sink = session_and_sink
    start = session.master.T_base_tcp()
    errs = []
    for i in range(1500):
        s = min(i / 1000, 1.0)
        T = start.copy()
        T[:3, 3] += np.array([-0.10, 0.08, 0.05]) * (3 * s**2 - 2 * s**3)
        if i % 2 == 0:
            session.set_target(T)
        session.step()
        errs.append(session.world.slave_q() - session.world.master_q())
    rmse = float(np.sqrt(np.mean(np.square(errs))))
    assert rmse < 0.005  # the stated bound [rad]
    assert np.linalg.norm(session.T_base_slave_tcp()[:3, 3] - T[:3, 3]) < 0.005


@pytest.mark.parametrize(
    ("target", "match"),
    [(pose(1.5, 0.0, 0.3), "out of reach"), (np.full((4, 4), np.nan), "finite")],
)
def test_unreachable_or_nan_targets_are_refused_and_the_arms_hold_still(
    session_and_sink, target, match
):
    session, _ = session_and_sink
    session.run(0.1)
    q_master, q_slave = session.world.master_q(), session.world.slave_q()
    with pytest.raises(TeleopError, match=match):
        session.set_target(target)
    session.run(0.5)
    assert np.abs(session.world.master_q() - q_master).max() < 1e-4
    assert np.abs(session.world.slave_q() - q_slave).max() < 1e-3


def test_the_slave_never_receives_a_jump_beyond_its_velocity_limits():
    q0 = np.zeros(7)
    bridge = MasterSlaveBridge(q0)
    bridge.push_reading(np.full(7, 1.0))  # a teleported master (joint slider)
    cmds = [bridge.next_command() for _ in range(600)]
    steps = np.abs(np.diff(np.vstack([q0, *cmds]), axis=0))
    assert np.all(steps <= np.asarray(VELOCITY_LIMITS_RAD_S) / 1000 + 1e-12)
    assert np.allclose(cmds[-1], 1.0)
    assert bridge.clamped > 0


def test_upsampling_is_linear_with_one_sample_of_latency():
    bridge = MasterSlaveBridge(np.zeros(7))
    bridge.push_reading(np.full(7, 0.002))
    first, second = bridge.next_command(), bridge.next_command()
    assert np.allclose(first, 0.001) and np.allclose(second, 0.002)


def test_joint_sliders_move_the_master_directly(session_and_sink):
    session, sink = session_and_sink
    q = session.world.home_q + 0.05
    session.master.set_joints(q)
    session.run(0.6)
    assert np.allclose(session.world.master_q(), q, atol=1e-3)
    assert np.allclose(session.world.slave_q(), q, atol=5e-3)
    with pytest.raises(TeleopError):
        session.master.set_joints(np.full(7, np.nan))


def test_action_labels_integrate_to_the_slave_motion(session_and_sink):
    session, sink = session_and_sink
    start = session.T_base_slave_tcp()
    target = start.copy()
    target[2, 3] -= 0.1
    session.set_target(target)
    session.run(1.0)
    actions = np.array([a for (a,) in sink.data["action"]])
    assert actions.shape[1] == 7 and set(np.unique(actions[:, 6])) <= {0.0, 1.0}
    # Labels stamped t_k describe the motion to t_{k+1}: they sum to the displacement so far.
    displacement = session.T_base_slave_tcp()[:3, 3] - start[:3, 3]
    covered = actions[:, :3].sum(axis=0)
    assert np.linalg.norm(covered - displacement) < 0.01
    assert covered[2] < -0.08


def test_ee_delta_round_trips():
    a = pose(0.4, 0.1, 0.3)
    b = pose(0.42, 0.08, 0.25)
    b[:3, :3] = b[:3, :3] @ np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    act = ee_delta_action(a, b, True)
    assert np.allclose(apply_ee_delta(a, act), b, atol=1e-9)
    assert act[6] == 1.0 and np.linalg.norm(act[3:6]) == pytest.approx(np.pi / 2)


def _frames_of(sensors_cls):
    from studio.teleop.scripted import expert_for

    world = World(WorldConfig("buried", seed=3))  # a thermal field: rendering reads the state
    sensors = sensors_cls(world)
    try:
        sink = MemorySink()
        session = TeleopSession(world, sink=sink, sensors=sensors)
        expert = expert_for(world, seed=3)
        for _ in range(400):
            if session.step_index % 2 == 0:
                session.set_target(*expert.trajectory.sample(session.step_index * 1e-3))
            session.step()
        session.finish()
        return sink
    finally:
        sensors.close()


def test_frames_rendered_on_the_render_thread_equal_inline_ones_with_their_own_stamps():
    from studio.sim.render_thread import RenderThread
    from studio.sim.sensors import SensorRig

    inline, threaded = _frames_of(SensorRig), _frames_of(RenderThread)
    assert threaded.t["frames"] == inline.t["frames"]
    assert len(inline.t["frames"]) == 12  # 30 Hz over 0.4 s, the last one drained by finish()
    assert threaded.t["tf"] == inline.t["tf"]
    moved = 0
    for (a,), (b,) in zip(inline.data["frames"], threaded.data["frames"], strict=True):
        assert a.keys() == b.keys()
        for view in a:
            assert np.array_equal(a[view], b[view]), view
    for (a,), (b,) in zip(inline.data["frames"][:-1], inline.data["frames"][1:], strict=False):
        moved += not np.array_equal(a["rgb"], b["rgb"])
    assert moved >= 5  # the arm moves: a frame from the wrong state would differ

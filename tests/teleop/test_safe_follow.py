"""The safety filter between master and slave: the operator drives the master through an
obstacle, and MuJoCo (the oracle, not the filter's model) finds the slave stopped at it; the
filter's work is recorded on /safety/filter at 10 Hz."""

from __future__ import annotations

import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from recorder import Recorder, topics  # noqa: E402
from recorder.reader import EpisodeReader  # noqa: E402
from studio.sim.clearance import Clearance  # noqa: E402
from studio.sim.scene import World, WorldConfig  # noqa: E402
from studio.teleop.episode import episode_meta  # noqa: E402
from studio.teleop.session import TeleopSession  # noqa: E402


def _push(session: TeleopSession, axis: int, m_per_10ms: float, steps: int, clearance) -> float:
    """Move the master's target along a base axis at 10 cm/s; the deepest real penetration."""
    T = session.master.T_base_target.copy()
    deepest = -np.inf
    for k in range(steps):
        if k % 10 == 0:
            T[axis, 3] += m_per_10ms
            session.set_target(T.copy())
        session.step()
        deepest = max(deepest, clearance.during_step(session.world.data).depth_m)
    return deepest


@pytest.mark.parametrize(
    ("axis", "what", "off_depth_m"),
    [(0, "wall_behind_ee", 0.02), (1, "mirror", 0.0)],  # virtual: passed through; solid: hit
)
def test_the_slave_stops_at_the_obstacle_the_master_passes_through(axis, what, off_depth_m):
    deepest = {}
    for on in (False, True):
        world = World(WorldConfig("mirror", seed=0, variant="mirror"))
        session = TeleopSession(world)
        session.set_filter(on)
        deepest[on] = _push(session, axis, 0.001, 2500, Clearance(world))
    assert deepest[False] > off_depth_m, f"without the filter the slave should reach {what}"
    assert deepest[True] <= 0.0, f"with the filter on the slave went {deepest[True]:.4f} m in"


def test_the_filters_work_is_recorded_at_the_policy_rate(tmp_path: Path):
    world = World(WorldConfig("mirror", seed=0, variant="mirror"))
    with Recorder.create(tmp_path / "ds") as rec:
        rec.begin_episode(episode_meta(world, operator="tester"))
        session = TeleopSession(world, sink=rec)
        session.set_filter(True)
        _push(session, 0, 0.001, 2000, Clearance(world))  # 2 s into the wall behind the tool
        interventions = session.follower.interventions
        path = rec.save_episode().path
    with EpisodeReader.open(tmp_path / "ds" / path) as r:
        records = list(r.iter_topic(topics.SAFETY_FILTER))
        commands = list(r.iter_topic(topics.SLAVE_JOINT_COMMANDS))
    assert len(records) == 19  # one per 100 ms after the first tick
    assert interventions > 0 and any(s.intervened for s in records)
    assert all(s.violation_steps == 0 for s in records)
    assert max(s.penetration_m for s in records) <= 1e-3
    assert any("wall_behind_ee" in c for s in records for c in s.active_constraints)
    # the recorded slave commands are the filtered ones: posed by MuJoCo's kinematics (not the
    # filter's), the tool stops short of the wall at x = 0.5 m and stays there
    d = mujoco.MjData(world.model)
    site = world.model.site(world.slave.tcp_site).id

    def x(q: np.ndarray) -> float:
        d.qpos[world._slave_qadr] = q
        mujoco.mj_kinematics(world.model, d)
        return float(d.site_xpos[site][0])

    xs = [x(c.position) for c in commands[::100]]
    assert max(xs) < 0.5 + 1e-3 and xs[-1] - xs[len(xs) // 2] < 2e-3


def test_switching_the_filter_off_hands_the_slave_back_to_the_master_joints():
    world = World(WorldConfig("mirror", seed=0, variant="mirror"))
    session = TeleopSession(world)
    session.set_filter(True)
    _push(session, 2, 0.0005, 300, Clearance(world))  # down a little, nothing in the way
    session.set_filter(False)
    assert session.follower is None
    for _ in range(400):
        session.step()
    q_master = world.master_q()
    np.testing.assert_allclose(session.bridge.q_cmd, q_master, atol=1e-6)

"""The simulated Panda pair: built from example-robot-data, 1 ms physics, impedance-controlled
slave that touches the world, kinematic master that never does."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from policy.safety import workcells as wc
from studio.errors import StudioError
from studio.sim import groups
from studio.sim.meshes import cache_root
from studio.sim.scene import TIMESTEP_S, World, WorldConfig


@pytest.fixture(scope="module")
def hot_cold() -> World:
    return World(WorldConfig("hot_cold", seed=0))


def test_physics_runs_at_1khz_with_two_arms(hot_cold):
    assert hot_cold.model.opt.timestep == TIMESTEP_S == 0.001
    names = [hot_cold.model.joint(i).name for i in range(hot_cold.model.njnt)]
    for arm in ("slave/", "master/"):
        assert all(f"{arm}panda_joint{i}" in names for i in range(1, 8))


def test_slave_tracks_its_joint_impedance_set_point_under_gravity(hot_cold):
    w = hot_cold
    w.reset()
    q_cmd = w.home_q + np.array([0.1, -0.1, 0.1, 0.1, -0.1, 0.1, 0.1])
    w.set_slave_command(q_cmd)
    w.step(1500)
    assert np.abs(w.slave_q() - q_cmd).max() < 2e-3
    assert np.abs(w.slave_qd()).max() < 1e-2


def test_master_is_kinematic_and_stays_where_the_operator_puts_it(hot_cold):
    w = hot_cold
    w.reset()
    q = w.home_q + 0.2
    w.set_master(q)
    w.step(500)
    assert np.allclose(w.master_q(), q)
    m = w.model
    master_geoms = [
        g for g in range(m.ngeom) if m.body(m.geom_bodyid[g]).name.startswith("master/")
    ]
    assert master_geoms and all(
        m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0 for g in master_geoms
    )


@pytest.mark.parametrize(
    ("scenario", "tool_geom"), [("buried", "slave/scoop_blade"), ("mirror", "slave/stick_rod")]
)
def test_swappable_end_effectors_collide_with_the_world(scenario, tool_geom):
    w = World(WorldConfig(scenario, seed=0))
    g = w.model.geom(tool_geom)
    assert g.contype[0] & groups.BIT_ROBOT and g.conaffinity[0] & groups.BIT_WORLD
    assert w.scenario.end_effector == wc.END_EFFECTOR[scenario]


def test_slave_stick_is_stopped_by_the_table():
    w = World(WorldConfig("mirror", seed=0, variant="single_box"))
    q = w.home_q.copy()
    q[1] += 1.0  # shoulder down: the set point lies below the table top
    w.set_slave_command(q)
    w.step(1500)
    tip_z = w.data.site("slave/tcp").xpos[2]
    assert tip_z > wc.TABLE_TOP_Z_M - 0.01
    assert any(
        {w.model.geom(c.geom1).name, w.model.geom(c.geom2).name} & {"table"}
        for c in w.data.contact[: w.data.ncon]
    )


def test_gripper_closes_on_a_bottle():
    w = World(WorldConfig("hot_cold", seed=0))
    w.step(1)
    assert w.has_fingers
    w.set_slave_command(w.home_q, gripper_closed=True)
    w.step(600)
    fingers = [w.data.joint(j).qpos[0] for j in w.slave.finger_joints]
    assert max(fingers) < 0.005


def test_visual_meshes_are_converted_into_a_cache_outside_the_repository():
    root = cache_root().resolve()
    assert any(root.glob("link0-*/parts.json"))
    repo = Path(__file__).resolve().parents[2]
    assert not root.is_relative_to(repo)  # nothing converted lands in (or is committed to) the repo


def test_unknown_lighting_is_refused_with_the_choices():
    with pytest.raises(StudioError, match=r"available: \['normal', 'dim'\]"):
        WorldConfig("hot_cold", lighting="night")


def test_snapshot_copies_state_without_sharing_memory(hot_cold):
    snap = hot_cold.snapshot()
    hot_cold.step(10)
    assert snap.time != hot_cold.data.time
    assert isinstance(snap, mujoco.MjData)


def test_touches_name_what_the_slave_touches_and_whether_the_filter_guards_it() -> None:
    """The live view's contact highlights: a bottle pushed into each finger is a touch; the
    prompted (hot) one is an object, the other one an obstacle the filter keeps the arm from."""
    import mujoco

    from studio.sim.clearance import Clearance

    world = World(WorldConfig("hot_cold", seed=5, prompt="Pick the hot water bottle"))
    m, d = world.model, world.data
    clearance = Clearance(world)
    mujoco.mj_forward(m, d)
    assert clearance.touches(d) == []  # the home pose touches nothing
    for bottle, finger in (
        ("hot_bottle", "panda_leftfinger"),
        ("cold_bottle", "panda_rightfinger"),
    ):
        adr = int(m.jnt_qposadr[m.body_jntadr[m.body(bottle).id]])
        d.qpos[adr : adr + 3] = d.xpos[m.body(f"slave/{finger}").id] + (0.0, 0.0, -0.05)
    mujoco.mj_forward(m, d)
    touches = clearance.touches(d)
    pairs = {(t.slave_geom.split("/")[-1].split("#")[0], t.other, t.obstacle) for t in touches}
    assert ("panda_leftfinger", "hot_bottle_body", False) in pairs, pairs
    assert ("panda_rightfinger", "cold_bottle", True) in pairs, pairs
    hand = d.xpos[m.body("slave/panda_hand").id]
    for t in touches:  # each point is where the two geoms meet: at the fingers
        assert np.linalg.norm(np.array(t.point) - hand) < 0.15, t

"""The safety filter on a real bench, without one: built from the bench file's `[workcell]`,
refused where its guarantee would not hold, and between the master and the slave's 1 kHz loop.

The closed-loop check's oracle is MuJoCo: the slave arm built by `studio.sim.robot` from its own
URDF parser (not pinocchio), the bench's obstacle as a MuJoCo geom, and `mj_geomDistance`
between them (not the filter's GJK).
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from policy.safety.filter import SafetyFilter
from policy.safety.panda import end_effector, panda_urdf_path
from policy.safety.workcells import HOME_Q
from studio.hardware import HardwareError
from studio.hardware.bench import parse
from studio.hardware.franka import SlaveLoop
from studio.hardware.safety import bench_filter, urdf_difference
from studio.sim.robot import add_panda
from studio.teleop.master import MasterFollower

TABLE = """
[[workcell.halfspace]]
name = "table"
normal = [0, 0, 1]
offset = 0.0
"""
# A block under the gripper's home TCP (0.45, 0, 0.32): its top 12 cm below the TCP.
BLOCK_CENTER, BLOCK_HALF = (0.45, 0.0, 0.15), (0.06, 0.08, 0.05)
BLOCK = f"""
[workcell]
end_effector = "gripper"
{TABLE}
[[workcell.box]]
name = "block"
center = {list(BLOCK_CENTER)}
half_size = {list(BLOCK_HALF)}
rpy_deg = [0, 0, 20]
"""


class State:
    def __init__(self, q: np.ndarray) -> None:
        self.q, self.dq = q, np.zeros(7)


def test_a_bench_workcell_gives_the_filter_the_benchs_obstacles():
    flt = bench_filter(parse(BLOCK))
    assert [p["name"] for p in flt.environment] == ["table", "block"]
    block = flt.environment[1]
    assert np.allclose(np.array(block["T_base_box"])[:3, 3], BLOCK_CENTER)
    # the same table and distractor as the hot/cold scenario's give the scenario's barriers, so
    # what tests/eval measures for the scenario on the physics holds for a bench described so
    distractor = """
[[workcell.cylinder]]
name = "distractor"
center = [0.34, 0.0, 0.13]
radius = 0.04
half_length = 0.13
"""
    bench = bench_filter(parse(f"[workcell]\nend_effector = 'gripper'\n{TABLE}{distractor}"))
    scenario = SafetyFilter.for_scenario("hot_cold", distractor_present=True)
    rng = np.random.default_rng(0)
    lo, hi = scenario.robot.q_min_rad, scenario.robot.q_max_rad
    for q in rng.uniform(lo, hi, size=(20, 7)):
        np.testing.assert_allclose(bench.barrier_values(q), scenario.barrier_values(q), atol=1e-9)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[arm]\nbackend = 'sim'\n", "has no [workcell]: the safety filter would know no obstacle"),
        ("[workcell]\nend_effector = 'gripper'\n", "workcell: no obstacle"),
        ("[workcell]\nend_effector = 'hand'\n" + TABLE, "workcell.end_effector = 'hand'"),
        (BLOCK.replace("half_size = [0.06", "half_size = [-0.06"), "workcell.box[0].half_size"),
        (BLOCK.replace('name = "block"', 'name = "table"'), "two obstacles are named 'table'"),
        (
            TABLE.replace("normal = [0, 0, 1]", "normal = [0, 0]").replace(
                "[[", "[workcell]\n[[", 1
            ),
            "workcell.halfspace[0].normal",
        ),
        (BLOCK + "colour = 'red'\n", "unknown key workcell.box[0].colour"),
    ],
)
def test_a_wrong_or_missing_workcell_is_one_line(text: str, message: str):
    with pytest.raises(HardwareError) as e:
        bench_filter(parse(text))
    assert message in str(e.value) and "\n" not in str(e.value)


def test_the_filter_refuses_a_robot_whose_urdf_differs_from_its_model(tmp_path: Path):
    urdf = panda_urdf_path().read_text()
    same = tmp_path / "same.urdf"
    same.write_text(urdf)
    assert urdf_difference(same) is None
    bench = parse(
        BLOCK.replace('end_effector = "gripper"', 'end_effector = "gripper"\nurdf = "same.urdf"'),
        tmp_path / "bench.toml",
    )
    assert bench_filter(bench).primitives  # relative to the bench file: accepted

    # joint 4 one centimetre further out, as a robot with another arm would be
    moved = tmp_path / "moved.urdf"
    i = urdf.index('name="panda_joint4"')
    j = urdf.index('xyz="0.0825 0 0"', i)
    moved.write_text(urdf[:j] + 'xyz="0.0925 0 0"' + urdf[j + len('xyz="0.0825 0 0"') :])
    bench = parse(
        BLOCK.replace('end_effector = "gripper"', f'end_effector = "gripper"\nurdf = "{moved}"')
    )
    with pytest.raises(HardwareError) as e:
        bench_filter(bench)
    assert "does not match the safety filter's model: panda_joint4's origin is 10.00 mm" in str(
        e.value
    )

    (tmp_path / "bad.urdf").write_text("<robot name='x'>")
    with pytest.raises(HardwareError, match="cannot read the robot's URDF"):
        urdf_difference(tmp_path / "bad.urdf")


def _oracle(ee_name: str) -> tuple[mujoco.MjModel, mujoco.MjData, list[int], int, np.ndarray]:
    """The slave arm and the block in MuJoCo: (model, data, robot geoms, block geom, qpos adr)."""
    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    add_panda(
        spec, prefix="slave/", pos=(0.0, 0.0, 0.0), end_effector=end_effector(ee_name), role="slave"
    )
    quat = np.zeros(4)  # the block's 20 deg about z, in MuJoCo's own conversion
    mujoco.mju_axisAngle2Quat(quat, np.array([0.0, 0.0, 1.0]), np.radians(20))
    spec.worldbody.add_geom(
        name="block", type=mujoco.mjtGeom.mjGEOM_BOX, size=BLOCK_HALF, pos=BLOCK_CENTER, quat=quat
    )
    m = spec.compile()
    d = mujoco.MjData(m)
    robot = [
        g
        for g in range(m.ngeom)
        if m.body(m.geom_bodyid[g]).name.startswith("slave/")
        and (m.geom_contype[g] or m.geom_conaffinity[g])
    ]
    adr = np.array([m.joint(f"slave/panda_joint{i}").qposadr[0] for i in range(1, 8)])
    return m, d, robot, m.geom("block").id, adr


def _deepest(oracle, q: np.ndarray) -> float:
    m, d, robot, block, adr = oracle
    d.qpos[adr] = q
    mujoco.mj_kinematics(m, d)
    fromto = np.zeros(6)
    return min(mujoco.mj_geomDistance(m, d, g, block, 0.05, fromto) for g in robot)


def _drive(loop: SlaveLoop, home: np.ndarray, oracle) -> tuple[float, int]:
    """The master (mink IK) goes 25 cm straight down (through the block) in 1 s, then 8 cm
    sideways; (the deepest the slave's 1 kHz commands put the arm into the block, commands)."""
    master = MasterFollower(end_effector("gripper"), home)
    T0 = master.T_base_tcp()
    deepest, commands = np.inf, 0
    for k in range(1500):
        T = T0.copy()
        T[2, 3] -= 0.25 * min(k / 500, 1.0)
        T[1, 3] += 0.08 * min(max(k - 600, 0) / 400, 1.0)
        master.set_target(T)
        assert loop.push_master(master.step())
        for _ in range(2):  # the 1 kHz callback between two 500 Hz readings
            q, _ = loop.command(State(home))
            deepest = min(deepest, _deepest(oracle, q))
            commands += 1
    return deepest, commands


def test_the_slave_loop_with_the_filter_never_puts_the_arm_into_the_block():
    home = np.array(HOME_Q["hot_cold"])
    oracle = _oracle("gripper")
    unfiltered, _ = _drive(SlaveLoop(home), home, oracle)
    assert unfiltered < -0.05  # the oracle sees the arm go through the block without the filter

    loop = SlaveLoop(home, safety=bench_filter(parse(BLOCK)))
    deepest, commands = _drive(loop, home, oracle)
    assert commands == 3000
    assert loop.reference is not None and loop.reference.interventions > 0
    assert deepest > -1e-3, f"the arm went {-deepest * 1e3:.2f} mm into the block"
    assert deepest < 0.02  # it did come up to the block: the filter was what stopped it

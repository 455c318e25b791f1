"""The slave Franka behind the session's slave seam, without a robot: a stand-in with
pylibfranka's method names (`read_once`, `start_joint_position_control`, `readOnce` /
`writeOnce`, `automatic_error_recovery`) whose joints go where each command puts them, driven by
the real `run_slave` (pylibfranka's own `JointPositions`) on its own thread. The session records
the robot's states, the bench's filter in the loop keeps the arm out of the bench's block (by
MuJoCo's distance on the robot's collision geometry, not the filter's model), a reflex is one
line, and the CLI refuses a slave with nothing behind its address or a workcell for another tool
in one line."""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from policy.safety.workcells import HOME_Q
from recorder import EpisodeReader, Recorder, topics
from studio.hardware.bench import parse
from studio.hardware.franka_slave import FrankaSlave
from studio.hardware.safety import bench_filter
from studio.sim.scene import World, WorldConfig
from studio.teleop.episode import episode_meta
from studio.teleop.session import TeleopSession

from .test_bench_safety import BLOCK, _deepest, _oracle

HOME = np.array(HOME_Q["hot_cold"])


@dataclass
class State:  # pylibfranka.RobotState has no Python constructor; the fields the slave reads
    q: np.ndarray
    dq: np.ndarray = field(default_factory=lambda: np.zeros(7))
    tau_J: np.ndarray = field(default_factory=lambda: np.zeros(7))  # noqa: N815 - libfranka
    q_d: np.ndarray = field(default_factory=lambda: np.zeros(7))


class Arm:
    """An arm whose joints follow each 1 ms command exactly; `reflex_after` cycles, a reflex."""

    def __init__(self, reflex_after: int | None = None) -> None:
        self.q, self.cycles, self.reflex_after = HOME.copy(), 0, reflex_after
        self.recovered = False
        self.states: list[np.ndarray] = []  # every state read, as the robot measured it
        self.lock = threading.Lock()

    def read_once(self) -> State:
        return State(self.q.copy(), q_d=self.q.copy())

    def set_joint_impedance(self, stiffness: list[float]) -> None:
        assert len(stiffness) == 7

    def start_joint_position_control(self, mode: object) -> Arm:
        return self

    def readOnce(self) -> tuple[State, float]:  # noqa: N802 - libfranka's name
        time.sleep(0.001)  # the 1 kHz cycle
        self.cycles += 1
        if self.reflex_after is not None and self.cycles > self.reflex_after:
            raise RuntimeError("libfranka: Move command aborted: motion aborted by reflex!\nmore")
        with self.lock:
            self.states.append(self.q.copy())
        return State(self.q.copy(), q_d=self.q.copy()), 0.001

    def writeOnce(self, cmd: object) -> None:  # noqa: N802
        self.q = np.asarray(cmd.q, dtype=float)  # type: ignore[attr-defined]

    def automatic_error_recovery(self) -> None:
        self.recovered = True


def _until(check, timeout_s: float = 10.0) -> None:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout_s
    while not check():
        assert time.monotonic() < deadline
        time.sleep(0.01)


def test_the_session_drives_the_real_slave_under_the_bench_filter_and_records_its_states(
    tmp_path: Path,
):
    arm = Arm()
    slave = FrankaSlave(arm, safety=bench_filter(parse(BLOCK))).start()
    world = World(WorldConfig("hot_cold", seed=0))
    try:
        with Recorder.create(tmp_path) as rec:
            rec.begin_episode(episode_meta(world, operator="test"))
            session = TeleopSession(world, sink=rec, slave=slave)
            np.testing.assert_allclose(session.master.q, HOME)  # the master starts at the arm
            T0 = session.master.T_base_tcp()
            for k in range(1500):  # the master goes 25 cm down, through the block, in 1 s
                T = T0.copy()
                T[2, 3] -= 0.25 * min(k / 1000, 1.0)
                session.set_target(T)
                session.step()
                if k % 2 == 0:
                    time.sleep(0.002)  # the session's real-time pace, roughly
            rec.save_episode()
    finally:
        slave.stop()
    assert slave.error is None and not slave.running and arm.cycles > 500
    with EpisodeReader.open(next(tmp_path.glob("*.mcap"))) as ep:
        states = [np.asarray(m.position[:7]) for m in ep.iter_topic(topics.SLAVE_JOINT_STATES)]
    assert len(states) == 1500
    with arm.lock:
        measured = np.array(arm.states)
    # every recorded state is one the robot measured (its own, not the simulator's)
    gaps = [np.abs(measured - s).max(axis=1).min() for s in states[::50]]
    assert max(gaps) < 1e-12
    assert np.abs(states[-1] - HOME).max() > 0.05  # the arm did move
    oracle = _oracle("gripper")  # MuJoCo's distance on the simulator's Panda, not the filter's
    deepest = min(_deepest(oracle, q) for q in measured)
    assert deepest > -1e-3, f"the arm went {-deepest * 1e3:.2f} mm into the block"
    assert deepest < 0.03  # it came down to the block: the filter stopped it there


def test_a_reflex_stops_the_slave_through_recovery_in_one_line_and_the_session_goes_on():
    arm = Arm(reflex_after=200)
    slave = FrankaSlave(arm, safety=bench_filter(parse(BLOCK))).start()
    world = World(WorldConfig("hot_cold", seed=0))
    session = TeleopSession(world, slave=slave)
    _until(lambda: slave.error is not None)
    assert arm.recovered
    assert (
        slave.error
        == "the slave stopped: libfranka: Move command aborted: motion aborted by reflex!"
    )
    for _ in range(20):
        session.step()  # the session goes on; nothing reaches the arm any more
    assert not slave.running


def _studio_with_bench(text: str, tmp_path: Path) -> subprocess.CompletedProcess[str]:
    bench = tmp_path / "bench.toml"
    bench.write_text(text)
    cmd = [sys.executable, "-m", "studio.cli", "studio", "--bench", str(bench)]
    return subprocess.run(
        [*cmd, "--data", str(tmp_path), "--scenario", "hot_cold"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip


@pytest.mark.parametrize(
    ("workcell", "message"),
    [
        (BLOCK, "the Franka at 192.0.2.1"),  # TEST-NET: nothing answers there
        (BLOCK.replace('"gripper"', '"scoop"'), "the bench's [workcell] is for the scoop"),
    ],
)
def test_the_cli_refuses_a_slave_it_cannot_drive_in_one_line(workcell, message, tmp_path):
    arm = "[arm]\nbackend = 'franka'\nip = '192.0.2.1'\nconnect_timeout_s = 1\n"
    out = _studio_with_bench(arm + workcell, tmp_path)
    assert out.returncode == 2 and out.stderr.strip().count("\n") == 0, out.stderr
    assert message in out.stderr and "Safe-Night Studio on" not in out.stdout

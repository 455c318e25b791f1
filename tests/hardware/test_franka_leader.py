"""The master Franka's reader and the Franka Hand without the devices: stand-ins with
pylibfranka's method names (`Robot.read_once`, `Gripper.grasp / move / read_once`), and
libfranka's own gripper connect against an address with nothing behind it."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np
import pytest

from recorder import EpisodeReader, Recorder, topics
from studio.app.physics import PhysicsThread
from studio.app.recording import LiveRecording
from studio.app.state import StudioState
from studio.hardware import HardwareError
from studio.hardware.franka import SlaveLoop
from studio.hardware.franka_leader import (
    HAND_OPEN_M,
    FrankaHand,
    FrankaLeader,
    LeaderReader,
    connect_hand,
)
from studio.sim.scene import World, WorldConfig
from studio.teleop.episode import episode_meta
from studio.teleop.master import VELOCITY_LIMITS_RAD_S
from studio.teleop.session import TeleopSession

HOME = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])


@dataclass
class State:
    q: np.ndarray


class GuidedArm:
    """A master moved by hand: each `read_once` returns the next pose of a slow sweep of J1;
    after `fail_after` readings the link is gone."""

    def __init__(self, fail_after: int | None = None, bad_at: int | None = None) -> None:
        self.n, self.fail_after, self.bad_at = 0, fail_after, bad_at

    def read_once(self) -> State:
        self.n += 1
        if self.fail_after is not None and self.n > self.fail_after:
            raise RuntimeError("libfranka: Network exception: connection lost\nmore detail")
        q = HOME.copy()
        q[0] = 1e-4 * self.n
        if self.n == self.bad_at:
            q[3] = np.nan
        return State(q)


def _until(check, timeout_s: float = 10.0) -> None:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout_s
    while not check():
        assert time.monotonic() < deadline
        time.sleep(0.01)


def test_the_master_is_read_in_order_and_drives_the_slave_loop_from_its_joints():
    loop, seen = SlaveLoop(HOME), []

    def on_reading(t_ns: int, q: np.ndarray) -> None:
        seen.append((t_ns, q[0]))
        loop.push_master(q)

    reader = LeaderReader(GuidedArm(bad_at=3), on_reading, rate_hz=2000).start()
    _until(lambda: len(seen) >= 20)
    stats = reader.stop()
    assert not reader.running and reader.error is None
    times, j1 = zip(*seen, strict=True)
    assert list(times) == sorted(times) and list(j1) == sorted(j1)  # in order, as read
    assert 3e-4 not in j1 and stats.readings == len(seen)  # the NaN state was refused
    q, _ = loop.command(State(HOME))  # the slave's next command moves toward the master
    assert 0.0 < q[0] <= j1[-1]


def test_a_lost_master_link_ends_the_reader_with_one_line():
    reader = LeaderReader(GuidedArm(fail_after=5), lambda t, q: None, rate_hz=2000).start()
    _until(lambda: not reader.running)
    assert reader.stats.readings == 5
    assert (
        reader.error
        == "the master stopped answering: libfranka: Network exception: connection lost"
    )


def test_a_rate_that_is_not_positive_is_refused():
    with pytest.raises(HardwareError, match="must be positive, got 0"):
        LeaderReader(GuidedArm(), lambda t, q: None, rate_hz=0)


def test_a_real_master_drives_the_simulated_slave_and_its_readings_are_recorded(tmp_path):
    """The guided master behind the session's leader seam: the simulated slave goes from its own
    home to where the master is within its velocity limits (never in a jump) and follows it;
    the simulated master shows the real one; /master/joint_states are its readings."""
    leader = FrankaLeader(GuidedArm(), rate_hz=500).start()
    try:
        world = World(WorldConfig("mirror", seed=0))
        gap = np.abs(world.home_q - HOME).max()
        assert gap > 0.05  # the master is away from the slave's home
        with Recorder.create(tmp_path / "ds") as rec:
            rec.begin_episode(episode_meta(world, operator="tester"))
            session = TeleopSession(world, sink=rec, leader=leader)
            session.run(1.0, paced=True)  # the master is read at 500 Hz of wall time
            path = rec.save_episode().path
        last = leader.step()
    finally:
        leader.stop()
    assert 0.03 < last[0] < 0.08  # J1 swept 1e-4 rad a reading, for about a second
    np.testing.assert_allclose(world.slave_q(), last, atol=0.01)
    np.testing.assert_allclose(world.master_q(), last, atol=1e-3)
    with EpisodeReader.open(path) as r:
        master = np.array([m.position for m in r.iter_topic(topics.MASTER_JOINT_STATES)])
        commands = np.array([m.position for m in r.iter_topic(topics.SLAVE_JOINT_COMMANDS)])
    np.testing.assert_allclose(commands[0], world.home_q, atol=0.003)  # from the slave's home
    step = np.abs(np.diff(commands, axis=0)).max(axis=0)
    assert np.all(step <= np.array(VELOCITY_LIMITS_RAD_S) / 1000 + 1e-9)  # never a jump
    assert len(master) == 500
    np.testing.assert_allclose(master[:, 1:], np.tile(HOME[1:], (500, 1)))
    n = master[:, 0] / 1e-4  # every recorded J1 is one of the master's readings, in order
    np.testing.assert_allclose(n, np.round(n), atol=1e-6)
    assert np.all(np.diff(master[:, 0]) >= 0)


def test_the_pages_inputs_do_not_move_a_real_master(tmp_path):
    leader = FrankaLeader(GuidedArm(), rate_hz=500).start()
    state = StudioState()
    rec = LiveRecording(Recorder.create(tmp_path / "episodes"), lambda what, msg: None)
    ph = PhysicsThread(state, WorldConfig("mirror", seed=0), rec, leader)
    target = ph.session.master.T_base_target.copy()
    ph.start()
    try:
        state.request_jog(np.array([0.05, 0.0, 0.0]))
        state.request_joints(HOME + 0.3)
        notice = state.notices.get(timeout=10)
        assert notice.title == "Master moved by hand"
        np.testing.assert_allclose(ph.session.master.T_base_target, target)
    finally:
        state.stop.set()
        ph.join(timeout=30)
        leader.stop()
    assert abs(ph.world.slave_q()[3] - HOME[3]) < 0.01  # the slave went on following the master


def test_a_lost_master_is_said_in_the_page_and_the_slave_holds(tmp_path):
    leader = FrankaLeader(GuidedArm(fail_after=100), rate_hz=500).start()
    state = StudioState()
    rec = LiveRecording(Recorder.create(tmp_path / "episodes"), lambda what, msg: None)
    ph = PhysicsThread(state, WorldConfig("mirror", seed=0), rec, leader)
    ph.start()
    try:
        notice = state.notices.get(timeout=10)
        assert notice.title == "Master lost" and "connection lost" in notice.body
        assert ph.is_alive()  # the studio goes on
    finally:
        state.stop.set()
        ph.join(timeout=30)
        leader.stop()
    np.testing.assert_allclose(leader.step()[0], 100 * 1e-4)  # its last reading, held


def test_a_master_that_never_answers_is_one_line():
    class Silent:
        def read_once(self) -> State:
            raise RuntimeError("libfranka: Network exception: timeout")

    with pytest.raises(HardwareError, match="the master stopped answering: libfranka: Network"):
        FrankaLeader(Silent()).start(timeout_s=1.0)


class Hand:
    """pylibfranka.Gripper's calls, each taking `busy_s` as the fingers move."""

    def __init__(self, busy_s: float = 0.05, fail: bool = False) -> None:
        self.calls: list[tuple] = []
        self.width, self.busy_s, self.fail = HAND_OPEN_M, busy_s, fail
        self.lock = threading.Lock()

    def grasp(self, width, speed, force, epsilon_inner=0.005, epsilon_outer=0.005):  # type: ignore[no-untyped-def]
        self.calls.append(("grasp", width, speed, force, epsilon_inner, epsilon_outer))
        time.sleep(self.busy_s)
        if self.fail:
            raise RuntimeError("libfranka gripper: command failed")
        self.width = 0.03  # a bottle's neck between the fingers
        return True

    def move(self, width, speed):  # type: ignore[no-untyped-def]
        self.calls.append(("move", width, speed))
        time.sleep(self.busy_s)
        self.width = width
        return True

    def read_once(self) -> State:
        return type("GripperState", (), {"width": self.width})()  # type: ignore[return-value]


def test_the_hand_grasps_whatever_is_between_the_fingers_and_opens_fully():
    gripper = Hand()
    hand = FrankaHand(gripper)
    try:
        hand.set_closed(True)
        assert hand.wait_idle()
        assert gripper.calls == [("grasp", 0.0, 0.1, 20.0, HAND_OPEN_M, HAND_OPEN_M)]
        assert hand.width_m() == pytest.approx(0.03)
        hand.set_closed(False)
        assert hand.wait_idle() and gripper.calls[-1] == ("move", HAND_OPEN_M, 0.1)
    finally:
        hand.close()


def test_commands_while_the_fingers_move_keep_only_the_newest():
    gripper = Hand(busy_s=0.3)
    hand = FrankaHand(gripper)
    try:
        hand.set_closed(True)
        _until(lambda: len(gripper.calls) == 1)  # the grasp is under way
        for closed in (False, True, False):  # a person toggling while it moves
            hand.set_closed(closed)
        assert hand.wait_idle()
        assert [c[0] for c in gripper.calls] == ["grasp", "move"]
    finally:
        hand.close()


def test_a_failed_grasp_is_logged_and_the_hand_goes_on(caplog):
    gripper = Hand(fail=True)
    hand = FrankaHand(gripper)
    try:
        hand.set_closed(True)
        assert hand.wait_idle()
        assert "the hand's grasp failed: libfranka gripper: command failed" in caplog.text
        gripper.fail = False
        hand.set_closed(False)
        assert hand.wait_idle() and gripper.calls[-1][0] == "move"
    finally:
        hand.close()


def test_no_hand_at_the_address_is_one_line_within_the_timeout():
    t0 = time.monotonic()
    with pytest.raises(HardwareError, match="the Franka Hand at 192.0.2.1") as e:
        connect_hand("192.0.2.1", timeout_s=2.0)  # TEST-NET-1: nothing answers
    assert time.monotonic() - t0 < 4.0
    assert "\n" not in str(e.value)

"""The Franka backend without a robot: the 1 kHz loop's logic on RobotState-shaped inputs, and
libfranka's own connect against addresses with no robot behind them."""

from __future__ import annotations

import subprocess
import sys
import time
from dataclasses import dataclass

import numpy as np
import pytest

from studio.hardware import HardwareError
from studio.hardware.franka import SlaveLoop, connect
from studio.teleop.master import VELOCITY_LIMITS_RAD_S

HOME = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])


@dataclass
class State:  # pylibfranka.RobotState has no Python constructor; these are the fields read
    q: np.ndarray
    dq: np.ndarray


def test_taking_control_starts_from_the_measured_joints_without_a_jump():
    measured = HOME + 0.01
    loop = SlaveLoop(measured)
    q, finished = loop.command(State(measured, np.zeros(7)))
    assert not finished
    np.testing.assert_array_equal(q, measured)  # no reading yet: hold where the arm is


def test_the_slave_follows_the_master_within_its_velocity_limits():
    loop = SlaveLoop(HOME)
    target = HOME + np.array([0.3, -0.2, 0.1, 0.4, -0.3, 0.2, 0.5])  # a teleported master
    prev, steps = HOME.copy(), []
    for k in range(2000):
        if k % 2 == 0:
            loop.push_master(target)
        q, _ = loop.command(State(prev, np.zeros(7)))
        steps.append(np.abs(q - prev))
        prev = q
    assert np.all(np.max(steps, axis=0) <= np.asarray(VELOCITY_LIMITS_RAD_S) / 1000.0 + 1e-12)
    np.testing.assert_allclose(prev, target, atol=1e-9)
    assert loop.stats.clamped > 0 and loop.stats.cycles == 2000


def test_garbage_readings_are_refused_and_the_slave_holds():
    loop = SlaveLoop(HOME)
    for bad in ([np.nan] * 7, [0.0] * 6, [np.inf] + [0.0] * 6):
        assert not loop.push_master(bad)
    q, _ = loop.command(State(HOME, np.zeros(7)))
    np.testing.assert_array_equal(q, HOME)
    with pytest.raises(HardwareError, match="7 finite numbers"):
        SlaveLoop([0.0] * 7 + [1.0])


def test_a_stale_master_is_counted_and_held():
    loop = SlaveLoop(HOME, stale_after=10)
    loop.push_master(HOME + 0.001)
    for _ in range(50):
        q, _ = loop.command(State(HOME, np.zeros(7)))
    assert loop.stats.stale == 1
    np.testing.assert_allclose(q, HOME + 0.001)


def test_stop_is_handed_to_libfranka_as_motion_finished():
    loop = SlaveLoop(HOME)
    loop.stop_requested = True
    assert loop.command(State(HOME, np.zeros(7)))[1]


@pytest.mark.parametrize("ip", ["127.0.0.1", "192.0.2.1"])  # nothing listening; TEST-NET-1
def test_no_robot_at_the_address_is_one_line_within_the_timeout(ip):
    t0 = time.monotonic()
    with pytest.raises(HardwareError, match=f"Franka at {ip}") as e:
        connect(ip, timeout_s=3.0, realtime=False)
    assert time.monotonic() - t0 < 5.0
    assert "\n" not in str(e.value)


def test_the_connect_error_reaches_the_command_line_as_one_line():
    code = (
        "import sys\nfrom studio.hardware.franka import connect\n"
        "try:\n    connect('127.0.0.1', timeout_s=3.0, realtime=False)\n"
        "except Exception as e:\n    print(e, file=sys.stderr); sys.exit(2)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert out.stderr.strip().count("\n") == 0 and "cannot connect to the Franka" in out.stderr

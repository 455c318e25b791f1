"""The master's IK rests once it has reached an unchanged target (an idle bench costs no IK
solves), where solving on would have kept it, and a new target wakes it."""

from __future__ import annotations

import numpy as np

from policy.safety import workcells as wc
from policy.safety.panda import END_EFFECTORS
from studio.teleop.master import MasterFollower


def test_a_master_at_rest_on_its_target_stops_solving_and_a_new_target_wakes_it():
    home = np.asarray(wc.HOME_Q["hot_cold"], dtype=float)
    m = MasterFollower(END_EFFECTORS["gripper"], home)
    oracle = MasterFollower(END_EFFECTORS["gripper"], home)  # solves on every tick
    m.timings, oracle.timings = [], []  # one entry per IK solve
    T = m.T_base_tcp()
    T[:3, 3] += (0.03, -0.02, 0.01)
    m.set_target(T)
    oracle.set_target(T)
    for _ in range(8000):  # 16 s of 500 Hz ticks: the posture task's drift has died out
        m.step()
    solved = len(m.timings)
    assert solved < 8000  # it came to rest and stopped solving
    for _ in range(500):
        m.set_target(T)  # the same target each tick, as the page sends it, keeps it at rest
        m.step()
    assert len(m.timings) == solved
    for _ in range(8500):
        oracle._settled = False
        oracle.step()
    np.testing.assert_allclose(m.q, oracle.q, atol=5e-5)  # the drift left unsolved: ~2e-5 rad
    np.testing.assert_allclose(m.T_base_tcp()[:3, 3], T[:3, 3], atol=1e-3)

    T[2, 3] += 0.02
    m.set_target(T)
    m.step()
    assert len(m.timings) == solved + 1  # a new target: solving again

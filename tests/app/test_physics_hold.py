"""The live bench holds while the 3D view shows something else, and never mid-recording; the
clutch lets go of the master's target and takes it back where the master is.

The real physics thread (MuJoCo, mink master, 1 kHz paced) and a real recorder; the cameras a
recording needs come from a real `SensorRig` (the sensor thread's job in the studio).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from recorder import Dataset, Recorder, RecorderConfig
from studio.app.physics import PhysicsThread
from studio.app.recording import LiveRecording
from studio.app.state import StudioState
from studio.sim.scene import WorldConfig
from studio.sim.sensors import SensorRig


def until(cond: Callable[[], bool], timeout_s: float = 20.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < deadline, "condition not met in time"
        time.sleep(0.01)


@pytest.fixture
def bench(tmp_path: Path) -> Iterator[tuple[StudioState, PhysicsThread, list[str]]]:
    saved: list[str] = []
    state = StudioState()
    rec = LiveRecording(
        Recorder.create(tmp_path / "episodes", config=RecorderConfig()),
        lambda what, msg: saved.append(what),
    )
    ph = PhysicsThread(state, WorldConfig("mirror", seed=0), rec)
    rig = SensorRig(ph.world)
    ph.cameras = rig.cameras()
    rig.close()
    ph.start()
    yield state, ph, saved
    state.stop.set()
    ph.join(timeout=30)
    rec.close()


def steps(state: StudioState, ph: PhysicsThread) -> int:
    with state.lock:
        return ph.session.step_index


def test_the_bench_holds_while_hidden_and_resumes_paced(bench) -> None:
    state, ph, _ = bench
    until(lambda: steps(state, ph) > 100)
    state.bench_hidden.set()
    until(ph.held.is_set)
    held_at = steps(state, ph)
    time.sleep(0.5)
    assert steps(state, ph) == held_at  # no step while hidden
    until(lambda: state.get_status().held)
    assert state.get_status().slave_hz == 0.0
    state.bench_hidden.clear()
    until(lambda: not ph.held.is_set())
    t0 = time.perf_counter()
    time.sleep(0.5)
    advanced = steps(state, ph) - held_at
    elapsed_ms = (time.perf_counter() - t0) * 1000
    # paced to the wall from the moment it resumed: no sprint to make up the 0.5 s it held
    assert 0 < advanced <= elapsed_ms + 60
    until(lambda: not state.get_status().held)


def test_a_recording_keeps_the_bench_running_when_hidden(bench, tmp_path: Path) -> None:
    state, ph, saved = bench
    state.request_record("start", operator="tester")
    until(lambda: ph.recording.sink is not None)
    state.bench_hidden.set()  # the user opens the Replay tab mid-recording
    at = steps(state, ph)
    time.sleep(0.5)
    assert steps(state, ph) > at + 100 and not ph.held.is_set()
    state.request_record("stop")
    until(lambda: saved == ["saved"])
    until(ph.held.is_set)  # recording over, still hidden: now it holds
    with Dataset.open(tmp_path / "episodes") as ds:
        rows, _ = ds.episodes()
    assert [r.operator for r in rows] == ["tester"]
    m = rows[0].messages
    assert m["/slave/joint_commands"] == 2 * m["/master/joint_states"]
    assert m["/slave/joint_commands"] > 100  # the steps taken while hidden were recorded


def test_the_status_gives_the_nearest_obstacle_as_mujoco_measures_it(bench) -> None:
    """The status bar's distance (the filter's model) against MuJoCo's `mj_geomDistance` over
    the slave's collision geoms and the scene's obstacles, and the virtual wall as a plane."""
    import mujoco

    from studio.sim.clearance import Clearance

    state, ph, _ = bench
    until(lambda: state.get_status().nearest_pair != "")
    with state.lock:
        world = ph.world
        m, d = world.model, world.data
        c = Clearance(world)
        nearest = min(
            mujoco.mj_geomDistance(m, d, int(a), int(b), 0.5, None)
            for a in c.slave_geoms
            for b in c.obstacle_of
        )
        if c.planes:
            nearest = min(nearest, -c.at_configuration(d, world.slave_q()).depth_m)
    status = state.get_status()
    assert status.nearest_obstacle_m == pytest.approx(nearest, abs=2e-3)
    assert "wall_behind_ee" in status.nearest_pair  # Scenario III at home: the wall, 4 cm


def test_an_open_clutch_ignores_the_inputs_and_engaging_does_not_move_the_arm(bench) -> None:
    state, ph, _ = bench

    def target() -> np.ndarray:
        with state.lock:
            return ph.session.master.T_base_target.copy()

    state.request_clutch(False)
    until(lambda: not state.get_status().clutch_engaged)
    held = target()
    state.request_jog(np.array([0.0, 0.0, 0.05]), np.array([0.0, 0.0, 0.3]))
    dragged = held.copy()
    dragged[0, 3] += 0.05
    state.request_target(dragged)  # a gizmo drag
    time.sleep(0.2)
    np.testing.assert_array_equal(target(), held)  # neither the keys nor the gizmo moved it
    notices = []
    while not state.notices.empty():
        notices.append(state.notices.get_nowait().title)
    assert "Clutch open" in notices
    state.toggle_clutch()  # engaged again: the target is where the master is
    until(lambda: state.get_status().clutch_engaged)
    with state.lock:
        np.testing.assert_allclose(
            ph.session.master.T_base_target, ph.session.master.T_base_tcp(), atol=1e-9
        )
    state.request_jog(np.array([0.0, 0.0, 0.02]))
    until(lambda: target()[2, 3] > held[2, 3] + 0.015)  # and the keys move it again

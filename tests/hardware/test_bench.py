"""A bench file puts real (here: synthetic, through the real SDKs) cameras where the simulator's
stood: the studio's physics and sensor threads record an episode whose views, raw images and
calibrations are the bench's, on the standard topics. And a wrong bench file is one line."""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from recorder import Dataset, Recorder, RecorderConfig, topics
from recorder.reader import EpisodeReader
from studio.app.physics import PhysicsThread
from studio.app.recording import LiveRecording
from studio.app.state import StudioState
from studio.app.streaming import SensorThread
from studio.hardware import HardwareError
from studio.hardware.bench import load, parse
from studio.hardware.camera_rig import rig_factory, square_K
from studio.hardware.synthetic import AMBIENT_C, HOT_C
from studio.sim.scene import WorldConfig

BENCH = """
[arm]
backend = "sim"

[cameras.rgbd]
backend = "realsense-synthetic"
width = 320
height = 240
fps = 30

[cameras.thermal]
backend = "tc001-synthetic"
fps = 25
"""


def until(cond: Callable[[], bool], timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < deadline, "condition not met in time"
        time.sleep(0.02)


def test_the_studio_records_the_bench_cameras_on_the_standard_topics(tmp_path: Path):
    bench = parse(BENCH)
    saved: list[str] = []
    state = StudioState()
    rec = LiveRecording(
        Recorder.create(tmp_path / "episodes", config=RecorderConfig()),
        lambda what, msg: saved.append(what),
    )
    ph = PhysicsThread(state, WorldConfig("hot_cold", seed=0), rec)
    sensors = SensorThread(state, ph, rec, [], rig_factory=rig_factory(bench))
    ph.start()
    sensors.start()
    try:
        until(lambda: ph.cameras is not None and sensors.frames_rendered > 3)
        state.request_record("start", operator="bench")
        until(lambda: ph.recording.sink is not None)
        time.sleep(1.5)
        state.request_record("stop")
        until(lambda: saved == ["saved"])
    finally:
        state.stop.set()
        sensors.join(timeout=30)
        ph.join(timeout=30)
        rec.close()
    with Dataset.open(tmp_path / "episodes") as ds:
        rows, _ = ds.episodes()
    (row,) = rows
    with EpisodeReader.open(tmp_path / "episodes" / row.path) as r:
        for t in (topics.SLAVE_JOINT_STATES, topics.MASTER_JOINT_STATES, topics.ACTION):
            assert t in r.topics
        rgb = [s.image for s in r.iter_topic(topics.CAMERA_RGB)]
        depth = [s.values for s in r.iter_topic(topics.DEPTH_METERS)]
        temps = [s.values for s in r.iter_topic(topics.THERMAL_TEMPERATURE)]
        (cal,) = list(r.iter_topic(topics.CALIBRATION_RGBD))
    assert len(rgb) >= 20 and len(depth) == len(rgb) and len(temps) == len(rgb)
    img = rgb[-1].astype(float)
    # the synthetic scene, not the simulator's render: red rises left to right, green top to
    # bottom, blue is 40 (away from the moving white bar)
    assert img.shape == (224, 224, 3)
    assert img[:, -20:, 0].mean() - img[:, :20, 0].mean() > 100
    assert img[-20:, :, 1].mean() - img[:20, :, 1].mean() > 100
    assert np.median(img[..., 2]) == pytest.approx(40, abs=3)
    read = depth[-1][depth[-1] > 0]
    assert (
        read.size > 0.9 * depth[-1].size and read.min() >= 0.6 and read.max() <= 1.93
    )  # the pattern: 0.6 m + slope
    t = temps[-1]
    assert np.isclose(t, AMBIENT_C, atol=0.1).mean() > 0.5 and np.isclose(t, HOT_C, atol=0.1).any()
    # the calibration follows the square crop of the device's own intrinsics
    fx = 0.9 * 320
    K = square_K(np.array([[fx, 0, 159.5], [0, fx, 119.5], [0, 0, 1]]), 320, 240, 224)
    np.testing.assert_allclose(cal.K, K, atol=1e-6)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[arm]\nbackend = 'franka'\n", "arm.ip = None; accepted: the slave Franka's"),
        ("[arm]\nbackend = 'franka'\nip = '172.16.0.2'\n", "'franka' needs a [workcell]"),
        ("[arm]\nhand = 1\n", "arm.hand = 1; accepted: true or false"),
        ("[arm]\nbackend = 'ur5'\n", "arm.backend = 'ur5'; accepted: sim, franka"),
        ("[master]\nbackend = 'franka'\n", "master.ip = None; accepted: the master Franka's"),
        ("[master]\nbackend = 'gello'\n", "master.backend = 'gello'; accepted: sim, franka"),
        ("[master]\nrate = 500\n", "unknown key master.rate"),
        ("[master]\nrate_hz = 5\n", "master.rate_hz = 5"),
        ("master = 3\n", "accepted: a [master] table"),
        ("[cameras.rgbd]\nbackend = 'kinect'\n", "accepted: sim, realsense, realsense-synthetic"),
        ("[cameras.rgbd]\nwidht = 640\n", "unknown key cameras.rgbd.widht"),
        ("[cameras.rgbd]\nfps = 0\n", "cameras.rgbd.fps = 0"),
        ("[cameras.thermal]\nT_world_camera = [[1, 0], [0, 1]]\n", "4x4 rigid transform"),
        ("[cameras\n", "not valid TOML"),
    ],
)
def test_a_wrong_bench_file_is_one_line(text: str, message: str):
    with pytest.raises(HardwareError) as e:
        parse(text)
    assert message in str(e.value) and "\n" not in str(e.value)


def _studio_with_bench(text: str, tmp_path: Path) -> subprocess.CompletedProcess[str]:
    """`safenight studio --bench FILE` in a process of its own, FILE holding `text`."""
    bench = tmp_path / "bench.toml"
    bench.write_text(text)
    cmd = [sys.executable, "-m", "studio.cli", "studio", "--bench", str(bench)]
    return subprocess.run(
        [*cmd, "--data", str(tmp_path)], capture_output=True, text=True, timeout=120
    )


def test_the_cli_refuses_a_wrong_bench_with_exit_code_2(tmp_path: Path):
    out = _studio_with_bench("[cameras.thermal]\nbackend = 'flir'\n", tmp_path)
    assert out.returncode == 2
    assert out.stderr.strip().count("\n") == 0 and "cameras.thermal.backend = 'flir'" in out.stderr
    with pytest.raises(HardwareError, match="cannot read the bench file"):
        load(tmp_path / "missing.toml")


def test_a_master_franka_with_nothing_behind_its_address_stops_the_studio_in_one_line(
    tmp_path: Path,
):
    bench = "[master]\nbackend = 'franka'\nip = '192.0.2.1'\nconnect_timeout_s = 1\n"
    out = _studio_with_bench(bench, tmp_path)
    assert out.returncode == 2 and out.stderr.strip().count("\n") == 0
    assert "the Franka at 192.0.2.1" in out.stderr and "Safe-Night Studio on" not in out.stdout


def test_a_missing_bench_camera_falls_back_to_the_simulator_and_says_so(tmp_path: Path):
    bench = parse("[cameras.thermal]\nbackend = 'tc001'\ndevice = '/dev/video57'\n")
    state = StudioState()
    rec = LiveRecording(Recorder.create(tmp_path / "episodes"), lambda what, msg: None)
    ph = PhysicsThread(state, WorldConfig("mirror", seed=0), rec)
    sensors = SensorThread(state, ph, rec, [], rig_factory=rig_factory(bench))
    ph.start()
    sensors.start()
    try:
        until(lambda: sensors.frames_rendered > 3)  # the panes go on, from the simulator
    finally:
        state.stop.set()
        sensors.join(timeout=30)
        ph.join(timeout=30)
        rec.close()
    notice = state.notices.get_nowait()
    assert (
        notice.title == "Bench cameras unavailable" and "no TC001 at '/dev/video57'" in notice.body
    )

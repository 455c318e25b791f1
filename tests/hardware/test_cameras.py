"""The camera backends against the real SDKs: a RealSense software device fed known frames
through librealsense (syncer, alignment, timestamps), TC001 frames built in the device's byte
layout, and both recorded and read back from the MCAP file."""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from recorder import Recorder, topics
from recorder.reader import EpisodeReader
from recorder.synthetic import example_meta
from studio.hardware import HardwareError, rig, tc001
from studio.hardware.realsense import RealSenseCamera
from studio.hardware.synthetic import SyntheticRealSense

W, H, FPS = 64, 48, 30


def _scene(i: int) -> tuple[np.ndarray, np.ndarray]:
    v, u = np.mgrid[0:H, 0:W]
    depth_mm = 600 + 10 * u + 3 * v + i  # a slanted plane, 0.6-1.4 m
    rgb = np.stack([u * 4, v * 5, np.full_like(u, 17 * i % 256)], axis=-1)
    return depth_mm, rgb


def test_realsense_frames_come_through_the_sdk_aligned_and_on_the_host_clock(tmp_path: Path):
    sw = SyntheticRealSense(W, H, FPS)  # a pyrealsense2.software_device, fed here by hand
    cam = RealSenseCamera(sw.device, width=W, height=H, fps=FPS, timeout_s=2.0)
    np.testing.assert_allclose(cam.K, [[57.6, 0, 31.5], [0, 57.6, 23.5], [0, 0, 1]], rtol=1e-6)
    t0_ms = time.time() * 1000.0
    stamps = [t0_ms + 1000.0 / FPS * i for i in range(12)]

    def feed() -> None:
        for i, t in enumerate(stamps):
            sw.push(i, t, *_scene(i))
            time.sleep(1.0 / FPS)

    got = []
    with Recorder.create(tmp_path / "ds") as rec, cam:
        feeder = threading.Thread(target=feed)
        feeder.start()
        origin_ns = int(stamps[0] * 1e6) - 10_000_000  # the episode began 10 ms before frame 0
        rec.begin_episode(example_meta(scenario="hot_cold", time_origin_ns=origin_ns))
        rig.record_calibrations(rec, 0, cam, thermal=False)
        while len(got) < 8:
            frame = cam.read()
            got.append(frame)
            assert rig.record_rgbd(rec, frame, origin_ns)
        feeder.join()
        path = rec.save_episode().path

    for frame in got:
        i = frame.frame_number
        assert frame.host_clock
        assert frame.t_ns == int(round(stamps[i] * 1e6))
        depth_mm, rgb = _scene(i)
        np.testing.assert_array_equal(frame.rgb, rgb.astype(np.uint8))
        # aligned onto the same pinhole by the SDK's forward projection, which leaves a few
        # pixels empty (0) and may land a reading one pixel over: most pixels read, nearly all
        # exactly, none off by more than the plane's step of one pixel in u and v (10 + 3 mm)
        inner = (slice(2, H - 2), slice(2, W - 2))
        z, want = frame.depth_m[inner], depth_mm[inner] / 1000.0
        read = z > 0
        assert read.mean() > 0.9
        err = np.abs(z[read] - want[read])
        assert np.mean(err < 1e-6) > 0.9 and err.max() <= 0.0131
    with EpisodeReader.open(path) as r:
        (cal,) = list(r.iter_topic(topics.CALIBRATION_RGBD))
        np.testing.assert_allclose(cal.K, cam.K)
        raw = list(r.iter_topic(topics.DEPTH_METERS))
        assert [s.t_ns for s in raw] == [g.t_ns for g in got]  # log time = the device's time
        assert len(list(r.iter_topic(topics.CAMERA_RGB))) == len(got)


def test_no_realsense_connected_is_one_line():
    with pytest.raises(HardwareError, match="no RealSense camera found"):
        RealSenseCamera(serial="000000000000")


def test_tc001_frames_decode_back_to_their_temperatures_within_a_tenth_of_a_kelvin():
    rng = np.random.default_rng(4)
    field = 20.0 + 60.0 * rng.random((tc001.HEIGHT, tc001.WIDTH))  # 20-80 degC
    field[90:100, 120:140] = 412.3  # a hot spot beyond the palette's usual range
    raw = tc001.encode(field)
    assert raw.shape == (384, 256, 2) and raw.dtype == np.uint8
    # the layout as the community decoders read it: bottom half, byte0 + 256 * byte1, /64 K
    lo, hi = int(raw[192 + 95, 130, 0]), int(raw[192 + 95, 130, 1])
    assert abs((lo + 256 * hi) / 64 - 273.15 - 412.3) < 1 / 64
    temperature, picture = tc001.decode(raw)
    assert np.abs(temperature - field).max() < 0.1
    assert picture.shape == (192, 256, 3)
    with pytest.raises(HardwareError, match="raw frame is"):
        tc001.decode(raw[:200])


def test_tc001_frames_are_recorded_as_temperature_and_iron(tmp_path: Path):
    field = np.full((tc001.HEIGHT, tc001.WIDTH), 22.0)
    field[:, 128:] = 61.5
    temperature, _ = tc001.decode(tc001.encode(field))
    with Recorder.create(tmp_path / "ds") as rec:
        origin = time.time_ns()
        rec.begin_episode(example_meta(scenario="hot_cold", time_origin_ns=origin))
        rig.record_calibrations(rec, 0, None, thermal=True)
        for k in range(3):
            frame = tc001.ThermalFrame(
                origin + k * 40_000_000, temperature, np.zeros((192, 256, 3), np.uint8)
            )
            assert rig.record_thermal(rec, frame, origin)
        assert not rig.record_thermal(
            rec, tc001.ThermalFrame(origin - 1, temperature, frame.image_bgr), origin
        )
        path = rec.save_episode().path
    with EpisodeReader.open(path) as r:
        temps = list(r.iter_topic(topics.THERMAL_TEMPERATURE))
        assert len(temps) == 3
        np.testing.assert_allclose(temps[0].values, field, atol=0.02)
        (image,) = list(r.iter_topic(topics.CAMERA_THERMAL))[:1]
        cold, hot = image.image[:, :100].mean(axis=(0, 1)), image.image[:, 150:].mean(axis=(0, 1))
        assert hot.sum() > cold.sum() + 200  # Iron: the hot half is bright, the cold half dark
        (cal,) = list(r.iter_topic(topics.CALIBRATION_THERMAL))
        assert (cal.width, cal.height) == (256, 192)


def test_a_missing_tc001_is_one_line_on_the_command_line():
    code = "from studio.hardware.tc001 import TC001Camera; TC001Camera('/dev/video57')"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode != 0
    assert "no TC001 at '/dev/video57'" in out.stderr
    assert "WARN" not in out.stderr  # OpenCV's own log is kept quiet

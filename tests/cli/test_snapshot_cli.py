"""`safenight snapshot` end to end in a real subprocess: files, meta.json, and bad input."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

SAFENIGHT = [sys.executable, "-m", "studio.cli"]


def run(*args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "MUJOCO_GL": "egl"}
    return subprocess.run([*SAFENIGHT, *args], capture_output=True, text=True, env=env, timeout=120)


def test_snapshot_writes_views_raw_arrays_masks_and_meta(tmp_path: Path):
    out = tmp_path / "snap"
    r = run(
        "snapshot",
        "--scenario",
        "hot_cold",
        "--seed",
        "7",
        "--prompt",
        "Pick the cold water bottle",
        "--out",
        str(out),
    )
    assert r.returncode == 0, r.stderr
    for name in (
        "rgb.png",
        "thermal.png",
        "depth.png",
        "thermal_celsius.npy",
        "depth_m.npy",
        "meta.json",
    ):
        assert (out / name).is_file(), name
    meta = json.loads((out / "meta.json").read_text())
    assert meta["scenario"] == "hot_cold" and meta["seed"] == 7 and meta["lighting"] == "normal"
    assert meta["prompt"] == "Pick the cold water bottle" and meta["ambient_c"] == 23.0
    thermal = np.load(out / "thermal_celsius.npy")
    depth = np.load(out / "depth_m.npy")
    assert (
        thermal.shape == depth.shape == cv2.imread(str(out / "thermal.png")).shape[:2] == (224, 224)
    )
    hot = meta["objects"]["hot_bottle"]
    assert hot["temperature_c"] > 55
    rgb_view = hot["views"]["rgb"]
    x0, y0, x1, y1 = rgb_view["bbox"]
    u, v = rgb_view["center_px"]
    assert x0 <= u <= x1 and y0 <= v <= y1
    mask = cv2.imread(str(out / rgb_view["mask"]), cv2.IMREAD_GRAYSCALE)
    assert mask.shape == (224, 224) and set(np.unique(mask)) <= {0, 255}
    for cam in ("rgb", "thermal"):
        K, T = np.array(meta["cameras"][cam]["K"]), np.array(meta["cameras"][cam]["T_world_camera"])
        assert (
            K.shape == (3, 3)
            and T.shape == (4, 4)
            and np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3))
        )


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["--scenario", "kitchen"],
            "Unknown scenario 'kitchen'; available: ['buried', 'hot_cold', 'mirror']",
        ),
        (
            ["--scenario", "mirror", "--prompt", "Pick the hot water bottle"],
            "does not accept the prompt",
        ),
        (["--scenario", "buried", "--lighting", "night"], "Unknown lighting 'night'"),
    ],
)
def test_bad_input_gets_one_line_and_exit_code_2(tmp_path: Path, args: list[str], message: str):
    r = run("snapshot", *args, "--out", str(tmp_path / "o"))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0]
    assert not (tmp_path / "o" / "meta.json").exists()


def test_unwritable_output_directory_gets_a_clear_error(tmp_path: Path):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    r = run("snapshot", "--scenario", "buried", "--out", str(blocker / "sub"))
    assert r.returncode == 2
    assert "not writable" in r.stderr and str(blocker / "sub") in r.stderr
    assert blocker.read_text() == "not a directory"  # nothing already there is touched


def test_unknown_bench_target_lists_the_choices():
    r = run("bench", "nothing")
    assert r.returncode == 2 and "available" in r.stderr

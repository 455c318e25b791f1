"""`safenight collect`'s refusals: one line, exit code 2, and no dataset folder created."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest


def run(*args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "MUJOCO_GL": "egl"}
    cmd = [sys.executable, "-m", "studio.cli", *args]
    return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=120)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--thermal-gain", "agc"], "Unknown thermal gain 'agc'; available: ['auto', 'ambient']"),
        (["--variant", "glass"], "Scenario 'hot_cold' has no variant 'glass'; available"),
        (["--episodes", "0"], "--episodes must be at least 1, got 0"),
    ],
)
def test_bad_input_gets_one_line_and_exit_code_2(tmp_path: Path, args: list[str], message: str):
    args = ["--episodes", "1", *args] if "--episodes" not in args else args
    r = run("collect", "--scenario", "hot_cold", *args, "--out", str(tmp_path / "data"))
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], lines
    assert not (tmp_path / "data").exists()

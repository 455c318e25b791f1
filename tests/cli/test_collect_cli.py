"""`safenight collect`'s refusals (one line, exit code 2, no dataset folder created) and a
counterbalanced collection read back from its MCAP files."""

from __future__ import annotations

import json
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
    ("scenario", "args", "message"),
    [
        (
            "hot_cold",
            ["--thermal-gain", "agc"],
            "Unknown thermal gain 'agc'; available: ['auto', 'ambient']",
        ),
        (
            "hot_cold",
            ["--variant", "glass"],
            "Scenario 'hot_cold' has no variant 'glass'; available",
        ),
        ("hot_cold", ["--episodes", "0"], "--episodes must be at least 1, got 0"),
        (
            "hot_cold",
            ["--counterbalance", "--episodes", "6"],
            "--episodes must be a multiple of 4, got 6",
        ),
        (
            "hot_cold",
            ["--counterbalance", "--episodes", "4", "--prompt", "Pick the hot water bottle"],
            "--counterbalance records every prompt; drop --prompt",
        ),
        (
            "mirror",
            ["--counterbalance", "--episodes", "4"],
            "--counterbalance needs a scenario whose two targets can swap; 'mirror' has none "
            "(accepted: ['hot_cold'])",
        ),
    ],
)
def test_bad_input_gets_one_line_and_exit_code_2(
    tmp_path: Path, scenario: str, args: list[str], message: str
):
    args = ["--episodes", "1", *args] if "--episodes" not in args else args
    r = run("collect", "--scenario", scenario, *args, "--out", str(tmp_path / "data"))
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], lines
    assert not (tmp_path / "data").exists()


def _xy(T: list[list[float]]) -> tuple[float, float]:
    return round(T[0][3], 6), round(T[1][3], 6)


def test_a_counterbalanced_seed_is_recorded_under_both_prompts_with_the_bottles_swapped(
    tmp_path: Path,
):
    from recorder.reader import EpisodeReader

    out = tmp_path / "data"
    r = run(
        "collect", "--scenario", "hot_cold", "--episodes", "4", "--seed", "5",
        "--counterbalance", "--no-sensors", "--json", "--out", str(out),
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["episodes"] == 4 and summary["successes"] == 4
    cells = []
    for path in sorted(out.glob("episode_*.mcap")):
        with EpisodeReader.open(path) as ep:
            meta = ep.meta
        assert meta is not None and meta.seed == 5
        xy = {k: _xy(o["T_world_object"]) for k, o in meta.initial_objects.items()}
        cells.append((meta.prompt, xy["hot_bottle"], xy["cold_bottle"]))
    positions = {frozenset(c[1:]) for c in cells}
    assert len(positions) == 1  # one layout: the same two bottle positions in all four
    hot_places = {c[1] for c in cells}
    assert len(hot_places) == 2  # the hot bottle stood at each of them
    # each prompt with the hot bottle at each place: a full 2 x 2 design
    assert len({(c[0], c[1]) for c in cells}) == 4

"""Both exports read by LeRobot's own readers, not by this project's code: lerobot 0.3.3's
`LeRobotDataset` (v2.1) and lerobot-dataset 0.4.4's (v3.0) iterate every frame with images
decoded, in their own environment (`.venv-readers`, built by `make test` and `make pytest`).
"""

from __future__ import annotations

import json
import os
import subprocess
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from recorder import Dataset, EpisodeReader, EpisodeSummary, topics
from recorder.export.lerobot import ExportConfig, export_lerobot
from recorder.export.lerobot_v3 import export_lerobot_v3

REPO = Path(__file__).resolve().parents[2]
READERS = REPO / ".venv-readers"
FPS = 10

MakeEpisode = Callable[..., EpisodeSummary]


def _read(root: Path, version: str, out: Path, hf_home: Path) -> dict:
    python = READERS / "bin" / "python"
    if not python.exists():
        pytest.fail(f"LeRobot's readers are not installed at {READERS}: run `make pytest`")
    env = {**os.environ, "HF_HOME": str(hf_home), "HF_HUB_OFFLINE": "1"}
    if version == "v2.1":  # lerobot 0.3.3 and the `datasets` it was written for
        env["PYTHONPATH"] = str(READERS / "v21")
    script = REPO / "scripts" / "read_with_lerobot.py"
    done = subprocess.run(
        [str(python), str(script), str(root), version, str(out)],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_lerobot_reads_every_frame_of_both_exports_as_recorded(
    root: Path, tmp_path: Path, make_episode: MakeEpisode
) -> None:
    episodes = [make_episode(1.0, prompt="pick up the hot cup"), make_episode(0.8)]
    with Dataset.open(root) as ds:
        for ep in episodes:
            ds.label(ep.episode_id, success=True)
        export_lerobot(ds, tmp_path / "v21", ExportConfig(fps=FPS))
        export_lerobot_v3(ds, tmp_path / "v30", ExportConfig(fps=FPS))
    recorded = []  # per episode: first slave state, start time
    for ep in episodes:
        with EpisodeReader.open(ep.path) as r:
            recorded.append((next(r.iter_topic(topics.SLAVE_JOINT_STATES)).position, r.start_ns))

    for version, folder in (("v2.1", "v21"), ("v3.0", "v30")):
        summary = _read(tmp_path / folder, version, tmp_path / f"{folder}.npz", tmp_path / "hf")
        assert summary["codebase_version"] == version
        assert summary["episodes"] == 2 and summary["frames"] == 10 + 8
        got = np.load(tmp_path / f"{folder}.npz")
        assert got["episode_index"].tolist() == [0] * 10 + [1] * 8
        for k, (ep, (state0, start_ns)) in enumerate(zip(episodes, recorded, strict=True)):
            rows = np.flatnonzero(got["episode_index"] == k)
            # the first frame's state is the MCAP's first slave state (never the zeros of t = 0)
            np.testing.assert_allclose(got["state"][rows[0], :7], state0, atol=1e-6)
            with EpisodeReader.open(ep.path) as r:
                for j, i in enumerate(rows):  # every image is the recorded one (JPEG + H.264)
                    # timestamps are float32 in LeRobot's tables: the frame's time is j / fps
                    assert abs(float(got["timestamp"][i]) - j / FPS) < 1e-6
                    shot = r.seek(topics.CAMERA_RGB, start_ns + round(j * 1e9 / FPS))
                    assert shot is not None
                    diff = np.abs(got["rgb"][i].astype(int) - shot.image.astype(int)).mean()
                    assert diff < 4.0, (version, k, i, diff)

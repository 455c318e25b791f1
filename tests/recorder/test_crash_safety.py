"""Crash safety with real processes: SIGKILL mid-episode, a full disk, a slow disk, an exception."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from recorder import Dataset, EpisodeReader, Recorder, RecorderConfig, RecordingStoppedError, topics
from recorder.synthetic import example_meta, feed_episode

REPO = Path(__file__).resolve().parents[2]

KILLED_CHILD = """
import sys
from pathlib import Path
from recorder import Recorder
from recorder.synthetic import example_meta, feed_episode

rec = Recorder.create(Path(sys.argv[1]))
rec.begin_episode(example_meta())
def tick(t_ns):
    if t_ns % 100_000_000 == 0:
        print(t_ns, flush=True)
feed_episode(rec, 60.0, image_size=(48, 64), pace=True, on_tick=tick)
"""

FULL_DISK_CHILD = """
import resource, sys
from pathlib import Path
from recorder import Recorder, RecorderConfig, RecordingStoppedError
from recorder.synthetic import example_meta, feed_episode

rec = Recorder.create(Path(sys.argv[1]), config=RecorderConfig(on_backlog="block"))
limit = int(sys.argv[2])
resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))  # writes past it fail with EFBIG
rec.begin_episode(example_meta())
feed_episode(rec, 20.0, image_size=(48, 64))
try:
    rec.save_episode()
except RecordingStoppedError as exc:
    print(exc, flush=True)
    sys.exit(3)
"""


def _child(code: str, *args: str) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.Popen(
        [sys.executable, "-c", code, *args],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _times(path: Path, topic: str) -> list[int]:
    with open(path, "rb") as f:
        return [m.log_time for _, _, m in make_reader(f).iter_messages(topics=[topic])]


def test_sigkilled_recording_is_repaired_with_at_most_the_last_second_lost(root: Path) -> None:
    child = _child(KILLED_CHILD, str(root))
    assert child.stdout is not None
    last = 0
    for line in child.stdout:
        last = int(line)
        if last >= 2_500_000_000:
            break
    os.kill(child.pid, signal.SIGKILL)
    child.wait(timeout=10)
    assert child.returncode == -signal.SIGKILL, child.stderr.read() if child.stderr else ""

    with Dataset.open(root) as ds:
        (finding,) = [f for f in ds.check() if f.path.name.endswith(".part")]
        assert finding.repairable and "--repair" in finding.message
        (rec,) = ds.repair()
        assert rec.path is not None and rec.path.name == "episode_000000.mcap"
        assert rec.original_moved_to.exists()  # nothing deleted: the original is in damaged/
        assert rec.original_moved_to.parent.name == "damaged"
        rows, attention = ds.episodes()
        assert [r.recovered for r in rows] == [True] and attention == []
        assert all(f.status == "ok" for f in ds.check())

    with EpisodeReader.open(rec.path) as ep:
        origin = ep.time_origin_ns
    states = [t - origin for t in _times(rec.path, topics.SLAVE_JOINT_STATES)]
    assert states == [i * 1_000_000 for i in range(len(states))]  # no hole before the cut
    assert states[-1] >= last - 1_000_000_000, f"lost {(last - states[-1]) / 1e9:.3f} s"
    with open(rec.path, "rb") as f:
        names = {m.name for m in make_reader(f).iter_metadata()}
    assert {"episode", "recovery"} <= names


def test_full_disk_stops_recording_with_a_clear_message_and_keeps_the_file(root: Path) -> None:
    child = _child(FULL_DISK_CHILD, str(root), str(1_500_000))
    out, err = child.communicate(timeout=60)
    assert child.returncode == 3, err
    assert "recording stopped" in out and "File too large" in out and "--repair" in out
    with Dataset.open(root) as ds:
        (rec,) = ds.repair()
    assert rec.path is not None and rec.messages > 1000
    assert len(_times(rec.path, topics.SLAVE_JOINT_STATES)) > 500


def test_slow_disk_stops_recording_without_blocking_the_control_loop(root: Path) -> None:
    cfg = RecorderConfig(image_format="png", queue_max_bytes=256 * 1024, on_backlog="stop")
    rec = Recorder.create(root, config=cfg)
    rec.begin_episode(example_meta())
    feed_episode(rec, 1.0, image_size=(480, 640))
    assert not rec.recording and "did not keep up" in (rec.stopped_reason or "")
    assert rec.add_slave_command(2_000_000_000, np.zeros(7), 0.0) is False  # ignored, no raise
    with pytest.raises(RecordingStoppedError, match="did not keep up") as info:
        rec.save_episode()
    rec.finalize()
    assert "episode_000000.mcap" in str(info.value)
    path = root / "episode_000000.mcap"
    with open(path, "rb") as f:
        reader = make_reader(f)
        assert reader.get_summary() is not None  # a finished, indexed file
        stopped = [m for m in reader.iter_metadata() if m.name == "stopped"]
    assert "did not keep up" in stopped[0].metadata["reason"]
    with Dataset.open(root) as ds:
        assert ds.catalog.get("0").note.startswith("stopped:")


def test_an_exception_while_recording_keeps_the_episode(root: Path) -> None:
    with pytest.raises(RuntimeError, match="operator tripped"), Recorder.create(root) as rec:
        rec.begin_episode(example_meta())
        feed_episode(rec, 0.3, image_size=(48, 64))
        raise RuntimeError("operator tripped")
    with Dataset.open(root) as ds:
        (row,) = ds.episodes()[0]
    assert row.note == "aborted by RuntimeError: operator tripped"
    assert row.messages[topics.SLAVE_JOINT_STATES] == 300

"""Scripted collection's episodes as Ray tasks: each worker records one demonstration through
exactly the local code path (`run_scripted_episode` into a `recorder.Recorder`) in a folder of
its own, and returns the finished file's bytes and labels; the driver adopts them into the
dataset (`recorder.Dataset.adopt`) in the order the episodes were asked for, so a dataset
collected on a cluster lists its episodes as the local one does.

An episode asks for one CPU and 2 GiB (`EPISODE_RESOURCES`); its physics and its renderer run
on two threads of that process, as they do locally.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable, Iterator, Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from studio.cluster.ray_pool import GIB, Resources, stream

if TYPE_CHECKING:
    from recorder import RecorderConfig
    from recorder.sidecar import Labels
    from studio.sim.scene import WorldConfig
    from studio.teleop.episode import EpisodeOutcome

EPISODE_RESOURCES = Resources(num_cpus=1.0, memory_bytes=2 * GIB)


def record_episode(
    config: WorldConfig, sensors: bool, recorder_config: RecorderConfig
) -> tuple[EpisodeOutcome, bytes, Labels | None]:
    """One scripted demonstration on a Ray worker (the function Ray runs)."""
    from recorder import Recorder, sidecar
    from studio.teleop.episode import run_scripted_episode

    with tempfile.TemporaryDirectory(prefix="safenight-episode-") as tmp:
        recorder = Recorder.create(tmp, config=recorder_config)
        with recorder:
            outcome = run_scripted_episode(config, recorder=recorder, sensors=sensors)
        path = Path(tmp) / f"{outcome.episode_id}.mcap"
        return outcome, path.read_bytes(), sidecar.read(path)


def collect(
    configs: Sequence[WorldConfig],
    out: str | Path,
    *,
    sensors: bool = True,
    recorder: RecorderConfig | None = None,
    on_episode: Callable[[EpisodeOutcome], None] | None = None,
) -> Iterator[EpisodeOutcome]:
    """Record `configs` on the cluster `studio.cluster.ray_pool.connect` joined into the
    dataset `out`; yields each outcome, with its id in `out`, in the order of `configs`.
    Episodes that finish early wait in memory for those before them: at most the tasks in
    flight (twice the cluster's CPUs, `ray_pool.stream`)."""
    from recorder import Dataset, RecorderConfig

    waiting: dict[int, tuple[Any, bytes, Any]] = {}
    nxt = 0
    with Dataset.open(out, create=True) as dataset:
        rc = recorder or RecorderConfig(on_backlog="block")
        calls = [(c, sensors, rc) for c in configs]
        for i, result in stream(record_episode, calls, EPISODE_RESOURCES):
            waiting[i] = result
            while nxt in waiting:
                outcome, data, labels = waiting.pop(nxt)
                row = dataset.adopt(data, labels)
                outcome = replace(outcome, episode_id=row.episode_id)
                if on_episode is not None:
                    on_episode(outcome)
                yield outcome
                nxt += 1

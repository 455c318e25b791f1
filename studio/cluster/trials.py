"""The evaluation sweep's trials as Ray tasks: the same records `studio.eval.sweep.execute`
writes locally, streamed back to the driver, which appends them to trials.jsonl as before.

Each run's checkpoint file (the one the sweep names, not whatever is newest on a node) is read
once by the driver and put in Ray's object store; a worker writes it into a folder of its own
the first time it meets the run, loads the policy and keeps it (the newest `KEEP_POLICIES`
runs) for that run's later trials. A trial asks for one CPU and 1.5 GiB (`TRIAL_RESOURCES`).
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from studio.cluster.ray_pool import GIB, Resources, stream
from studio.errors import StudioError
from studio.eval import sweep
from studio.eval.sweep import ORACLE, Task

# A trial's process: MuJoCo world, EGL renderer and a policy (the cpu preset's is ~0.5 GiB).
TRIAL_RESOURCES = Resources(num_cpus=1.0, memory_bytes=int(1.5 * GIB))


def _load_shipped(task: Task, checkpoint: np.ndarray) -> Any:
    from policy.config import PolicyError
    from policy.inference import CHECKPOINT_DIR, Policy

    folder = Path(tempfile.mkdtemp(prefix="safenight-run-"))
    try:
        (folder / CHECKPOINT_DIR).mkdir()
        (folder / CHECKPOINT_DIR / task.run.checkpoint).write_bytes(checkpoint.tobytes())
        return Policy.load(folder, variant=task.run.variant)
    except PolicyError as exc:  # named by the driver's path, which the user knows
        raise PolicyError(str(exc).replace(str(folder), task.run.path)) from None
    finally:
        shutil.rmtree(folder, ignore_errors=True)  # the policy is in memory now


_POLICIES: dict[str, Any] = {}  # this worker's, by run id, oldest first
KEEP_POLICIES = 2  # the sweep's tasks go run by run within a case: a worker rarely reloads
_READY = [False]


def run_trial(task: Task, checkpoint: np.ndarray | None) -> dict[str, Any]:
    """One trial on a Ray worker (the function Ray runs)."""
    if not _READY[0]:
        sweep.init_worker(1)
        _READY[0] = True
    if checkpoint is None:  # the oracle
        return sweep.execute(task)
    if task.run.run_id not in _POLICIES:
        while len(_POLICIES) >= KEEP_POLICIES:  # a sweep meets every run; keep the newest few
            _POLICIES.pop(next(iter(_POLICIES)))
        _POLICIES[task.run.run_id] = _load_shipped(task, checkpoint)
    return sweep.execute(task, _POLICIES[task.run.run_id])


def _put_checkpoints(tasks: list[Task]) -> dict[str, Any]:
    import ray

    refs: dict[str, Any] = {}
    for t in tasks:
        if t.run.variant == ORACLE or t.run.run_id in refs:
            continue
        from policy.inference import CHECKPOINT_DIR

        path = Path(t.run.path) / CHECKPOINT_DIR / t.run.checkpoint
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise StudioError(f"cannot read checkpoint {str(path)!r} ({exc.strerror})") from None
        refs[t.run.run_id] = ray.put(np.frombuffer(data, dtype=np.uint8))  # zero-copy on nodes
    return refs


def run_tasks(tasks: list[Task]) -> Iterator[dict[str, Any]]:
    """Records of `tasks` as they finish on the cluster `studio.cluster.ray_pool.connect`
    joined."""
    if not tasks:
        return
    refs = _put_checkpoints(tasks)
    calls = [(t, refs.get(t.run.run_id)) for t in tasks]
    for _, record in stream(run_trial, calls, TRIAL_RESOURCES):
        yield record

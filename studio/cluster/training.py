"""`safenight train --ray ADDRESS`: the trainer as one Ray task, its progress streamed back.

The task runs `policy.train.train` on whichever node has the resources it asks for
(`TRAIN_RESOURCES`, plus one GPU for `--device cuda`, or for `auto` on a cluster that has one).
Each progress event goes through a small actor (`_Channel`) to the driver, which prints it as
the local path does, so the Train tab follows a cluster run exactly as a local one. DATA_DIR
and RUN_DIR are paths every node reaches (a shared folder): the task reads the episodes and
writes `progress.jsonl` and the checkpoints there, as it would locally. SIGTERM to the driver
(the Train tab's Cancel) sets the channel's stop flag; the task finishes its step, checkpoints
and ends `stopped`. A worker killed mid-run (a preempted node) is retried by Ray, and the retry
resumes from the newest checkpoint, as re-running `safenight train` with the same --out does.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from studio.cluster.ray_pool import GIB, Resources, connect, import_ray, task_error
from studio.errors import StudioError

# The cpu preset trains with two threads; its model, optimiser and decoded views fit in 4 GiB.
TRAIN_RESOURCES = Resources(num_cpus=2.0, memory_bytes=4 * GIB, max_retries=2)
POLL_S = 0.5  # how often the driver collects events and the task looks at the stop flag

Event = dict[str, Any]


class _Channel:
    """Events from the task to the driver, and the driver's stop request to the task (an actor:
    calls from one caller run in the order they were made)."""

    def __init__(self) -> None:
        self.events: list[Event] = []
        self.stop = False

    def put(self, event: Event) -> None:
        self.events.append(event)

    def take(self) -> list[Event]:
        events, self.events = self.events, []
        return events

    def flush(self) -> None:
        """Nothing: returns once the caller's earlier `put`s have run."""

    def request_stop(self) -> None:
        self.stop = True

    def stopping(self) -> bool:
        return self.stop


def _train_task(config: dict[str, Any], data: str, run_dir: str, device: str, channel: Any) -> str:
    """(on a worker) train the run, sending each event to `channel`; the newest checkpoint."""
    import ray

    from policy.config import RunConfig
    from policy.data import open_source
    from policy.train import train

    cfg = RunConfig.from_dict(config)
    source = open_source(
        data, horizon=cfg.model.horizon, seed=cfg.train.seed, image_size=cfg.model.image_size
    )
    stop, done = threading.Event(), threading.Event()

    def watch() -> None:
        while not done.wait(POLL_S):
            if ray.get(channel.stopping.remote()):
                stop.set()
                return

    watcher = threading.Thread(target=watch, name="stop-watch", daemon=True)
    watcher.start()
    try:
        path = train(cfg, source, run_dir, device=device, on_event=channel.put.remote, stop=stop)
    finally:
        done.set()
        watcher.join()
    ray.get(channel.flush.remote())  # every event is in the channel before the task ends
    return str(path)


def _gpus(device: str, available: float) -> float:
    """The GPUs the task asks for: one for cuda, one for auto where the cluster has one."""
    if device == "cpu":
        return 0.0
    if device == "auto":
        return 1.0 if available >= 1 else 0.0
    if available < 1:
        raise StudioError(
            f"--device {device} on the cluster: it has no GPU; use --device cpu or auto"
        )
    return 1.0


def train_on_ray(
    address: str,
    config: Any,
    data: str,
    run_dir: str | Path,
    *,
    device: str = "auto",
    on_event: Callable[[Event], None],
    stop: threading.Event,
) -> str:
    """Train `config` on `data` into `run_dir` as one task on the cluster at `address` (see
    `studio.cluster.ray_pool.connect`); `on_event` gets each progress event as it arrives and
    setting `stop` stops the run after its current step. Returns the newest checkpoint's path."""
    ray = import_ray()
    from ray.exceptions import RayError

    with connect(address):
        gpus = _gpus(device, float(ray.cluster_resources().get("GPU", 0.0)))
        channel = ray.remote(_Channel).options(num_cpus=0).remote()
        res = TRAIN_RESOURCES
        task = ray.remote(_train_task).options(
            num_cpus=res.num_cpus,
            num_gpus=gpus,
            memory=res.memory_bytes,
            max_retries=res.max_retries,
            retry_exceptions=False,
        )
        ref = task.remote(config.to_dict(), str(data), str(run_dir), device, channel)
        asked = False
        try:
            while True:
                ready, _ = ray.wait([ref], timeout=POLL_S)
                for event in ray.get(channel.take.remote()):  # all of them once `ready`
                    on_event(event)
                if stop.is_set() and not asked:
                    channel.request_stop.remote()
                    asked = True
                if ready:
                    break
            path = str(ray.get(ref))
        except RayError as exc:
            raise task_error(exc, "training", res.max_retries) from None
        finally:
            ray.kill(channel)
        return path

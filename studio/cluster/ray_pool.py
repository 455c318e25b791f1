"""Connecting to a Ray cluster and streaming a list of tasks' results back as they finish.

`--ray` takes `auto` (the cluster this node joined with `ray start`), `local` (start a
single-node cluster on this machine, gone when the command ends) or a `HOST:PORT` of a head
node's GCS. A worker killed mid-task (a preempted node, the OOM killer) is retried by Ray
up to `max_retries` times; an exception the task itself raises is not retried (it would raise
again) and ends the run as it would locally. Results are yielded once per task, whatever the
number of attempts, so nothing is written twice.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator, Sequence
from contextlib import AbstractContextManager, contextmanager, nullcontext
from dataclasses import dataclass
from typing import Any

from studio.errors import StudioError

log = logging.getLogger(__name__)

ADDRESS_HELP = (
    "run on a Ray cluster: auto (the one this node joined), local (start one here) or "
    "HOST:PORT of its head (docs/scale-out.md)"
)
GIB = 1024**3
# The simulator renders offscreen through EGL on every node, as it does here.
WORKER_ENV = {"MUJOCO_GL": "egl", "PYOPENGL_PLATFORM": "egl"}
# Ray's own INFO lines and the workers' output stay in the session's logs, not on the terminal
# the progress bar draws on.
QUIET: dict[str, Any] = {"logging_level": logging.WARNING, "log_to_driver": False}


@dataclass(frozen=True)
class Resources:
    """What one task asks the scheduler for (Ray places it on a node that has them free)."""

    num_cpus: float = 1.0
    num_gpus: float = 0.0
    memory_bytes: int = 1 * GIB
    max_retries: int = 3


def _ray() -> Any:
    try:
        import ray
    except ImportError:
        raise StudioError(
            "--ray needs the Ray package: pip install 'safe-night-studio[cluster]' (ray>=2.40)"
        ) from None
    return ray


def check_address(address: str) -> str:
    """`address` if it is one `--ray` accepts, else StudioError naming what is."""
    host, sep, port = address.rpartition(":")
    if address in ("auto", "local") or (sep and host and port.isdigit()):
        return address
    raise StudioError(f"--ray {address!r}: accepted: auto, local or HOST:PORT (e.g. 10.0.0.5:6379)")


@contextmanager
def connect(address: str, *, num_cpus: int | None = None) -> Iterator[None]:
    """Join (or, for `local`, start) the cluster for the duration of the block. A Ray session
    already open in this process (a test's, a benchmark's) is used as it is and left open."""
    ray = _ray()
    check_address(address)
    if ray.is_initialized():
        yield
        return
    runtime_env = {"env_vars": WORKER_ENV}
    try:
        if address == "local":
            ray.init(
                num_cpus=num_cpus,
                include_dashboard=False,
                runtime_env=runtime_env,
                **QUIET,
            )
        else:
            ray.init(address=address, runtime_env=runtime_env, **QUIET)
    except (ConnectionError, ValueError, RuntimeError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise StudioError(
            f"--ray {address!r}: cannot join a Ray cluster there ({first}); start one with "
            "`ray start --head`, or pass --ray local"
        ) from None
    log.info("ray: %s", ray.cluster_resources())
    try:
        yield
    finally:
        ray.shutdown()


def cluster(address: str | None) -> AbstractContextManager[None]:
    """`connect(address)`, or nothing to join when `address` is None (the local path)."""
    return nullcontext() if address is None else connect(address)


def stream(
    fn: Callable[..., Any],
    calls: Sequence[tuple[Any, ...]],
    resources: Resources = Resources(),
) -> Iterator[tuple[int, Any]]:
    """(index into `calls`, result) for each `fn(*call)` run as a Ray task, as they finish.

    Object references among a call's arguments reach `fn` as their values (Ray resolves them:
    a checkpoint put once is fetched once per node). Closing the iterator early cancels the
    tasks not yet finished.
    """
    ray = _ray()
    from ray.exceptions import WorkerCrashedError

    remote = ray.remote(fn).options(
        num_cpus=resources.num_cpus,
        num_gpus=resources.num_gpus,
        memory=resources.memory_bytes,
        max_retries=resources.max_retries,
        retry_exceptions=False,
    )
    index = {remote.remote(*call): i for i, call in enumerate(calls)}
    pending = list(index)
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                try:
                    result = ray.get(ref)
                except WorkerCrashedError:
                    raise StudioError(
                        f"a Ray task's worker died {resources.max_retries + 1} times running "
                        f"call {index[ref]} of {len(calls)}; see the node's logs "
                        "(/tmp/ray/session_latest/logs)"
                    ) from None
                yield index[ref], result
    finally:
        for ref in pending:
            ray.cancel(ref)

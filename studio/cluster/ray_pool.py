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
import os
import socket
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
# The simulator renders offscreen through EGL on every node unless the driver asks otherwise.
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


def import_ray() -> Any:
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


def _reachable(address: str, timeout_s: float = 5.0) -> None:
    """StudioError unless something listens at HOST:PORT (Ray itself retries for minutes)."""
    host, _, port = address.rpartition(":")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s).close()
    except OSError as exc:
        raise StudioError(
            f"--ray {address!r}: no Ray head answers there ({exc.strerror or exc}); start one "
            "with `ray start --head`, or pass --ray local"
        ) from None


def _worker_env() -> dict[str, str]:
    """The driver's rendering settings for the workers (EGL unless the driver set another)."""
    return {k: os.environ.get(k, v) for k, v in WORKER_ENV.items()}


@contextmanager
def connect(address: str, *, num_cpus: int | None = None) -> Iterator[None]:
    """Join (or, for `local`, start) the cluster for the duration of the block. A Ray session
    already open in this process (a test's, a benchmark's) is used as it is and left open."""
    ray = import_ray()
    check_address(address)
    if ray.is_initialized():
        yield
        return
    if address not in ("auto", "local"):
        _reachable(address)
    runtime_env = {"env_vars": _worker_env()}
    try:
        if address == "local":  # a new cluster, never one this node joined (RAY_ADDRESS)
            ray.init(
                address="local",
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


def _in_flight() -> int:
    """How many tasks to keep submitted: twice the cluster's CPUs, so every worker has the next
    one ready while finished results are collected (and not all results pile up at once)."""
    import ray

    return max(2, 2 * int(ray.cluster_resources().get("CPU", 1)))


def _user_error(exc: BaseException) -> BaseException | None:
    """The error a task raised itself if it is one the CLI reports in a line, else None."""
    from policy.config import PolicyError
    from policy.safety.errors import SafetyError
    from recorder.errors import RecorderError

    cause = getattr(exc, "cause", None)
    one_line = (StudioError, RecorderError, PolicyError, SafetyError)
    return cause if isinstance(cause, one_line) else None


def task_error(exc: BaseException, what: str, retries: int) -> BaseException:
    """The error to raise for a Ray task's failure `exc` (`what`: the task, in words): the
    error the task raised itself where the CLI reports it in a line, else one StudioError."""
    from ray.exceptions import RayTaskError, WorkerCrashedError

    if isinstance(exc, RayTaskError):
        user = _user_error(exc)
        if user is not None:
            return user
        cause = exc.cause
        first = (str(cause).splitlines() or [""])[0][:300]
        return StudioError(f"{what} failed on the cluster: {type(cause).__name__}: {first}")
    if isinstance(exc, WorkerCrashedError):
        return StudioError(
            f"a Ray task's worker died {retries + 1} times running {what}; see the node's logs "
            "(/tmp/ray/session_latest/logs)"
        )
    # a lost node or object, Ray's memory monitor
    first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:300]
    return StudioError(f"{what} failed on the cluster ({type(exc).__name__}: {first})")


def stream(
    fn: Callable[..., Any],
    calls: Sequence[tuple[Any, ...]],
    resources: Resources = Resources(),
    *,
    in_flight: int | None = None,
) -> Iterator[tuple[int, Any]]:
    """(index into `calls`, result) for each `fn(*call)` run as a Ray task, as they finish.

    At most `in_flight` tasks are submitted at a time (default: twice the cluster's CPUs), and
    a result leaves the object store once it is yielded, so neither the store nor the driver
    holds a whole sweep's results. Object references among a call's arguments reach `fn` as
    their values (a checkpoint put once is fetched once per node). An error the task raised
    itself comes back as that error; Ray's own failures (a worker dead past its retries, a lost
    node) as one StudioError. Closing the iterator early cancels the tasks not yet finished.
    """
    ray = import_ray()
    from ray.exceptions import RayError

    remote = ray.remote(fn).options(
        num_cpus=resources.num_cpus,
        num_gpus=resources.num_gpus,
        memory=resources.memory_bytes,
        max_retries=resources.max_retries,
        retry_exceptions=False,
    )
    limit = in_flight or _in_flight()
    index: dict[Any, int] = {}
    nxt = 0

    def top_up() -> None:
        nonlocal nxt
        while len(index) < limit and nxt < len(calls):
            index[remote.remote(*calls[nxt])] = nxt
            nxt += 1

    try:
        top_up()
        while index:
            (ref,), _ = ray.wait(list(index), num_returns=1)
            i = index.pop(ref)
            try:
                result = ray.get(ref)
            except RayError as exc:
                raise task_error(exc, f"call {i} of {len(calls)}", resources.max_retries) from None
            del ref  # its result may leave the object store
            top_up()
            yield i, result
    finally:
        for ref in index:
            ray.cancel(ref)

"""A synthetic episode at the native rates, for tests and benchmarks (no simulator needed).

Feeds a Recorder exactly as the teleop pipeline does: slave command + state every 1 ms,
master every 2 ms, camera frames at `camera_hz`, actions at `policy_hz`, and tf with frames.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from recorder import topics
from recorder.metadata import EpisodeMeta
from recorder.recorder import Recorder

MS = 1_000_000


def example_meta(**overrides: object) -> EpisodeMeta:
    """A plausible teleop episode's metadata; keyword arguments override fields."""
    fields: dict[str, object] = {
        "scenario": "hot_cold",
        "prompt": "pick up the hot cup",
        "seed": 7,
        "lighting": "dim",
        "operator": "scripted",
        "software_version": "test",
        "initial_objects": {
            "hot_cup": {"T_world_object": [[1, 0, 0, 0.5]], "temperature_c": 60.0},
        },
    }
    fields.update(overrides)
    return EpisodeMeta(**fields)  # type: ignore[arg-type]


@dataclass
class FeedStats:
    """Wall time spent inside add_* calls [s], per call."""

    call_s: list[float] = field(default_factory=list)
    last_t_ns: int = 0


def _images(size: tuple[int, int], n: int, rng: np.random.Generator) -> list[np.ndarray]:
    h, w = size
    yy, xx = np.mgrid[0:h, 0:w]
    out = []
    for i in range(n):
        base = ((xx + 7 * i) % 256).astype(np.uint8)
        img = np.stack(
            [base, ((yy + 3 * i) % 256).astype(np.uint8), np.full_like(base, (40 * i) % 256)], -1
        )
        noise = rng.integers(0, 12, size=img.shape, dtype=np.uint8)
        out.append(img + noise)
    return out


def feed_episode(
    rec: Recorder,
    duration_s: float,
    *,
    image_size: tuple[int, int] = (224, 224),
    camera_hz: float = 30.0,
    policy_hz: float = 10.0,
    safety: bool = False,
    pace: bool = False,
    seed: int = 0,
    sensor_thread: bool = False,
    on_tick: Callable[[int], None] | None = None,
) -> FeedStats:
    """Feed `duration_s` of data into the open episode of `rec`. pace: follow the wall clock.

    sensor_thread: camera frames and tf come from their own thread, as in the studio; the
    timed calls (FeedStats.call_s) are then only the control loop's (joints, action, filter).
    """
    rng = np.random.default_rng(seed)
    frames = _images(image_size, 8, rng)
    temp = rng.normal(25.0, 3.0, size=image_size).astype(np.float32)
    depth = rng.uniform(0.3, 2.0, size=image_size).astype(np.float32)
    K = np.array([[200.0, 0, image_size[1] / 2], [0, 200.0, image_size[0] / 2], [0, 0, 1]])
    stats = FeedStats()
    n_ticks = int(round(duration_s * 1000))
    cam_k, pol_k = 0, 0
    wall0 = time.perf_counter()
    timed = stats.call_s.append
    clock = time.perf_counter
    rec.add_calibration(0, topics.FRAME_RGBD, K, image_size[1], image_size[0])
    rec.add_calibration(0, topics.FRAME_THERMAL, K, image_size[1], image_size[0])

    def send(t_ns: int, img: np.ndarray, q: np.ndarray) -> None:
        rec.add_camera_frames(
            t_ns, rgb=img, thermal=img[:, ::-1], depth=img[::-1], temperature_c=temp, depth_m=depth
        )
        T_world_ee = np.eye(4)
        T_world_ee[:3, 3] = q[:3]
        eye = np.eye(4)
        rec.add_transforms(
            t_ns,
            {topics.FRAME_RGBD: eye, topics.FRAME_THERMAL: eye, topics.FRAME_SLAVE_EE: T_world_ee},
        )

    pending: queue.Queue[tuple[int, np.ndarray, np.ndarray] | None] = queue.Queue(maxsize=8)
    sensor: threading.Thread | None = None
    cameras: Callable[[int, np.ndarray, np.ndarray], None] = send
    if sensor_thread:

        def work() -> None:
            while (item := pending.get()) is not None:
                send(*item)

        sensor = threading.Thread(target=work, name="synthetic-sensor", daemon=True)
        sensor.start()
        cameras = lambda t_ns, img, q: pending.put((t_ns, img, q))  # noqa: E731
    for tick in range(n_ticks):
        t_ns = tick * MS
        if pace:
            lag = wall0 + tick / 1000 - clock()
            if lag > 0:
                time.sleep(lag)
        q = 0.3 * np.sin(np.arange(7) + t_ns * 1e-9)
        if t_ns >= round(cam_k * 1e9 / camera_hz):
            img = frames[cam_k % len(frames)]
            cameras(t_ns, img, q)
            cam_k += 1
        c0 = clock()
        if tick % 2 == 0:
            rec.add_master_joints(t_ns, q, 0.0)
        rec.add_slave_command(t_ns, q, 0.0)
        rec.add_slave_state(t_ns, q, 0.1 * q, 2.0 * q, 0.04)
        if t_ns >= round(pol_k * 1e9 / policy_hz):
            rec.add_action(t_ns, [0.01, 0, 0, 0, 0, 0.02, float(pol_k % 2)])
            if safety:
                rec.add_safety_filter(
                    t_ns,
                    dq_nominal=q,
                    dq_safe=0.9 * q,
                    intervened=pol_k % 3 == 0,
                    intervention=float(np.linalg.norm(0.1 * q)),
                    active_constraints=("table",) if pol_k % 3 == 0 else (),
                )
            pol_k += 1
        timed(clock() - c0)
        stats.last_t_ns = t_ns
        if on_tick is not None:
            on_tick(t_ns)
    if sensor is not None:
        pending.put(None)
        sensor.join()
    return stats

"""An episode's signals on one time axis, thinned for plotting: what a review timeline draws.

The 1 kHz joint topics are read in full but decoded only every k-th message (a 10-minute
episode holds 600,000 slave states; a plot shows at most a few thousand points), then held
(zero-order) onto one uniform grid, so measured and commanded joints, the action labels and the
gripper share the x values a plot needs. Events are exact: the gripper command's changes (from
every `/action` message) and the starts of the safety filter's interventions.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from recorder import codec, topics
from recorder.errors import RecorderInputError
from recorder.messages import ActionSample, JointSample, SafetySample, Sample
from recorder.reader import EpisodeReader

MAX_POINTS = 1000
MAX_EVENT_MESSAGES = 50_000  # a longer /safety/filter is thinned too (its events to ~ms)


@dataclass(frozen=True)
class Timeline:
    """t: (N,) [s from the episode's start]; q, q_cmd: (N, 7) [rad]; action: (N, 7) as
    `/action` (EE delta [m], axis-angle delta [rad], gripper 0/1); gripper_m: (N,) measured
    finger width [m]. A stream's first value is held back to t = 0; a stream the file lacks is
    all NaN. events: kind -> times [s] ("gripper": the command changed, "intervention": the
    safety filter began to change the command)."""

    duration_s: float
    t: np.ndarray
    q: np.ndarray
    q_cmd: np.ndarray
    action: np.ndarray
    gripper_m: np.ndarray
    events: dict[str, np.ndarray] = field(default_factory=dict)


def _count(reader: EpisodeReader, topic: str) -> int:
    return reader.topics[topic].count if topic in reader.topics else 0


def _thinned(reader: EpisodeReader, topic: str, every: int) -> list[tuple[int, Sample]]:
    """(log time, decoded sample) of every `every`-th message of `topic` (the last one too)."""
    if topic not in reader.topics:
        return []
    schema = reader.topics[topic].schema
    out: list[tuple[int, Sample]] = []
    last: tuple[int, bytes] | None = None
    for i, (_, t_ns, data) in enumerate(reader.iter_raw([topic])):
        last = (t_ns, data)
        if i % every == 0:
            out.append((t_ns, codec.decode(schema, t_ns, data)))
            last = None
    if last is not None:
        out.append((last[0], codec.decode(schema, *last)))
    return out


def _hold(t_grid_ns: np.ndarray, t_ns: np.ndarray, values: np.ndarray) -> np.ndarray:
    """values at each grid time by zero-order hold, the first held backwards (as
    `AlignedFrame`: no placeholder before a stream's first message); NaN without samples."""
    if len(t_ns) == 0:
        return np.full((len(t_grid_ns), *values.shape[1:]), np.nan)
    i = np.searchsorted(t_ns, t_grid_ns, side="right") - 1
    return values[np.clip(i, 0, None)].astype(float)


def episode_timeline(reader: EpisodeReader, max_points: int = MAX_POINTS) -> Timeline:
    """The episode's joints, commands, actions, gripper and events on <= max_points times."""
    if max_points < 2:
        raise RecorderInputError(f"max_points {max_points!r}; accepted: >= 2")
    start, end = reader.start_ns, reader.end_ns
    n = max(2, min(max_points, _count(reader, topics.SLAVE_JOINT_STATES)))
    # offsets first: log times are wall-clock ns (~1.8e18), past float64's exact integers
    grid = start + np.linspace(0, end - start, n).round().astype(np.int64)

    def joints(topic: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        count = _count(reader, topic)
        samples = [
            (t, s)
            for t, s in _thinned(reader, topic, max(1, count // n))
            if isinstance(s, JointSample)
        ]
        t = np.array([t for t, _ in samples], dtype=np.int64)
        q = np.array([s.position for _, s in samples]).reshape(-1, topics.N_ARM)
        g = np.array([s.gripper for _, s in samples], dtype=float)
        return _hold(grid, t, q), _hold(grid, t, g), t

    q, width, _ = joints(topics.SLAVE_JOINT_STATES)
    q_cmd, _, _ = joints(topics.SLAVE_JOINT_COMMANDS)

    actions = [s for _, s in _thinned(reader, topics.ACTION, 1) if isinstance(s, ActionSample)]
    t_act = np.array([s.t_ns for s in actions], dtype=np.int64)
    a = np.array([s.action for s in actions]).reshape(-1, topics.ACTION_DIM)
    events: dict[str, np.ndarray] = {}
    if len(a):
        g = a[:, -1] > 0.5
        changed = np.flatnonzero(g[1:] != g[:-1]) + 1
        events["gripper"] = (t_act[changed] - start) / 1e9

    if topics.SAFETY_FILTER in reader.topics:
        every = max(1, _count(reader, topics.SAFETY_FILTER) // MAX_EVENT_MESSAGES)
        filt = [
            s
            for _, s in _thinned(reader, topics.SAFETY_FILTER, every)
            if isinstance(s, SafetySample)
        ]
        on = np.array([s.intervened for s in filt], dtype=bool)
        t_f = np.array([s.t_ns for s in filt], dtype=np.int64)
        rising = np.flatnonzero(on & ~np.concatenate([[False], on[:-1]]))
        events["intervention"] = (t_f[rising] - start) / 1e9

    return Timeline(
        duration_s=(end - start) / 1e9,
        t=(grid - start) / 1e9,
        q=q,
        q_cmd=q_cmd,
        action=_hold(grid, t_act, a),
        gripper_m=width,
        events=events,
    )


def resample(tl: Timeline, t_s: np.ndarray) -> np.ndarray:
    """The timeline's measured joints (N, 7) at times t_s [s from its start] by zero-order
    hold; NaN after its end (two episodes of different lengths on one time axis)."""
    i = np.clip(np.searchsorted(tl.t, t_s, side="right") - 1, 0, len(tl.t) - 1)
    q = tl.q[i].astype(float)
    q[np.asarray(t_s) > tl.duration_s + 1e-9] = np.nan
    return q

"""EpisodeReader: iterate a topic, seek in O(log n) through the chunk index, sample aligned frames.

with EpisodeReader.open(path) as ep:
    for s in ep.iter_topic("/slave/joint_states"): ...
    rgb = ep.seek("/camera/rgb", t_ns)          # latest at or before t_ns
    for frame in ep.sample(rate_hz=30): ...       # views + state + action, zero-order hold
"""

from __future__ import annotations

import io
from bisect import bisect_right
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Chunk, ChunkIndex, Message, Metadata
from mcap.stream_reader import breakup_chunk

from recorder import codec, topics
from recorder.errors import EpisodeFileError, RecorderInputError
from recorder.messages import ActionSample, JointSample, SafetySample, Sample
from recorder.metadata import EpisodeMeta
from recorder.probe import MAGIC, probe


@dataclass(frozen=True)
class TopicInfo:
    schema: str
    encoding: str
    count: int


@dataclass(frozen=True)
class AlignedFrame:
    """One resampled step. images: view -> (H, W, 3) uint8; state: latest slave joint state;
    action: (7,) latest action; intervened: the safety filter intervened since the previous
    frame. Before a stream's first message its first message is held backwards, so no frame
    carries placeholder zeros (joint4 = 0 is outside the Panda's limits); a stream the file
    does not have at all gives zeros (images), None (state) or zeros (action)."""

    index: int
    t_ns: int
    images: dict[str, np.ndarray]
    state: JointSample | None
    action: np.ndarray
    intervened: bool


class EpisodeReader:
    """Read one finished (or repaired) episode. Not thread-safe; open one per thread."""

    def __init__(self, path: Path, stream: IO[bytes]) -> None:
        self.path = path
        self._f = stream
        self._reader = SeekingReader(stream)
        summary = self._reader.get_summary()
        if summary is None or summary.statistics is None:
            raise EpisodeFileError(f"{path.name}: {probe(path).problem}")
        self._summary = summary
        stats = summary.statistics
        self.start_ns, self.end_ns = stats.message_start_time, stats.message_end_time
        self._topic_of: dict[int, str] = {}
        self._schema_of: dict[str, str] = {}
        self.topics: dict[str, TopicInfo] = {}
        for cid, ch in summary.channels.items():
            schema = summary.schemas.get(ch.schema_id)
            name = schema.name if schema else ""
            self._topic_of[cid] = ch.topic
            self._schema_of[ch.topic] = name
            count = stats.channel_message_counts.get(cid, 0)
            self.topics[ch.topic] = TopicInfo(name, ch.message_encoding, count)
        # per topic: its chunks in file order, and their start times for bisection
        self._chunks: dict[str, list[ChunkIndex]] = {t: [] for t in self.topics}
        for ci in sorted(summary.chunk_indexes, key=lambda c: c.message_start_time):
            for cid in ci.message_index_offsets:
                self._chunks[self._topic_of[cid]].append(ci)
        self._starts = {t: [c.message_start_time for c in cs] for t, cs in self._chunks.items()}
        self._cache: tuple[int, list[Message]] | None = None
        meta = {
            m.name: dict(m.metadata)
            for m in self._reader.iter_metadata()
            if isinstance(m, Metadata)
        }
        self.metadata = meta
        self.meta = (
            EpisodeMeta.from_record(meta[topics.META_EPISODE])
            if topics.META_EPISODE in meta
            else None
        )
        self.recovered = topics.META_RECOVERY in meta
        # log time of simulated t = 0 (wall clock); 0 for files from before the origin existed
        self.time_origin_ns = (self.meta.time_origin_ns or 0) if self.meta else 0

    @classmethod
    def open(cls, path: str | Path) -> EpisodeReader:
        """Open a finished episode; a file that is not one raises EpisodeFileError saying why.

        A sound file is read once (its summary is most of the cost of opening: 2,400 chunk
        indexes in a 10-minute episode); `probe` runs only to name what is wrong."""
        path = Path(path)
        try:
            stream = open(path, "rb")  # noqa: SIM115 - handed to the reader, which closes it
        except OSError:
            stream = None
        if stream is not None:
            try:
                if stream.read(len(MAGIC)) == MAGIC:
                    stream.seek(0)
                    return cls(path, stream)
            except (McapError, EpisodeFileError, OSError, ValueError, EOFError, KeyError):
                pass
            stream.close()
        info = probe(path)
        if info.problem and not info.problem.startswith("unknown schema"):
            raise EpisodeFileError(f"{path.name}: {info.problem}")
        return cls(path, open(path, "rb"))

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> EpisodeReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) / 1e9

    # ---- iteration ------------------------------------------------------------------------

    def iter_raw(
        self, topics: Sequence[str], start_ns: int | None = None, end_ns: int | None = None
    ) -> Iterator[tuple[str, int, bytes]]:
        """(topic, log time [ns], payload) in log-time order, start inclusive, end inclusive."""
        wanted = [t for t in topics if t in self.topics]
        if not wanted:
            return
        for _, ch, msg in self._reader.iter_messages(
            topics=wanted,
            starting_at=start_ns,
            ending_at=end_ns,
        ):
            yield ch.topic, msg.log_time, msg.data

    def iter_topic(
        self, topic: str, start_ns: int | None = None, end_ns: int | None = None
    ) -> Iterator[Sample]:
        """Decoded messages of one topic (see recorder.messages), in log-time order."""
        self._require(topic)
        schema = self._schema_of[topic]
        for _, t_ns, data in self.iter_raw([topic], start_ns, end_ns):
            yield codec.decode(schema, t_ns, data)

    # ---- seeking --------------------------------------------------------------------------

    def _chunk_messages(self, ci: ChunkIndex) -> list[Message]:
        if self._cache is not None and self._cache[0] == ci.chunk_start_offset:
            return self._cache[1]
        self._f.seek(ci.chunk_start_offset + 1 + 8, io.SEEK_SET)
        chunk = Chunk.read(ReadDataStream(self._f))
        msgs = [r for r in breakup_chunk(chunk) if isinstance(r, Message)]
        self._cache = (ci.chunk_start_offset, msgs)
        return msgs

    def seek_raw(self, topic: str, t_ns: int) -> tuple[int, bytes] | None:
        """(log time, payload) of the latest `topic` message at or before t_ns, or None.

        Bisects the topic's chunk start times (O(log n)) and reads one chunk (rarely two)."""
        self._require(topic)
        chunks, starts = self._chunks[topic], self._starts[topic]
        cids = {cid for cid, t in self._topic_of.items() if t == topic}
        i = bisect_right(starts, t_ns) - 1
        while i >= 0:
            best: Message | None = None
            for m in self._chunk_messages(chunks[i]):
                ok = m.channel_id in cids and m.log_time <= t_ns
                if ok and (best is None or m.log_time >= best.log_time):
                    best = m
            if best is not None:
                return best.log_time, best.data
            i -= 1
        return None

    def seek(self, topic: str, t_ns: int) -> Sample | None:
        """Decoded latest `topic` message at or before t_ns, or None before the first."""
        found = self.seek_raw(topic, t_ns)
        return None if found is None else codec.decode(self._schema_of[topic], *found)

    # ---- aligned sampling -----------------------------------------------------------------

    def sample(
        self,
        rate_hz: float,
        *,
        start_s: float | None = None,
        end_s: float | None = None,
        views: Sequence[str] = tuple(topics.VIEWS),
    ) -> Iterator[AlignedFrame]:
        """Frames at `rate_hz` from start_s to end_s [s from episode start], zero-order hold."""
        if rate_hz <= 0:
            raise RecorderInputError(f"rate_hz {rate_hz!r}; accepted: > 0")
        for v in views:
            if v not in topics.VIEWS:
                raise RecorderInputError(f"unknown view {v!r}; accepted: {list(topics.VIEWS)}")
        t0 = self.start_ns if start_s is None else self.start_ns + max(0, round(start_s * 1e9))
        t1 = self.end_ns if end_s is None else min(self.end_ns, self.start_ns + round(end_s * 1e9))
        view_topics = {topics.VIEWS[v][0]: v for v in views}
        streams = [*view_topics, topics.SLAVE_JOINT_STATES, topics.ACTION]
        latest: dict[str, tuple[int, bytes] | None] = {
            t: self.seek_raw(t, t0) or self._first_raw(t, t0, t1) if t in self.topics else None
            for t in streams
        }
        blank = {v: self._blank(topics.VIEWS[v][0]) for v in views}
        decoded: dict[str, tuple[int, object]] = {}

        def value(topic: str) -> object:
            cur = latest[topic]
            if cur is None:
                return None
            if topic not in decoded or decoded[topic][0] != cur[0]:
                decoded[topic] = (cur[0], codec.decode(self._schema_of[topic], *cur))
            return decoded[topic][1]

        k, intervened = 0, False
        period = 1e9 / rate_hz
        if topics.SAFETY_FILTER in self.topics:  # frame 0 covers (t0 - period, t0] like the rest
            schema = self._schema_of[topics.SAFETY_FILTER]
            for _, t_ns, data in self.iter_raw([topics.SAFETY_FILTER], t0 - int(period) + 1, t0):
                s = codec.decode(schema, t_ns, data)
                intervened |= isinstance(s, SafetySample) and s.intervened

        def frame(t_k: int) -> AlignedFrame:
            images = {}
            for topic, v in view_topics.items():
                s = value(topic)
                images[v] = s.image if s is not None else blank[v]  # type: ignore[attr-defined]
            st = value(topics.SLAVE_JOINT_STATES)
            act = value(topics.ACTION)
            action = act.action if isinstance(act, ActionSample) else np.zeros(topics.ACTION_DIM)
            return AlignedFrame(
                k, t_k, images, st if isinstance(st, JointSample) else None, action, intervened
            )

        t_k = t0
        for topic, t_ns, data in self.iter_raw([*streams, topics.SAFETY_FILTER], t0 + 1, t1):
            while t_k < t_ns and t_k <= t1:
                yield frame(t_k)
                k, intervened = k + 1, False
                t_k = t0 + int(round(k * period))
            if topic == topics.SAFETY_FILTER:
                s = codec.decode(self._schema_of[topic], t_ns, data)
                intervened |= isinstance(s, SafetySample) and s.intervened
            else:
                latest[topic] = (t_ns, data)
        while t_k <= t1:
            yield frame(t_k)
            k, intervened = k + 1, False
            t_k = t0 + int(round(k * period))

    def _first_raw(self, topic: str, start_ns: int, end_ns: int) -> tuple[int, bytes] | None:
        """(log time, payload) of the first `topic` message in [start_ns, end_ns], or None."""
        for _, t_ns, data in self.iter_raw([topic], start_ns, end_ns):
            return t_ns, data
        return None

    def _blank(self, topic: str) -> np.ndarray:
        if topic in self.topics:
            first = next(self.iter_topic(topic), None)
            if first is not None:
                return np.zeros_like(first.image)  # type: ignore[union-attr]
        return np.zeros((224, 224, 3), np.uint8)

    def _require(self, topic: str) -> None:
        if topic not in self.topics:
            raise EpisodeFileError(
                f"{self.path.name} has no topic {topic!r}; it has: {sorted(self.topics)}"
            )

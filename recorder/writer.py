"""EpisodeWriter: one MCAP file written from a queue on its own thread.

The producer (control loop, sensor thread) only copies its arrays into the queue; encoding
(protobuf, JPEG), zstd compression and disk writes happen here.

Order: producers hand items over in the order they finish them (a camera frame rendered on its
own thread arrives tens of ms after the joint states of the same instant), so encoded messages
wait up to `reorder_window_s` of log time in a heap and are written in log-time order; a
streaming reader (Foxglove, Rerun, `mcap cat`) then never sees time go backwards. A message
later than the window is written at once with log time = the last written one and its own time
as publish time (and in its timestamp field); `late_messages` counts them.

Chunks hold less than `chunk_max_duration_s` of log time and are flushed to the OS as they
close, so a SIGKILL loses at most the reorder window and the open chunk. A write error (disk
full) stops the thread and leaves the `.part` for repair.
"""

from __future__ import annotations

import heapq
import itertools
import logging
import os
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
from mcap.writer import CompressionType, Writer

from recorder import codec, topics
from recorder.backlog import Backlog
from recorder.config import RecorderConfig
from recorder.metadata import EpisodeMeta
from recorder.scene import encode_scene
from recorder.schemas import schema_payload

log = logging.getLogger(__name__)

STOP = ("__stop__",)
YIELD_EVERY_S = 2e-4


class EpisodeWriter:
    """Owns the file, the mcap Writer and the thread. Items: (kind, topic, t_ns, *payload)."""

    def __init__(self, part: Path, fd: int, meta: EpisodeMeta, config: RecorderConfig) -> None:
        self.part = part
        self.config = config
        span_ns = int(config.chunk_max_duration_s * 1e9)
        self.backlog = Backlog(config.queue_max_items, config.queue_max_bytes, span_ns)
        self.error: str | None = None  # set by the thread on a write failure
        self.stop_reason: str | None = None  # set by the producer when the queue overflowed
        self.finished = False  # the summary and footer were written
        self.messages_written = 0
        self.bytes_written = 0
        self._file = open(fd, "wb", buffering=1024 * 1024, closefd=True)  # noqa: SIM115
        self._writer = Writer(
            self._file, chunk_size=config.chunk_max_bytes, compression=CompressionType.ZSTD
        )
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._chunk_t0: int | None = None
        self._chunk_span_ns = int(config.chunk_max_duration_s * 1e9)
        self._origin_ns = meta.time_origin_ns or 0
        self._window_ns = int(config.reorder_window_s * 1e9)
        self._held: list[tuple[int, int, str, bytes]] = []  # (log time, seq, topic, payload)
        self._seq = itertools.count()
        self._newest_ns = -1  # newest log time handed to the heap
        self._last_ns = -1  # log time of the last message written to the file
        self.late_messages = 0
        for name in topics.KNOWN_SCHEMAS:  # build descriptor sets now, not on a control tick
            schema_payload(name)
        codec.encode_image(0, "", np.zeros((8, 8, 3), np.uint8), config.image_format, 90)  # warm
        self._writer.start(profile=topics.MCAP_PROFILE, library="safenight-recorder")
        self._writer.add_metadata(topics.META_EPISODE, meta.to_record())
        self._flush()
        self._thread = threading.Thread(target=self._run, name=f"recorder:{part.name}", daemon=True)
        self._thread.start()

    # ---- thread -------------------------------------------------------------------------

    def _run(self) -> None:
        stop = False
        clock = time.perf_counter
        yielded = clock()
        while not stop:
            items = self.backlog.take(timeout=0.2)
            for item in items:
                if item is STOP:
                    stop = True
                    break
                if self.error is None:
                    try:
                        self._write(item)
                    except OSError as exc:
                        self.error = f"could not write {self.part}: {exc}"
                        log.error("recording stopped: %s", self.error)
                if clock() - yielded > YIELD_EVERY_S:
                    time.sleep(0)  # hand the GIL to a waiting control loop now, not in 5 ms
                    yielded = clock()
        if self.error is None:
            try:
                self._release(None)
                if self.stop_reason:
                    self._writer.add_metadata(topics.META_STOPPED, {"reason": self.stop_reason})
                self._writer.finish()
                self._flush()
                self.finished = True
            except OSError as exc:
                self.error = f"could not finish {self.part}: {exc}"
                log.error("recording stopped: %s", self.error)
        try:
            self._file.close()  # releases the flock
        except OSError as exc:
            self.error = self.error or f"could not close {self.part}: {exc}"

    def _channel(self, topic: str) -> int:
        cid = self._channels.get(topic)
        if cid is None:
            schema_name, message_encoding = topics.TOPIC_SCHEMAS[topic]
            sid = self._schemas.get(schema_name)
            if sid is None:
                encoding, data = schema_payload(schema_name)
                sid = self._writer.register_schema(schema_name, encoding, data)
                self._schemas[schema_name] = sid
            cid = self._writer.register_channel(topic, message_encoding, sid)
            self._channels[topic] = cid
        return cid

    def _hold(self, topic: str, t_ns: int, data: bytes) -> None:
        """Queue one encoded message (log time t_ns) and write those older than the window."""
        heapq.heappush(self._held, (t_ns, next(self._seq), topic, data))
        self._newest_ns = max(self._newest_ns, t_ns)
        self._release(self._newest_ns - self._window_ns)

    def _release(self, upto_ns: int | None) -> None:
        held = self._held
        while held and (upto_ns is None or held[0][0] <= upto_ns):
            t_ns, _, topic, data = heapq.heappop(held)
            self._put(topic, t_ns, data)

    def _put(self, topic: str, t_ns: int, data: bytes) -> None:
        log_ns = t_ns
        if t_ns < self._last_ns:  # later than the reorder window: logged now, published then
            log_ns = self._last_ns
            self.late_messages += 1
            if self.late_messages == 1:
                log.warning(
                    "%s arrived %.0f ms after newer messages (reorder window %.0f ms); "
                    "its log time is the time it was written",
                    topic,
                    (self._last_ns - t_ns) / 1e6,
                    self._window_ns / 1e6,
                )
        if self._chunk_t0 is not None and log_ns - self._chunk_t0 >= self._chunk_span_ns:
            self._writer.flush()  # close the chunk before it would span chunk_max_duration_s
            self._flush()
            self._chunk_t0 = None
        self._writer.add_message(self._channel(topic), log_ns, data, t_ns)
        self._last_ns = log_ns
        self.messages_written += 1
        self.bytes_written += len(data)
        if self._chunk_t0 is None:
            self._chunk_t0 = log_ns

    def _flush(self) -> None:
        self._file.flush()
        if self.config.fsync:
            os.fsync(self._file.fileno())

    def _write(self, item: tuple[Any, ...]) -> None:
        kind, topic = item[0], item[1]
        t_ns = self._origin_ns + item[2]  # simulated ns -> wall-clock log time
        cfg = self.config
        if kind == "joints":
            self._hold(topic, t_ns, codec.encode_joints(t_ns, *item[3:]))
        elif kind == "image":
            frame_id, rgb = item[3], item[4]
            data = codec.encode_image(t_ns, frame_id, rgb, cfg.image_format, cfg.jpeg_quality)
            self._hold(topic, t_ns, data)
        elif kind == "raw":
            data = codec.encode_raw(t_ns, topic, item[3], item[4], cfg.raw_format)
            self._hold(topic, t_ns, data)
        elif kind == "calibration":
            self._hold(topic, t_ns, codec.encode_calibration(t_ns, *item[3:]))
        elif kind == "tf":
            self._hold(topic, t_ns, codec.encode_transforms(t_ns, item[3]))
        elif kind == "action":
            self._hold(topic, t_ns, codec.encode_action(item[3]))
        elif kind == "safety":
            self._hold(topic, t_ns, codec.encode_safety(*item[3:]))
        elif kind == "robot":
            self._hold(topic, t_ns, encode_scene(t_ns, item[3]))
        else:  # pragma: no cover - internal misuse
            raise AssertionError(f"unknown queue item kind {kind!r}")

    # ---- producer side ------------------------------------------------------------------

    def submit(self, item: tuple[Any, ...], nbytes: int) -> bool:
        return self.backlog.put(item, nbytes, block=self.config.on_backlog == "block")

    def close(self, timeout_s: float = 120.0) -> None:
        """Drain the queue, write the summary, close the file. Safe to call twice."""
        if self._thread.is_alive():
            self.backlog.put(STOP, 0, block=True)
            deadline = time.monotonic() + timeout_s
            while self._thread.is_alive() and time.monotonic() < deadline:
                self._thread.join(0.1)
            if self._thread.is_alive():
                self.error = self.error or f"the writer of {self.part} did not finish in time"

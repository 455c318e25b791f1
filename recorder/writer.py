"""EpisodeWriter: one MCAP file written from a queue on its own thread.

The producer (control loop, sensor thread) only copies its arrays into the queue; encoding
(protobuf, JPEG), zstd compression and disk writes happen here. Chunks close every
`chunk_max_duration_s` of log time and are flushed to the OS at once, so a SIGKILL loses at most
the open chunk. A write error (disk full) stops the thread and leaves the `.part` for repair.
"""

from __future__ import annotations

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

    def _put(self, topic: str, t_ns: int, data: bytes) -> None:
        self._writer.add_message(self._channel(topic), t_ns, data, t_ns)
        self.messages_written += 1
        self.bytes_written += len(data)
        if self._chunk_t0 is None:
            self._chunk_t0 = t_ns
        elif t_ns - self._chunk_t0 >= self._chunk_span_ns:
            self._writer.flush()
            self._flush()
            self._chunk_t0 = None

    def _flush(self) -> None:
        self._file.flush()
        if self.config.fsync:
            os.fsync(self._file.fileno())

    def _write(self, item: tuple[Any, ...]) -> None:
        kind, topic, t_ns = item[0], item[1], item[2]
        cfg = self.config
        if kind == "joints":
            self._put(topic, t_ns, codec.encode_joints(t_ns, *item[3:]))
        elif kind == "image":
            frame_id, rgb = item[3], item[4]
            data = codec.encode_image(t_ns, frame_id, rgb, cfg.image_format, cfg.jpeg_quality)
            self._put(topic, t_ns, data)
        elif kind == "raw":
            self._put(topic, t_ns, codec.encode_raw(t_ns, item[3], item[4]))
        elif kind == "calibration":
            self._put(topic, t_ns, codec.encode_calibration(t_ns, *item[3:]))
        elif kind == "tf":
            self._put(topic, t_ns, codec.encode_transforms(t_ns, item[3]))
        elif kind == "action":
            self._put(topic, t_ns, codec.encode_action(item[3]))
        elif kind == "safety":
            self._put(topic, t_ns, codec.encode_safety(*item[3:]))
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

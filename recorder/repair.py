"""Recover the completed chunks of a truncated episode (SIGKILL, disk full) into a new file.

The original is never deleted: it moves to `damaged/` once the recovered copy is written.
The copy carries a `recovery` metadata record, so the catalog marks it as recovered.
"""

from __future__ import annotations

import datetime as dt
import logging
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path

import zstandard
from mcap.exceptions import McapError
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from recorder import files, topics

log = logging.getLogger(__name__)

_READ_ERRORS = (McapError, EOFError, struct.error, ValueError, zlib.error, zstandard.ZstdError)


@dataclass(frozen=True)
class Recovery:
    """What repair_file() did. path: the recovered episode (None if nothing was recoverable)."""

    source: Path
    original_moved_to: Path
    path: Path | None
    messages: int
    first_log_time_ns: int
    last_log_time_ns: int
    stopped_at: str

    @property
    def recovered_s(self) -> float:
        """Span of the recovered messages [s]."""
        return max(0, self.last_log_time_ns - self.first_log_time_ns) / 1e9


def _copy_records(src: Path, out: Writer) -> tuple[int, int, int, str]:
    """Stream every record of complete chunks into `out`; (messages, first t, last t, why end)."""
    schema_map: dict[int, int] = {}
    channel_map: dict[int, int] = {}
    n, first_t, last_t = 0, -1, 0
    with open(src, "rb") as f:
        try:
            for rec in StreamReader(f, validate_crcs=True).records:
                if isinstance(rec, Schema):
                    if rec.id not in schema_map:
                        schema_map[rec.id] = out.register_schema(rec.name, rec.encoding, rec.data)
                elif isinstance(rec, Channel):
                    if rec.id not in channel_map:
                        channel_map[rec.id] = out.register_channel(
                            rec.topic,
                            rec.message_encoding,
                            schema_map.get(rec.schema_id, 0),
                            dict(rec.metadata),
                        )
                elif isinstance(rec, Message) and rec.channel_id in channel_map:
                    out.add_message(
                        channel_map[rec.channel_id], rec.log_time, rec.data, rec.publish_time
                    )
                    n += 1
                    first_t = rec.log_time if first_t < 0 else min(first_t, rec.log_time)
                    last_t = max(last_t, rec.log_time)
                elif isinstance(rec, Metadata) and rec.name != topics.META_RECOVERY:
                    out.add_metadata(rec.name, dict(rec.metadata))
        except _READ_ERRORS as exc:
            why = f"{type(exc).__name__} after the last complete record"
            return n, max(first_t, 0), last_t, why
    return n, max(first_t, 0), last_t, "end of file"


def repair_file(src: Path) -> Recovery:
    """Recover `src` (a truncated `.mcap` or a crashed `.mcap.part`) next to it."""
    root = src.parent
    eid = files.episode_id(src)
    tmp = root / (eid + ".mcap.recovering")
    with open(tmp, "wb") as f:
        out = Writer(f, compression=CompressionType.ZSTD)
        out.start(profile=topics.MCAP_PROFILE, library="safenight-recorder (repair)")
        n, first_t, last_t, why = _copy_records(src, out)
        out.add_metadata(
            topics.META_RECOVERY,
            {
                "recovered": "true",
                "source": src.name,
                "source_bytes": str(src.stat().st_size),
                "messages": str(n),
                "last_log_time_ns": str(last_t),
                "stopped_at": why,
                "repaired_at": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
            },
        )
        out.finish()
    moved = files.move_aside(src, files.DAMAGED)
    if n == 0:
        files.move_aside(tmp, files.DAMAGED)
        log.warning("%s: no complete chunk to recover; original kept at %s", src.name, moved)
        return Recovery(src, moved, None, 0, 0, 0, why)
    final = files.publish(tmp, eid)
    rec = Recovery(src, moved, final, n, first_t, last_t, why)
    log.info("%s: recovered %d messages, %.3f s, into %s", src.name, n, rec.recovered_s, final)
    return rec

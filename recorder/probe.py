"""Probe one episode file cheaply (summary + metadata only) and say what is wrong with it."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Metadata

from recorder import files, topics
from recorder.metadata import EpisodeMeta

MAGIC = b"\x89MCAP0\r\n"


@dataclass(frozen=True)
class EpisodeInfo:
    """A probed episode. `problem` is None for a healthy file; messages: topic -> count."""

    path: Path
    episode_id: str
    meta: EpisodeMeta | None = None
    messages: dict[str, int] = field(default_factory=dict)
    schemas: dict[str, str] = field(default_factory=dict)  # topic -> schema name
    start_ns: int = 0
    end_ns: int = 0
    recovered: bool = False
    stopped: str = ""
    problem: str | None = None
    repairable: bool = False
    foreign: str = ""  # a sound MCAP another program wrote: what the studio can use from it

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) / 1e9 if self.messages else 0.0


def _metadata(reader: SeekingReader) -> dict[str, dict[str, str]]:
    out: dict[str, dict[str, str]] = {}
    for rec in reader.iter_metadata():
        if isinstance(rec, Metadata):
            out[rec.name] = dict(rec.metadata)
    return out


def probe(path: Path) -> EpisodeInfo:
    """Never raises for a bad file: the problem is in `.problem` with what to do about it."""
    eid = files.episode_id(path)
    try:
        size = path.stat().st_size
        with open(path, "rb") as f:
            head = f.read(len(MAGIC))
    except OSError as exc:
        return EpisodeInfo(path, eid, problem=f"cannot read: {exc}")
    if size == 0:
        return EpisodeInfo(path, eid, problem="empty file (0 bytes); nothing to recover")
    if head != MAGIC:
        return EpisodeInfo(
            path, eid, problem=f"not an MCAP file (starts with {head[:8]!r}, expected {MAGIC!r})"
        )
    truncated = EpisodeInfo(
        path,
        eid,
        problem="truncated: no summary at the end (recorder killed or disk full); "
        "run `safenight dataset check DIR --repair` to recover the completed chunks",
        repairable=True,
    )
    try:
        with open(path, "rb") as f:
            reader = SeekingReader(f)
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                return truncated
            meta_records = _metadata(reader)
    except (McapError, OSError, ValueError, EOFError, KeyError):
        return truncated
    stats = summary.statistics
    messages: dict[str, int] = {}
    schemas: dict[str, str] = {}
    for cid, ch in summary.channels.items():
        messages[ch.topic] = messages.get(ch.topic, 0) + stats.channel_message_counts.get(cid, 0)
        schema = summary.schemas.get(ch.schema_id)
        schemas[ch.topic] = schema.name if schema else ""
    problem, foreign = None, ""
    for topic, name in sorted(schemas.items()):
        if name not in topics.KNOWN_SCHEMAS:
            problem = (
                f"unknown schema {name!r} on topic {topic!r}; this recorder reads: "
                f"{sorted(topics.KNOWN_SCHEMAS)}"
            )
            break
    meta = None
    if topics.META_EPISODE in meta_records:
        try:
            meta = EpisodeMeta.from_record(meta_records[topics.META_EPISODE])
        except (ValueError, TypeError) as exc:
            problem = problem or f"bad `episode` metadata record: {exc}"
    else:  # not ours, and not broken either: say what of it the studio could use
        span_s = (stats.message_end_time - stats.message_start_time) / 1e9
        problem, foreign = None, foreign_summary(schemas, messages, span_s)
    return EpisodeInfo(
        path=path,
        episode_id=eid,
        meta=meta,
        messages=messages,
        schemas=schemas,
        start_ns=stats.message_start_time,
        end_ns=stats.message_end_time,
        recovered=topics.META_RECOVERY in meta_records,
        stopped=meta_records.get(topics.META_STOPPED, {}).get("reason", ""),
        problem=problem,
        foreign=foreign,
    )


def foreign_summary(schemas: dict[str, str], messages: dict[str, int], span_s: float) -> str:
    """One line on an MCAP that this recorder did not write: what the studio reads of it."""
    known = sorted(t for t, name in schemas.items() if name in topics.KNOWN_SCHEMAS)
    unknown = sorted(f"{t} ({schemas[t] or 'no schema'})" for t in schemas if t not in known)
    contract = [t for t in known if topics.TOPIC_SCHEMAS.get(t, ("",))[0] == schemas[t]]
    parts = [
        f"not a Safe-Night episode (no `episode` record): {len(schemas)} topic(s), "
        f"{sum(messages.values())} messages, {span_s:.1f} s"
    ]
    if known:
        parts.append(f"schemas the studio decodes: {', '.join(known)}")
    if unknown:
        parts.append(f"not decoded: {', '.join(unknown[:4])}{' ...' if len(unknown) > 4 else ''}")
    need = [topics.SLAVE_JOINT_STATES, topics.CAMERA_RGB]
    if not all(t in contract for t in need):
        parts.append(
            "review, training and export need a Safe-Night recording "
            f"({' and '.join(need)} with their schemas, and the `episode` record)"
        )
    return "; ".join(parts)

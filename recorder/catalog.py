"""The episode catalog: SQLite (`catalog.db`, WAL) next to the recordings, rebuildable from them.

One row per finished episode. Labels, notes and trims are also kept in each episode's sidecar,
so `rebuild()` loses nothing. Parameterised queries only.
"""

from __future__ import annotations

import datetime as dt
import json
import math
import sqlite3
import threading
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from recorder import files, sidecar
from recorder.errors import CatalogError
from recorder.probe import probe

SCHEMA = """
CREATE TABLE IF NOT EXISTS episodes (
    episode_id   TEXT PRIMARY KEY,
    path         TEXT NOT NULL,
    scenario     TEXT NOT NULL,
    prompt       TEXT NOT NULL,
    seed         INTEGER NOT NULL,
    lighting     TEXT NOT NULL,
    operator     TEXT NOT NULL,
    end_effector TEXT NOT NULL,
    variant      TEXT NOT NULL,
    duration_s   REAL NOT NULL,
    frames       TEXT NOT NULL,
    label        TEXT NOT NULL CHECK (label IN ('success', 'failure', 'unlabelled')),
    note         TEXT NOT NULL,
    trim_start_s REAL,
    trim_end_s   REAL,
    created      TEXT NOT NULL,
    recovered    INTEGER NOT NULL,
    size_bytes   INTEGER NOT NULL
)
"""
COLUMNS = (
    "episode_id, path, scenario, prompt, seed, lighting, operator, end_effector, variant, "
    "duration_s, frames, label, note, trim_start_s, trim_end_s, created, recovered, size_bytes"
)


@dataclass(frozen=True)
class EpisodeRow:
    """One catalog row. path is relative to the dataset folder; messages: topic -> count."""

    episode_id: str
    path: str
    scenario: str
    prompt: str
    seed: int
    lighting: str
    operator: str
    end_effector: str
    variant: str
    duration_s: float
    messages: dict[str, int] = field(default_factory=dict)
    label: str = sidecar.UNLABELLED
    note: str = ""
    trim_start_s: float | None = None
    trim_end_s: float | None = None
    created: str = ""
    recovered: bool = False
    size_bytes: int = 0

    @classmethod
    def from_sql(cls, r: tuple) -> EpisodeRow:  # type: ignore[type-arg]
        names = [c.strip() for c in COLUMNS.split(",")]
        values = dict(zip(names, r, strict=True))
        values["messages"] = json.loads(values.pop("frames"))
        values["recovered"] = bool(values["recovered"])
        return cls(**values)

    def to_sql(self) -> tuple:  # type: ignore[type-arg]
        return (
            *(self.episode_id, self.path, self.scenario, self.prompt, self.seed, self.lighting),
            *(self.operator, self.end_effector, self.variant, self.duration_s),
            json.dumps(self.messages, sort_keys=True),
            *(self.label, self.note, self.trim_start_s, self.trim_end_s, self.created),
            int(self.recovered),
            self.size_bytes,
        )


class Catalog:
    """Episode rows of one dataset folder. Safe to share across threads and processes."""

    def __init__(self, root: Path, conn: sqlite3.Connection) -> None:
        self.root = root
        self._conn = conn
        self._lock = threading.Lock()

    @classmethod
    def open(cls, root: str | Path) -> Catalog:
        root = Path(root)
        root.mkdir(parents=True, exist_ok=True)
        conn = sqlite3.connect(root / files.CATALOG, timeout=10.0, check_same_thread=False)
        conn.execute("PRAGMA journal_mode=WAL")
        conn.execute("PRAGMA busy_timeout=10000")
        with conn:
            conn.execute(SCHEMA)
        return cls(root, conn)

    def close(self) -> None:
        with self._lock:
            self._conn.close()

    def __enter__(self) -> Catalog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- rows -----------------------------------------------------------------------------

    def index_file(self, path: Path, *, note: str = "") -> EpisodeRow:
        """Probe a finished episode and upsert its row; labels come from its sidecar."""
        info = probe(path)
        if info.problem or info.meta is None:
            raise CatalogError(f"{path.name}: {info.problem or info.foreign}")
        labels = sidecar.read(path)
        if labels is None:
            labels = sidecar.Labels(note=note)
            if note:
                sidecar.write(path, labels.touched())
        created = dt.datetime.fromtimestamp(path.stat().st_mtime, dt.timezone.utc)
        m = info.meta
        row = EpisodeRow(
            *(info.episode_id, path.name, m.scenario, labels.prompt or m.prompt, m.seed),
            m.lighting,
            *(m.operator, m.end_effector, m.variant or m.checkpoint, info.duration_s),
            messages=dict(info.messages),
            label=labels.label,
            note=labels.note,
            trim_start_s=labels.trim_start_s,
            trim_end_s=labels.trim_end_s,
            created=m.start_time or created.isoformat(timespec="seconds"),
            recovered=info.recovered,
            size_bytes=path.stat().st_size,
        )
        self._exec(
            f"INSERT OR REPLACE INTO episodes ({COLUMNS}) VALUES ({', '.join('?' * 18)})",
            row.to_sql(),
        )
        return row

    def rows(self, *, label: str | None = None) -> list[EpisodeRow]:
        sql = f"SELECT {COLUMNS} FROM episodes"
        args: tuple[str, ...] = ()
        if label is not None:
            sql, args = sql + " WHERE label = ?", (label,)
        with self._lock:
            found = self._conn.execute(sql + " ORDER BY episode_id", args).fetchall()
        return [EpisodeRow.from_sql(r) for r in found]

    def resolve(self, ref: str) -> str:
        """Episode id from `episode_000003`, `episode_000003.mcap` or `3`."""
        ref = files.episode_id(Path(ref))
        return files.episode_name(int(ref)) if ref.isdigit() else ref

    def get(self, ref: str) -> EpisodeRow:
        eid = self.resolve(ref)
        with self._lock:
            r = self._conn.execute(
                f"SELECT {COLUMNS} FROM episodes WHERE episode_id = ?", (eid,)
            ).fetchone()
        if r is None:
            known = [row.episode_id for row in self.rows()]
            shown = ", ".join(known[:5]) + (" ..." if len(known) > 5 else "")
            raise CatalogError(
                f"no episode {ref!r} in {self.root}; known: {shown or 'none'} "
                "(run `safenight dataset check DIR --rebuild` if files are missing from the list)"
            )
        return EpisodeRow.from_sql(r)

    def set_label(self, ref: str, label: str, *, note: str | None = None) -> EpisodeRow:
        row = self.get(ref)
        labels = self._labels(row).touched(label=label, **({} if note is None else {"note": note}))
        return self._store_labels(row, labels)

    def set_trim(self, ref: str, start_s: float | None, end_s: float | None) -> EpisodeRow:
        row = self.get(ref)
        accepted = "accepted: 0 <= start < end <= duration"
        for name, v in (("start", start_s), ("end", end_s)):
            if v is not None and not (math.isfinite(v) and v >= 0.0):
                raise CatalogError(f"trim {name} {v} s is not a time in the episode; {accepted}")
        if start_s is not None and start_s >= row.duration_s:
            raise CatalogError(
                f"trim start {start_s} s is past the end of {row.episode_id} "
                f"({row.duration_s:.3f} s); {accepted}"
            )
        if end_s is not None and end_s > row.duration_s + 1e-9:
            raise CatalogError(
                f"trim end {end_s} s is past the end of {row.episode_id} "
                f"({row.duration_s:.3f} s); {accepted}"
            )

        labels = self._labels(row).touched(trim_start_s=start_s, trim_end_s=end_s)
        return self._store_labels(row, labels)

    def set_prompt(self, ref: str, prompt: str) -> EpisodeRow:
        """Replace the episode's task prompt (training and export read the row's prompt). The
        recorded one stays in the MCAP file; the edit lives in the sidecar, like the labels."""
        row = self.get(ref)
        try:
            text = sidecar.check_prompt(prompt)
        except ValueError as exc:
            raise CatalogError(str(exc)) from None
        return self._store_labels(row, self._labels(row).touched(prompt=text))

    def remove(self, ref: str) -> None:
        self._exec("DELETE FROM episodes WHERE episode_id = ?", (self.resolve(ref),))

    def rebuild(self, paths: Iterable[Path]) -> tuple[list[EpisodeRow], list[str]]:
        """Drop every row and re-index `paths`; returns (rows, problems as one line each)."""
        self._exec("DELETE FROM episodes", ())
        rows, problems = [], []
        for path in paths:
            try:
                rows.append(self.index_file(path))
            except CatalogError as exc:
                problems.append(str(exc))
        return rows, problems

    # ---- internals ----------------------------------------------------------------------

    def _labels(self, row: EpisodeRow) -> sidecar.Labels:
        current = sidecar.read(self.root / row.path)
        prompt = current.prompt if current is not None else None
        return sidecar.Labels(row.label, row.note, row.trim_start_s, row.trim_end_s, prompt=prompt)

    def _store_labels(self, row: EpisodeRow, labels: sidecar.Labels) -> EpisodeRow:
        sidecar.write(self.root / row.path, labels)
        self._exec(
            "UPDATE episodes SET label = ?, note = ?, trim_start_s = ?, trim_end_s = ?, "
            "prompt = COALESCE(?, prompt) WHERE episode_id = ?",
            (
                *(labels.label, labels.note, labels.trim_start_s, labels.trim_end_s),
                *(labels.prompt, row.episode_id),
            ),
        )
        return self.get(row.episode_id)

    def _exec(self, sql: str, args: tuple) -> None:  # type: ignore[type-arg]
        with self._lock, self._conn:
            self._conn.execute(sql, args)

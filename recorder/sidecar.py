"""Label sidecars: `episode_NNNNNN.labels.json` next to each episode, so labels survive the loss
or rebuild of catalog.db. Written atomically (temp file + rename)."""

from __future__ import annotations

import datetime as dt
import json
import os
from dataclasses import asdict, dataclass, replace
from pathlib import Path

from recorder import files
from recorder.errors import RecorderInputError

SUCCESS = "success"
FAILURE = "failure"
UNLABELLED = "unlabelled"
LABELS = (SUCCESS, FAILURE, UNLABELLED)


@dataclass(frozen=True)
class Labels:
    """A person's verdict on one episode. trim_*_s: kept window [s from start]; None = edge."""

    label: str = UNLABELLED
    note: str = ""
    trim_start_s: float | None = None
    trim_end_s: float | None = None
    updated: str = ""
    prompt: str | None = None  # an edited task prompt; None: the one recorded in the episode

    def __post_init__(self) -> None:
        if self.label not in LABELS:
            raise RecorderInputError(f"label {self.label!r}; accepted: {list(LABELS)}")
        s, e = self.trim_start_s, self.trim_end_s
        if s is not None and s < 0:
            raise RecorderInputError(f"trim start {s!r} s; accepted: >= 0")
        if s is not None and e is not None and e <= s:
            raise RecorderInputError(f"trim end {e!r} s must be after trim start {s!r} s")
        if self.prompt is not None:
            check_prompt(self.prompt)

    def touched(self, **changes: object) -> Labels:
        now = dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds")
        return replace(self, **changes, updated=now)  # type: ignore[arg-type]


MAX_PROMPT_CHARS = 200


def check_prompt(prompt: str) -> str:
    """`prompt` stripped, or ValueError naming what is accepted."""
    text = prompt.strip()
    if not text or len(text) > MAX_PROMPT_CHARS or any(c in text for c in "\r\n\t"):
        raise RecorderInputError(
            f"prompt {prompt[:40]!r}; accepted: one line of 1-{MAX_PROMPT_CHARS} characters"
        )
    return text


def read(mcap: Path) -> Labels | None:
    """The sidecar of `mcap`, or None if there is none (or it is unreadable)."""
    path = files.sidecar_path(mcap)
    try:
        raw = json.loads(path.read_text())
        return Labels(
            label=str(raw.get("label", UNLABELLED)),
            note=str(raw.get("note", "")),
            trim_start_s=raw.get("trim_start_s"),
            trim_end_s=raw.get("trim_end_s"),
            updated=str(raw.get("updated", "")),
            prompt=None if raw.get("prompt") is None else str(raw["prompt"]),
        )
    except (OSError, ValueError, TypeError, AttributeError):
        return None


def write(mcap: Path, labels: Labels) -> Path:
    path = files.sidecar_path(mcap)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(asdict(labels), indent=1) + "\n")
    os.replace(tmp, path)
    return path

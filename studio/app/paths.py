"""The studio's data directory, and validation of every name typed in the browser.

DATA/episodes/       teleoperated demonstrations (a recorder dataset folder)
DATA/replays/        recorded policy rollouts (a recorder dataset folder, with /safety/filter)
DATA/runs/NAME/      training runs (`safenight train --out`), NAME typed in the Train tab
DATA/exports/NAME/   LeRobot exports, NAME typed in the Dataset tab

A typed name is one path component of letters, digits, `_`, `-` and `.` (not starting with a
dot); the resolved path must stay inside DATA. Notes and prompts are free text but bounded and
printable; they are stored as data, never used in paths.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from studio.errors import StudioError

NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
MAX_NOTE_CHARS = 500


@dataclass(frozen=True)
class DataDir:
    root: Path

    @classmethod
    def at(cls, root: str | Path) -> DataDir:
        root = Path(root).expanduser().resolve()
        for sub in ("episodes", "replays", "runs", "exports"):
            (root / sub).mkdir(parents=True, exist_ok=True)
        return cls(root)

    @property
    def episodes(self) -> Path:
        return self.root / "episodes"

    @property
    def replays(self) -> Path:
        return self.root / "replays"

    @property
    def runs(self) -> Path:
        return self.root / "runs"

    @property
    def exports(self) -> Path:
        return self.root / "exports"

    def child(self, parent: Path, name: str) -> Path:
        """`parent / name` for a name typed in the browser; raises StudioError if unsafe."""
        name = name.strip()
        if not NAME_RE.match(name) or ".." in name:
            raise StudioError(
                f"Invalid name {name!r}: use 1-64 letters, digits, '_', '-' or '.', "
                "not starting with '.'"
            )
        path = (parent / name).resolve()
        if path.parent != parent.resolve() or not path.is_relative_to(self.root):
            raise StudioError(f"Invalid name {name!r}: it leaves the data directory")
        return path


def clean_text(text: str, *, what: str = "note") -> str:
    """Bounded printable text (newlines allowed) or StudioError."""
    if len(text) > MAX_NOTE_CHARS:
        raise StudioError(f"The {what} is {len(text)} characters; at most {MAX_NOTE_CHARS}")
    if any(not (c.isprintable() or c in "\n\t") for c in text):
        raise StudioError(f"The {what} contains control characters")
    return text.strip()

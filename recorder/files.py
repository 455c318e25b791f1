"""Dataset folder layout: episode names, in-progress files, trash/ and damaged/.

DIR/episode_000012.mcap          a finished episode
DIR/episode_000012.labels.json   its label sidecar (survives a catalog rebuild)
DIR/episode_000013.mcap.part     being recorded (flock-ed by the recorder) or crashed
DIR/catalog.db                   the SQLite catalog (rebuildable)
DIR/trash/                       deleted episodes (never removed by the studio)
DIR/damaged/                     originals of repaired files (never removed by the studio)
"""

from __future__ import annotations

import errno
import fcntl
import os
import re
import shutil
from pathlib import Path

EPISODE_RE = re.compile(r"^episode_(\d{6,})\.mcap(\.part)?$")
PART_SUFFIX = ".part"
SIDECAR_SUFFIX = ".labels.json"
TRASH = "trash"
DAMAGED = "damaged"
CATALOG = "catalog.db"


def episode_name(index: int) -> str:
    return f"episode_{index:06d}"


def episode_files(root: Path) -> list[Path]:
    """Finished episodes and in-progress/crashed `.mcap.part` files, sorted by name."""
    if not root.is_dir():
        return []
    return sorted(p for p in root.iterdir() if p.is_file() and p.name.endswith((".mcap", ".part")))


def episode_id(path: Path) -> str:
    name = path.name
    for suffix in (PART_SUFFIX, ".mcap"):
        name = name.removesuffix(suffix)
    return name


def sidecar_path(mcap: Path) -> Path:
    return mcap.with_name(episode_id(mcap) + SIDECAR_SUFFIX)


def _indices(folder: Path) -> list[int]:
    if not folder.is_dir():
        return []
    return [int(m.group(1)) for p in folder.iterdir() if (m := EPISODE_RE.match(p.name))]


def next_index(root: Path) -> int:
    """One past the largest index ever used here (trash and damaged count: no reuse)."""
    used = _indices(root) + _indices(root / TRASH) + _indices(root / DAMAGED)
    return max(used, default=-1) + 1


def claim_part(root: Path) -> tuple[Path, int]:
    """Create and lock a new `.mcap.part`; returns (path, fd). Never reuses a name."""
    root.mkdir(parents=True, exist_ok=True)
    for _ in range(1000):
        path = root / (episode_name(next_index(root)) + ".mcap" + PART_SUFFIX)
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_RDWR, 0o644)
        except FileExistsError:
            continue
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return path, fd
    raise OSError(errno.EEXIST, f"could not claim a new episode name in {root}")


def publish(part: Path, eid: str | None = None) -> Path:
    """Give a finished `.part` its final name without ever overwriting an existing episode."""
    root = part.parent
    target = root / ((eid or episode_id(part)) + ".mcap")
    for _ in range(1000):
        try:
            os.link(part, target)
        except FileExistsError:
            target = root / (episode_name(next_index(root)) + ".mcap")
            continue
        part.unlink()
        return target
    raise OSError(errno.EEXIST, f"could not publish {part}")


def is_locked(path: Path) -> bool:
    """True while a live recorder holds the file (crashed recorders release the lock)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)
    return False


def move_aside(path: Path, folder_name: str) -> Path:
    """Move a file into root/<folder_name>/ keeping its name (suffixing on a clash)."""
    folder = path.parent / folder_name
    folder.mkdir(exist_ok=True)
    target = folder / path.name
    n = 1
    while target.exists():
        target = folder / f"{path.name}.{n}"
        n += 1
    shutil.move(str(path), target)
    return target

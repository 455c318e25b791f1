"""Dataset: one recordings folder as the CLI and the studio's Dataset tab see it.

Lists episodes (indexing files the catalog has not seen), labels, trims, deletes to `trash/`,
and runs check / repair / rebuild. Nothing here ever removes a file.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

from recorder import files, maintenance, sidecar
from recorder.catalog import Catalog, EpisodeRow
from recorder.errors import RecorderError
from recorder.maintenance import Finding
from recorder.probe import EpisodeInfo, probe
from recorder.repair import Recovery


class Dataset:
    """A folder of episodes with its catalog. Use as a context manager or call close()."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.catalog = Catalog.open(root)

    @classmethod
    def open(cls, root: str | Path, *, create: bool = False) -> Dataset:
        root = Path(root)
        if not root.is_dir() and not create:
            raise RecorderError(
                f"no dataset folder {str(root)!r}; give a folder that holds episodes"
            )
        return cls(root)

    def close(self) -> None:
        self.catalog.close()

    def __enter__(self) -> Dataset:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def episodes(self, *, label: str | None = None) -> tuple[list[EpisodeRow], list[Finding]]:
        """(rows, files needing attention). New healthy files are indexed on the way."""
        attention = maintenance.sync(self.root, self.catalog)
        return self.catalog.rows(label=label), attention

    def path(self, row: EpisodeRow) -> Path:
        return self.root / row.path

    def adopt(self, data: bytes, labels: sidecar.Labels | None = None) -> EpisodeRow:
        """Add a finished episode recorded elsewhere (on another node of a cluster), given its
        file's bytes and labels, under the next free name: never over an existing episode. A
        file that is not a whole episode is refused and nothing is left behind."""
        try:
            part, fd = files.claim_part(self.root)
        except OSError as exc:
            raise RecorderError(f"cannot add an episode to {str(self.root)!r} ({exc})") from None
        try:
            with open(fd, "wb", closefd=True) as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
            info = probe(part)
            if info.problem or info.meta is None:
                raise RecorderError(
                    f"the episode to adopt is not a whole Safe-Night episode "
                    f"({info.problem or info.foreign})"
                )
            path = files.publish(part)
        except OSError as exc:  # a full disk, a lost mount
            part.unlink(missing_ok=True)
            raise RecorderError(f"cannot add an episode to {str(self.root)!r} ({exc})") from None
        except BaseException:
            part.unlink(missing_ok=True)
            raise
        if labels is not None:
            sidecar.write(path, labels)
        return self.catalog.index_file(path)

    def show(self, ref: str) -> tuple[EpisodeRow, EpisodeInfo]:
        row = self.catalog.get(ref)
        return row, probe(self.path(row))

    def foreign(self, ref: str) -> EpisodeInfo | None:
        """The probe of `ref` (a file name in the folder, `.mcap` optional) if another program
        wrote it, else None."""
        name = Path(ref).name
        for candidate in (self.root / name, self.root / f"{name}.mcap"):
            if candidate.is_file() and candidate.name.endswith(".mcap"):
                info = probe(candidate)
                return info if info.foreign else None
        return None

    def label(self, ref: str, *, success: bool, note: str | None = None) -> EpisodeRow:
        return self.catalog.set_label(
            ref, sidecar.SUCCESS if success else sidecar.FAILURE, note=note
        )

    def trim(self, ref: str, start_s: float | None, end_s: float | None) -> EpisodeRow:
        return self.catalog.set_trim(ref, start_s, end_s)

    def set_prompt(self, ref: str, prompt: str) -> EpisodeRow:
        return self.catalog.set_prompt(ref, prompt)

    def delete(self, ref: str) -> Path:
        """Move the episode (and its sidecar) to trash/; returns where it went."""
        row = self.catalog.get(ref)
        mcap = self.path(row)
        side = files.sidecar_path(mcap)
        moved = files.move_aside(mcap, files.TRASH)
        if side.exists():
            files.move_aside(side, files.TRASH)
        self.catalog.remove(row.episode_id)
        return moved

    def check(self) -> list[Finding]:
        return maintenance.check(self.root, self.catalog)

    def repair(self, progress: Callable[[Path], None] | None = None) -> list[Recovery]:
        return maintenance.repair(self.root, self.catalog, progress)

    def rebuild(self) -> tuple[int, list[str]]:
        return maintenance.rebuild(self.root, self.catalog)

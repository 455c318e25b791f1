"""`dataset check`: find what is wrong in a dataset folder, repair it, rebuild the catalog."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from recorder import files
from recorder.catalog import Catalog
from recorder.errors import CatalogError
from recorder.probe import probe
from recorder.repair import Recovery, repair_file

OK, IN_PROGRESS, PROBLEM, FOREIGN = "ok", "recording", "problem", "foreign"


@dataclass(frozen=True)
class Finding:
    """One file's state. message: one line saying what is wrong and what to do."""

    path: Path
    status: str
    message: str
    repairable: bool = False


def check(root: Path, catalog: Catalog | None = None) -> list[Finding]:
    """Every episode file's state, plus catalog rows whose file is gone. Never raises."""
    out: list[Finding] = []
    for path in files.episode_files(root):
        if path.name.endswith(files.PART_SUFFIX):
            if files.is_locked(path):
                out.append(Finding(path, IN_PROGRESS, "being recorded by a running recorder"))
            else:
                out.append(
                    Finding(
                        path,
                        PROBLEM,
                        "unfinished recording (the recorder was killed); run "
                        "`safenight dataset check DIR --repair` to recover its completed chunks",
                        repairable=True,
                    )
                )
            continue
        info = probe(path)
        if info.problem:
            out.append(Finding(path, PROBLEM, info.problem, info.repairable))
        elif info.foreign:  # another program's MCAP: left alone, never catalogued
            out.append(Finding(path, FOREIGN, info.foreign))
        else:
            note = " (recovered)" if info.recovered else ""
            out.append(
                Finding(
                    path,
                    OK,
                    f"{info.duration_s:.2f} s, {sum(info.messages.values())} messages{note}",
                )
            )
    if catalog is not None:
        on_disk = {f.path.name for f in out}
        for row in catalog.rows():
            if row.path not in on_disk:
                out.append(
                    Finding(
                        root / row.path,
                        PROBLEM,
                        "in the catalog but the file is gone; run "
                        "`safenight dataset check DIR --rebuild`",
                    )
                )
    return out


def repair(
    root: Path, catalog: Catalog, progress: Callable[[Path], None] | None = None
) -> list[Recovery]:
    """Recover every repairable file; recovered episodes enter the catalog as recovered."""
    done = []
    for finding in check(root):
        if not finding.repairable:
            continue
        if progress is not None:
            progress(finding.path)
        rec = repair_file(finding.path)
        if rec.path is not None:
            catalog.index_file(rec.path)
        done.append(rec)
    return done


def healthy_files(root: Path) -> list[Path]:
    return [f.path for f in check(root) if f.status == OK]


def rebuild(root: Path, catalog: Catalog) -> tuple[int, list[str]]:
    """Re-create every row from the files and their label sidecars; (rows, problems)."""
    rows, problems = catalog.rebuild(healthy_files(root))
    return len(rows), problems


def sync(root: Path, catalog: Catalog) -> list[Finding]:
    """Index healthy files missing from the catalog; returns the findings that need attention
    (status PROBLEM) and the other programs' MCAP files in the folder (status FOREIGN)."""
    known = {row.path for row in catalog.rows()}
    attention = []
    for finding in check(root):
        if finding.status == OK and finding.path.name not in known:
            try:
                catalog.index_file(finding.path)
            except CatalogError as exc:
                attention.append(Finding(finding.path, PROBLEM, str(exc)))
        elif finding.status in (PROBLEM, FOREIGN):
            attention.append(finding)
    return attention

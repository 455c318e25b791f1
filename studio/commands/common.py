"""What the evaluation commands share: their progress bars, checks of common options, the
command line as the report prints it, and writing a report's Markdown into docs/."""

from __future__ import annotations

import argparse
import shlex
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from studio.errors import StudioError
from studio.eval.cases import HELD_OUT_SEED

HELD_OUT_HELP = (
    f"default {HELD_OUT_SEED}: held out from the demonstrations' seeds, which count from 0"
)


def command_line() -> str:
    """This command as typed, a --note's text shortened (the report prints it on its own)."""
    argv = list(sys.argv[1:])
    for i, a in enumerate(argv[:-1]):
        if a == "--note":
            argv[i + 1] = "..."
    return "safenight " + shlex.join(argv) if argv else "safenight"


def trials_text(trials: int | None, mirror_trials: int | None) -> str:
    closed = trials or 50
    return f"{closed} (rows 1-2), {mirror_trials or trials or 20} per sub-case (rows 3a-b)"


def check_jobs(args: argparse.Namespace) -> None:
    if args.jobs < 1:
        raise StudioError(f"--jobs must be at least 1, got {args.jobs}")
    if getattr(args, "time_limit", None) is not None and not args.time_limit > 0:
        raise StudioError(f"--time-limit must be > 0 seconds, got {args.time_limit}")


@contextmanager
def progress_bar(quiet: bool) -> Iterator[Any]:
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeRemainingColumn,
    )

    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[info]}"),
        TimeRemainingColumn(),
        console=Console(stderr=True),
        transient=quiet,
    ) as bar:
        yield bar


def stage_progress(bar: Any) -> Any:
    """A `(stage, done, total, info)` callback drawing one bar per stage as stages start."""
    tasks: dict[str, Any] = {}

    def progress(stage: str, done: int, total: int, info: str) -> None:
        if stage not in tasks:
            tasks[stage] = bar.add_task(stage, total=total, info="")
        bar.update(tasks[stage], completed=done, total=total, info=info)

    return progress


def tasks_bar(bar: Any, description: str, total: int) -> Any:
    task = bar.add_task(description, total=total, info="")

    def on_record(record: dict[str, Any], done: int, total: int) -> None:
        bar.update(
            task, completed=done, info=f"{record['case']} {record['variant']}: {record['outcome']}"
        )

    return on_record


def write_docs(path: Path | None, report_dir: Path) -> None:
    if path is None:
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        text = (report_dir / "results.md").read_text()
        path.write_text(
            text + f"\nFiles: `{report_dir}/results.{{csv,json,png}}`, `trials.jsonl`.\n"
        )
    except OSError as exc:
        raise StudioError(f"cannot write --docs {str(path)!r} ({exc.strerror})") from None

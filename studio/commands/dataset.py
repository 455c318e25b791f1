"""`safenight dataset ...`: list, show, label, trim, delete, check (--repair, --rebuild), export."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any

from recorder.export import FORMATS
from studio.errors import StudioError

VERBS = ("list", "show", "label", "trim", "delete", "check", "export")


def register(sub: Any) -> None:
    p = sub.add_parser("dataset", help="review, label, check and export recorded episodes")
    verbs = p.add_subparsers(dest="verb", required=True, parser_class=type(p))

    v = verbs.add_parser("list", help="one line per episode")
    v.add_argument("dir", type=Path)
    v.add_argument("--label", choices=("success", "failure", "unlabelled"))
    v.add_argument(
        "--operator",
        default=None,
        help="only episodes of this operator (e.g. correction: `safenight improve`'s takeovers)",
    )
    v.add_argument("--json", action="store_true", help="print one JSON object")

    v = verbs.add_parser("show", help="an episode's metadata, topics and labels")
    v.add_argument("dir", type=Path)
    v.add_argument("episode", help="episode id (episode_000003) or index (3)")
    v.add_argument("--json", action="store_true")

    v = verbs.add_parser("label", help="mark an episode successful or failed")
    v.add_argument("dir", type=Path)
    v.add_argument("episode")
    verdict = v.add_mutually_exclusive_group(required=True)
    verdict.add_argument("--success", action="store_true")
    verdict.add_argument("--failure", action="store_true")
    v.add_argument("--note", help="free text kept with the label")

    v = verbs.add_parser("trim", help="keep only [start, end] seconds of an episode on export")
    v.add_argument("dir", type=Path)
    v.add_argument("episode")
    v.add_argument("--start", type=float, default=None, help="[s] from the episode start")
    v.add_argument("--end", type=float, default=None, help="[s] from the episode start")

    v = verbs.add_parser("delete", help="move an episode to DIR/trash/ (nothing is removed)")
    v.add_argument("dir", type=Path)
    v.add_argument("episode")

    v = verbs.add_parser(
        "check", help="find damaged files; --repair recovers, --rebuild re-indexes"
    )
    v.add_argument("dir", type=Path)
    v.add_argument("--repair", action="store_true", help="recover truncated / crashed episodes")
    v.add_argument("--rebuild", action="store_true", help="re-create catalog.db from the files")
    v.add_argument("--json", action="store_true")

    v = verbs.add_parser("export", help="write a LeRobot dataset (v2.1 + GR00T, or v3.0)")
    v.add_argument("dir", type=Path)
    v.add_argument(
        "--format",
        required=True,
        choices=tuple(FORMATS),
        help="; ".join(f"{name}: {what}" for name, what in FORMATS.items()),
    )
    v.add_argument("--out", required=True, type=Path, help="a new (or empty) folder")
    v.add_argument("--fps", type=int, default=30, help="export rate, whole Hz (default 30)")
    v.add_argument("--all", action="store_true", help="all episodes, not only successful ones")
    v.add_argument("--views", default="rgb,thermal,depth", help="comma-separated views")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from recorder import Dataset, RecorderError

    try:
        with Dataset.open(args.dir) as ds:
            return int(globals()[f"_{args.verb}"](ds, args))
    except RecorderError as exc:
        raise StudioError(str(exc)) from exc


def _row_dict(row: Any) -> dict[str, Any]:
    return asdict(row)


def _list(ds: Any, args: argparse.Namespace) -> int:
    from recorder.maintenance import FOREIGN

    rows, attention = ds.episodes(label=args.label)
    if args.operator is not None:
        rows = [r for r in rows if r.operator == args.operator]
    if args.json:
        out = {
            "dir": str(ds.root),
            "episodes": [_row_dict(r) for r in rows],
            "problems": [
                {"file": f.path.name, "message": f.message}
                for f in attention
                if f.status != FOREIGN
            ],
            "foreign": [
                {"file": f.path.name, "message": f.message}
                for f in attention
                if f.status == FOREIGN
            ],
        }
        print(json.dumps(out))
        return 0
    for r in rows:
        flags = " recovered" if r.recovered else ""
        trim = "" if r.trim_start_s is None and r.trim_end_s is None else " trimmed"
        print(
            f"{r.episode_id}  {r.label:10s} {r.duration_s:7.2f} s  {r.scenario:10s} "
            f"{r.operator:10s} {r.prompt!r}{flags}{trim}"
        )
    if not rows:
        print(f"no episodes in {ds.root}")
    for f in attention:
        if f.status == FOREIGN:
            print(f"{f.path.name}: {f.message}")
    problems = [f for f in attention if f.status != FOREIGN]
    if problems:
        print(
            f"{len(problems)} file(s) need attention; run `safenight dataset check {ds.root}`",
            file=sys.stderr,
        )
    return 0


def _show(ds: Any, args: argparse.Namespace) -> int:
    from recorder.errors import CatalogError

    try:
        row, info = ds.show(args.episode)
    except CatalogError:
        info = ds.foreign(args.episode)
        if info is None:
            raise
        return _show_foreign(info, as_json=args.json)
    meta = asdict(info.meta) if info.meta else {}
    if args.json:
        print(json.dumps({"episode": _row_dict(row), "metadata": meta, "schemas": info.schemas}))
        return 0
    print(f"{row.episode_id}  ({ds.path(row)})")
    print(f"  label {row.label}  note {row.note!r}  trim {row.trim_start_s} .. {row.trim_end_s}")
    print(f"  duration {row.duration_s:.3f} s  recovered {row.recovered}  {row.size_bytes} bytes")
    for key, value in meta.items():
        print(f"  {key}: {value}")
    for topic, count in sorted(row.messages.items()):
        print(f"  {topic:38s} {count:8d}  {info.schemas.get(topic, '')}")
    return 0


def _show_foreign(info: Any, *, as_json: bool) -> int:
    """Another program's MCAP: what it holds and what the studio can use of it."""
    if as_json:
        out = {"file": info.path.name, "foreign": info.foreign, "schemas": info.schemas}
        print(json.dumps({**out, "messages": info.messages, "duration_s": info.duration_s}))
        return 0
    print(f"{info.path.name}: {info.foreign}")
    for topic, count in sorted(info.messages.items()):
        print(f"  {topic:38s} {count:8d}  {info.schemas.get(topic, '')}")
    return 0


def _label(ds: Any, args: argparse.Namespace) -> int:
    row = ds.label(args.episode, success=bool(args.success), note=args.note)
    print(f"{row.episode_id}: {row.label}" + (f" ({row.note})" if row.note else ""))
    return 0


def _trim(ds: Any, args: argparse.Namespace) -> int:
    row = ds.trim(args.episode, args.start, args.end)
    print(f"{row.episode_id}: trim {row.trim_start_s} .. {row.trim_end_s} s")
    return 0


def _delete(ds: Any, args: argparse.Namespace) -> int:
    moved = ds.delete(args.episode)
    print(f"moved to {moved}")
    return 0


def _check(ds: Any, args: argparse.Namespace) -> int:
    from rich.progress import Progress

    from recorder.maintenance import PROBLEM

    report: dict[str, Any] = {"dir": str(ds.root)}
    if args.repair:
        with Progress(transient=True) as bar:
            task = bar.add_task("repairing", total=None)
            recs = ds.repair(progress=lambda p: bar.update(task, description=f"repairing {p.name}"))
        report["repaired"] = [
            {
                "source": r.source.name,
                "recovered": r.path.name if r.path else None,
                "messages": r.messages,
                "recovered_s": r.recovered_s,
                "original_kept_at": str(r.original_moved_to),
            }
            for r in recs
        ]
    if args.rebuild:
        with Progress(transient=True) as bar:
            bar.add_task("rebuilding catalog.db", total=None)
            n, problems = ds.rebuild()
        report["rebuilt_rows"] = n
    findings = ds.check()
    report["files"] = [
        {"file": f.path.name, "status": f.status, "message": f.message} for f in findings
    ]
    bad = [f for f in findings if f.status == PROBLEM]
    if args.json:
        print(json.dumps(report))
        return 1 if bad else 0
    for r in report.get("repaired", []):
        got = r["recovered"] or "nothing recoverable"
        print(
            f"repaired {r['source']} -> {got}: {r['messages']} messages, "
            f"{r['recovered_s']:.3f} s (original kept at {r['original_kept_at']})"
        )
    if args.rebuild:
        print(f"catalog rebuilt: {report['rebuilt_rows']} episode(s)")
    for f in findings:
        print(f"{f.path.name}: {f.status}: {f.message}")
    if not findings:
        print(f"no episode files in {ds.root}")
    return 1 if bad else 0


def _export(ds: Any, args: argparse.Namespace) -> int:
    from rich.progress import Progress

    from recorder.export.formats import exporter
    from recorder.export.frames import ExportConfig

    labels = ("success", "failure", "unlabelled") if args.all else ("success",)
    views = tuple(v.strip() for v in args.views.split(",") if v.strip())
    cfg = ExportConfig(fps=args.fps, labels=labels, views=views)
    with Progress() as bar:
        task = bar.add_task("exporting", total=None)

        def step(row: Any, done: int, total: int) -> None:
            bar.update(task, completed=done, total=total, description=f"exported {row.episode_id}")

        summary = exporter(args.format)(ds, args.out, cfg, step)
    print(
        f"exported {summary.episodes} episode(s), {summary.frames} frames at {args.fps:g} fps "
        f"to {summary.out} ({summary.frames_per_s:.0f} frames/s)"
    )
    return 0

"""The Dataset tab's episode list: filtered, sorted, with a thumbnail of each episode's last RGB
frame, and bulk labelling of the episodes the filter shows (after a confirmation).

The filter matches words (all of them, any case) against an episode's id, scenario, variant,
lighting, label, operator and prompt: "hot_cold failure" shows the failed hot/cold episodes.
"""

from __future__ import annotations

import base64
import logging
from collections.abc import Callable
from html import escape
from pathlib import Path

import cv2
import viser

from recorder import EpisodeReader, topics
from recorder.catalog import EpisodeRow
from recorder.errors import RecorderError
from recorder.maintenance import FOREIGN
from studio.app.fields import plain

log = logging.getLogger(__name__)
THUMB_PX = 48
MAX_THUMBS = 60  # rows beyond it are listed without a picture (the list stays light)
SORTS: dict[str, tuple[Callable[[EpisodeRow], object], bool]] = {
    "newest first": (lambda r: r.episode_id, True),
    "oldest first": (lambda r: r.episode_id, False),
    "longest first": (lambda r: r.duration_s, True),
    "shortest first": (lambda r: r.duration_s, False),
    "label": (lambda r: (r.label, r.episode_id), False),
    "operator": (lambda r: (r.operator, r.episode_id), False),
    "scenario": (lambda r: (r.scenario, r.episode_id), False),
}
DEFAULT_SORT = "oldest first"


def searchable(row: EpisodeRow) -> str:
    return " ".join(
        (
            row.episode_id,
            row.scenario,
            row.variant,
            row.lighting,
            row.label,
            row.operator,
            row.prompt,
        )
    ).lower()


def shown(rows: list[EpisodeRow], text: str, sort: str) -> list[EpisodeRow]:
    """The rows whose fields hold every word of `text`, in the order `sort` names."""
    words = text.lower().split()
    keep = [r for r in rows if all(w in searchable(r) for w in words)]
    key, reverse = SORTS.get(sort, SORTS[DEFAULT_SORT])
    return sorted(keep, key=key, reverse=reverse)  # type: ignore[arg-type]


class Thumbnails:
    """Data-URI JPEGs of each episode file's last RGB frame, cached by path and size."""

    def __init__(self) -> None:
        self._cache: dict[tuple[str, int], str | None] = {}

    def get(self, path: Path) -> str | None:
        try:
            key = (str(path), path.stat().st_size)
        except OSError:
            return None
        if key not in self._cache:
            self._cache[key] = self._make(path)
        return self._cache[key]

    @staticmethod
    def _make(path: Path) -> str | None:
        try:
            with EpisodeReader.open(path) as r:
                if topics.CAMERA_RGB not in r.topics:
                    return None
                s = r.seek(topics.CAMERA_RGB, r.end_ns)
        except (RecorderError, OSError) as exc:  # a file the list flags anyway
            log.info("no thumbnail for %s: %s", path.name, exc)
            return None
        img = getattr(s, "image", None)
        if img is None:
            return None
        small = cv2.resize(img, (THUMB_PX, THUMB_PX), interpolation=cv2.INTER_AREA)
        ok, buf = cv2.imencode(".jpg", small[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 75])
        return "data:image/jpeg;base64," + base64.b64encode(buf.tobytes()).decode() if ok else None


def table(rows: list[EpisodeRow], total: int, thumb: Callable[[EpisodeRow], str | None]) -> str:
    """The list as HTML (every text escaped): `rows` shown of `total` in the catalog."""
    if total == 0:
        return "<p><i>No episodes yet: record one in the Teleop tab.</i></p>"
    if not rows:
        return f"<p><i>None of the {total} episodes matches the filter.</i></p>"
    cell = 'style="padding:1px 4px;vertical-align:middle"'
    head = "".join(f"<th {cell}>{h}</th>" for h in ("", "episode", "prompt", "s", "label", "by"))
    body = []
    for i, r in enumerate(rows):
        uri = thumb(r) if i < MAX_THUMBS else None
        pic = f'<img src="{uri}" width="{THUMB_PX}" height="{THUMB_PX}" alt="">' if uri else ""
        colour = {"success": "#2b8a3e", "failure": "#c92a2a"}.get(r.label, "#666")
        values = (
            pic,
            f"{escape(r.episode_id[-6:])}<br><small>{escape(r.scenario)}</small>",
            escape(r.prompt[:40]),
            f"{r.duration_s:.1f}",
            f'<span style="color:{colour}">{escape(r.label)}</span>',
            escape(r.operator[:12]),
        )
        body.append("<tr>" + "".join(f"<td {cell}>{v}</td>" for v in values) + "</tr>")
    return (
        f'<div style="font-size:0.8em;padding:0 0.75em"><p>{len(rows)} of {total} episodes</p>'
        f'<table style="border-collapse:collapse;width:100%"><tr>{head}</tr>{"".join(body)}'
        "</table></div>"
    )


def confirm_bulk(
    client: viser.ClientHandle, ids: list[str], success: bool, on_yes: Callable[[], None]
) -> None:
    """A dialog on `client` only: label the `ids` the list shows? `on_yes` if confirmed."""
    label = "success" if success else "failure"
    with client.gui.add_modal(f"Label {len(ids)} episodes {label}?") as modal:
        first = ids[0] + (" ..." if len(ids) > 1 else "")
        client.gui.add_markdown(
            f"The {len(ids)} episodes the list shows ({first}) become *{label}*; their notes stay."
        )
        yes = client.gui.add_button(
            f"Label {len(ids)} {label}", color="green" if success else "red"
        )
        no = client.gui.add_button("Cancel")

    @yes.on_click
    def _(_: object) -> None:
        modal.close()
        on_yes()

    no.on_click(lambda _: modal.close())


def details_markdown(row: EpisodeRow) -> str:
    """The picked episode's details line: id, scenario, prompt (as text), label, trim, note and
    the topics' rates."""
    trim = f"{row.trim_start_s or 0:.1f} - {row.trim_end_s or row.duration_s:.1f} s"
    hz = {k: v / row.duration_s for k, v in row.messages.items()} if row.duration_s else {}
    rates = ", ".join(f"{k} {v:.0f} Hz" for k, v in sorted(hz.items()) if v >= 1) or "-"
    return (
        f"**{row.episode_id}** · {row.scenario}/{row.variant} · {row.lighting} · "
        f"*{plain(row.prompt)}*  \nlabel **{row.label}** · trim {trim} · "
        f"note: {plain(row.note) if row.note else '-'}  \n"
        f"{rates}"
    )


def attention_html(statuses: list[str]) -> str:
    """Lines under the table for the files the catalog could not list (`Dataset.episodes`'s
    second list, by status): damaged ones to repair, other programs' MCAP files."""
    problems = sum(s != FOREIGN for s in statuses)
    foreign = len(statuses) - problems
    notes = []
    if problems:
        notes.append(f"{problems} file(s) need <code>safenight dataset check --repair</code>")
    if foreign:
        notes.append(
            f"{foreign} other MCAP file(s) here are not Safe-Night episodes "
            "(<code>safenight dataset list</code> says what they hold)"
        )
    return "".join(f'<p style="font-size:0.8em;padding:0 0.75em">{n}</p>' for n in notes)

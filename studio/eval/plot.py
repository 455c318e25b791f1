"""The report's PNG, drawn with OpenCV (already a dependency): success per variant and
condition, Wilson 95 % error bars, the paper's value as a black tick on each bar."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

if TYPE_CHECKING:
    from studio.eval.cells import Cell

WIDTH_PX, PANEL_H_PX, MARGIN_PX = 1100, 230, 60
COLORS_BGR = {
    "rgb": (120, 120, 120),
    "rgbd": (180, 130, 60),
    "rgbt": (40, 110, 230),
    "rgbtd": (40, 40, 200),
    "oracle": (90, 170, 90),
}
FONT = cv2.FONT_HERSHEY_SIMPLEX


def _text(img: np.ndarray, s: str, xy: tuple[int, int], scale: float = 0.45) -> None:
    cv2.putText(img, s, xy, FONT, scale, (20, 20, 20), 1, cv2.LINE_AA)


def plot_cells(cells: Sequence[Cell], path: str | Path) -> None:
    from studio.eval.cells import COLUMNS, ROWS, VARIANT_TITLES

    cases = [c for c in ROWS if any(x.case == c for x in cells)]
    order = [*COLORS_BGR]
    variants = sorted(
        {c.variant for c in cells}, key=lambda v: order.index(v) if v in order else 99
    )
    height = 50 + PANEL_H_PX * max(1, len(cases)) + 40
    img = np.full((height, WIDTH_PX, 3), 255, np.uint8)
    _text(
        img,
        "Success rate per variant and condition (Wilson 95% bars; black tick: paper)",
        (MARGIN_PX, 25),
        0.55,
    )
    by = {(c.case, c.lighting, c.filter, c.variant): c for c in cells}
    group_w = (WIDTH_PX - MARGIN_PX - 20) / len(COLUMNS)
    bar_w = max(4.0, group_w * 0.8 / max(1, len(variants)))
    for p, case in enumerate(cases):
        top = 50 + p * PANEL_H_PX
        y0, y1 = top + 25, top + PANEL_H_PX - 35  # plot area: y1 is rate 0, y0 is rate 1
        _text(img, ROWS[case], (MARGIN_PX, top + 15), 0.5)
        for frac in (0.0, 0.5, 1.0):
            y = int(y1 - frac * (y1 - y0))
            cv2.line(img, (MARGIN_PX, y), (WIDTH_PX - 20, y), (225, 225, 225), 1)
            _text(img, f"{frac:.1f}", (15, y + 4), 0.4)
        for g, (lighting, filter_) in enumerate(COLUMNS):
            gx = MARGIN_PX + g * group_w
            _text(img, f"{lighting}, filter {filter_}", (int(gx + 8), y1 + 18), 0.42)
            for i, v in enumerate(variants):
                c = by.get((case, lighting, filter_, v))
                if c is None:
                    continue
                x = int(gx + group_w * 0.1 + i * bar_w)
                ytop = int(y1 - c.success_rate * (y1 - y0))
                cv2.rectangle(
                    img, (x, ytop), (int(x + bar_w - 3), y1), COLORS_BGR.get(v, (0, 0, 0)), -1
                )
                xm = int(x + (bar_w - 3) / 2)
                lo, hi = (int(y1 - r * (y1 - y0)) for r in c.wilson_95)
                cv2.line(img, (xm, lo), (xm, hi), (0, 0, 0), 1)
                for yy in (lo, hi):
                    cv2.line(img, (xm - 3, yy), (xm + 3, yy), (0, 0, 0), 1)
                if c.paper_success_rate is not None:
                    yp = int(y1 - c.paper_success_rate * (y1 - y0))
                    cv2.line(img, (x, yp), (int(x + bar_w - 3), yp), (0, 0, 0), 2)
    lx = MARGIN_PX
    for v in variants:
        cv2.rectangle(
            img, (lx, height - 28), (lx + 14, height - 14), COLORS_BGR.get(v, (0, 0, 0)), -1
        )
        _text(img, VARIANT_TITLES.get(v, v), (lx + 20, height - 16))
        lx += 160
    if not cv2.imwrite(str(path), img):
        raise OSError(f"cannot write {path}")

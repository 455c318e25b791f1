"""`--raw-every N`, for the commands that record (studio, collect): how many raw thermal /
depth frames a recording keeps (`recorder.RecorderConfig.raw_every`)."""

from __future__ import annotations

import argparse
from typing import Any

HELP = (
    "keep every n-th raw thermal / depth frame (default 1: all, at the camera rate; 3: 10 Hz); "
    "each kept frame is lossless, the views are all kept (docs/recording.md, Sizes)"
)


def _raw_every(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if not 1 <= n <= 1000:
        raise argparse.ArgumentTypeError(f"{text!r}: accepted: an integer 1..1000 (1 keeps all)")
    return n


def add_raw_every(p: Any) -> None:
    p.add_argument("--raw-every", type=_raw_every, default=1, metavar="N", help=HELP)

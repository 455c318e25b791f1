"""The exporter of each format in recorder.export.FORMATS."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Final

from recorder.dataset import Dataset
from recorder.errors import RecorderInputError
from recorder.export import FORMATS
from recorder.export.frames import ExportConfig, ExportSummary, Progress
from recorder.export.lerobot import export_lerobot
from recorder.export.lerobot_v3 import export_lerobot_v3

Exporter = Callable[[Dataset, Path, ExportConfig | None, Progress | None], ExportSummary]

EXPORTERS: Final[dict[str, Exporter]] = {
    "lerobot": export_lerobot,
    "lerobot-v3": export_lerobot_v3,
}
assert set(EXPORTERS) == set(FORMATS), "every format in recorder.export.FORMATS has an exporter"


def exporter(name: str) -> Exporter:
    if name not in EXPORTERS:
        raise RecorderInputError(f"export format {name!r}; accepted: {list(FORMATS)}")
    return EXPORTERS[name]

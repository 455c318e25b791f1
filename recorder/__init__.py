"""Demonstration recorder: native-rate MCAP episodes, an SQLite catalog, checks and exports.

Never imports `studio`. The public API:

- `Recorder` (the sink the teleop pipeline calls) with `RecorderConfig` and `EpisodeMeta`;
- `EpisodeReader` (iterate, seek, sample aligned frames);
- `Dataset` (list / label / trim / delete / check / repair / rebuild);
- `recorder.export.lerobot.export_lerobot` (LeRobot v2.1 + GR00T modality.json).
"""

from recorder.config import RecorderConfig
from recorder.dataset import Dataset
from recorder.errors import CatalogError, EpisodeFileError, RecorderError, RecordingStoppedError
from recorder.metadata import EpisodeMeta
from recorder.reader import AlignedFrame, EpisodeReader
from recorder.recorder import EpisodeSummary, Recorder

__all__ = [
    "AlignedFrame",
    "CatalogError",
    "Dataset",
    "EpisodeFileError",
    "EpisodeMeta",
    "EpisodeReader",
    "EpisodeSummary",
    "Recorder",
    "RecorderConfig",
    "RecorderError",
    "RecordingStoppedError",
]

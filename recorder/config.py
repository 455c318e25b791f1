"""RecorderConfig: how episodes are encoded and how the write queue behaves under pressure."""

from __future__ import annotations

from dataclasses import dataclass

from recorder.errors import RecorderInputError

IMAGE_FORMATS = ("jpeg", "png")
RAW_FORMATS = ("uint16", "float32")
BACKLOG_POLICIES = ("stop", "block")


@dataclass(frozen=True)
class RecorderConfig:
    """Encoding and crash-safety settings of the recorder.

    Pseudo-colour views: `image_format` JPEG (quality `jpeg_quality`) or lossless PNG.
    Raw images (`/thermal/temperature`, `/depth/meters`): `raw_format` "uint16" stores them as
    the sensors deliver them (depth in mm, temperature in 1/64 K: half the bytes, resolution
    1 mm / 0.016 K), "float32" keeps the simulator's floats bit-exact; both zstd-compressed.
    `raw_every`: keep every n-th raw frame (1: all, at the camera rate; 3: 10 Hz of 30, the
    policy's rate). Each kept frame is lossless; the raw topics are two thirds of a file
    (docs/recording.md, "Sizes"), and the LWIR sensor's own noise bounds how small a lossless
    frame can be, so the rate is the setting that makes a recording affordable.
    Messages wait up to `reorder_window_s` of log time so that the file is in log-time order
    (recorder/writer.py). A chunk holds less than `chunk_max_duration_s` of log time (or
    `chunk_max_bytes`) and is flushed to the OS as it closes, so a killed process loses at
    most the window and one open chunk (together at most 1 s).
    `on_backlog`: "stop" (live studio: the control loop never waits; recording stops with a
    message when the queue is full) or "block" (batch collection: the producer waits).
    """

    # encoding
    image_format: str = "jpeg"
    jpeg_quality: int = 90
    record_raw: bool = True
    raw_format: str = "uint16"
    raw_every: int = 1
    # chunks and crash safety
    chunk_max_duration_s: float = 0.5
    reorder_window_s: float = 0.25
    chunk_max_bytes: int = 8 * 1024 * 1024
    fsync: bool = False
    # write queue
    queue_max_bytes: int = 512 * 1024 * 1024
    queue_max_items: int = 200_000
    on_backlog: str = "stop"

    def __post_init__(self) -> None:
        if self.image_format not in IMAGE_FORMATS:
            raise RecorderInputError(
                f"RecorderConfig.image_format {self.image_format!r}; accepted: "
                f"{list(IMAGE_FORMATS)}"
            )
        if self.raw_format not in RAW_FORMATS:
            raise RecorderInputError(
                f"RecorderConfig.raw_format {self.raw_format!r}; accepted: {list(RAW_FORMATS)}"
            )
        if (
            isinstance(self.raw_every, bool)
            or not isinstance(self.raw_every, int)
            or not (1 <= self.raw_every <= 1000)
        ):
            raise RecorderInputError(
                f"RecorderConfig.raw_every {self.raw_every!r}; accepted: an integer 1..1000 "
                "(1 keeps every raw frame)"
            )
        if not 1 <= self.jpeg_quality <= 100:
            raise RecorderInputError(
                f"RecorderConfig.jpeg_quality {self.jpeg_quality!r}; accepted: 1..100"
            )
        if not 0 < self.chunk_max_duration_s <= 1.0:
            raise RecorderInputError(
                f"RecorderConfig.chunk_max_duration_s {self.chunk_max_duration_s!r}; accepted: "
                "(0, 1] s (crash safety promises at most 1 s lost)"
            )
        if not 0 <= self.reorder_window_s <= 1.0 - self.chunk_max_duration_s + 1e-12:
            raise RecorderInputError(
                f"RecorderConfig.reorder_window_s {self.reorder_window_s!r} with "
                f"chunk_max_duration_s {self.chunk_max_duration_s!r}; accepted: a window >= 0 "
                "and the two together at most 1 s (crash safety promises at most 1 s lost)"
            )
        if self.chunk_max_bytes < 64 * 1024:
            raise RecorderInputError(
                f"RecorderConfig.chunk_max_bytes {self.chunk_max_bytes!r}; accepted: >= 65536"
            )
        if self.queue_max_bytes <= 0 or self.queue_max_items <= 0:
            raise RecorderInputError(
                f"RecorderConfig queue bounds must be positive, got queue_max_bytes="
                f"{self.queue_max_bytes!r}, queue_max_items={self.queue_max_items!r}"
            )
        if self.on_backlog not in BACKLOG_POLICIES:
            raise RecorderInputError(
                f"RecorderConfig.on_backlog {self.on_backlog!r}; accepted: {list(BACKLOG_POLICIES)}"
            )

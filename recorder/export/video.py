"""H.264 mp4 writing with PyAV (libx264, yuv420p), as LeRobot v2.1 datasets store views."""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path
from typing import Any

import av
import numpy as np

CODEC = "libx264"
PIX_FMT = "yuv420p"


def even_shape(h: int, w: int) -> tuple[int, int]:
    """yuv420p needs even sides; odd sides are padded by one edge row/column."""
    return h + h % 2, w + w % 2


def _even(img: np.ndarray) -> np.ndarray:
    h, w = img.shape[:2]
    if h % 2 == 0 and w % 2 == 0:
        return np.ascontiguousarray(img)
    return np.pad(img, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")


class Mp4Writer:
    """Encode (H, W, 3) uint8 RGB frames one at a time; GOP 2 like LeRobot, for random access."""

    def __init__(self, path: Path, fps: float, *, crf: int = 18) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.frames = 0
        self._fps = Fraction(fps).limit_denominator(1001)
        self._crf = crf
        self._container: Any = av.open(str(path), mode="w")
        self._stream: Any = None

    def add(self, img: np.ndarray) -> None:
        img = _even(img)
        if self._stream is None:
            self._stream = self._container.add_stream(CODEC, rate=self._fps)
            self._stream.height, self._stream.width = img.shape[:2]
            self._stream.pix_fmt = PIX_FMT
            # bf=0: no B-frames, and none signalled (has_b_frames=0, DTS = PTS), so decoders and
            # Rerun's LeRobot reader stream the file without reordering or transcoding.
            self._stream.options = {
                "crf": str(self._crf),
                "g": "2",
                "bf": "0",
                "preset": "veryfast",
            }
        for packet in self._stream.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
            self._container.mux(packet)
        self.frames += 1

    def close(self) -> int:
        if self._stream is not None:
            for packet in self._stream.encode():
                self._container.mux(packet)
        self._container.close()
        return self.frames

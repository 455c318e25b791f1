"""`McapEpisodes`: recorded MCAP episodes as an `EpisodeSource`, through the recorder's reader.

Episodes come from the dataset folder's catalog (`recorder.Dataset`): those labelled successful,
or every episode when none is labelled at all; each catalog trim is honoured. Every episode is
resampled at the policy rate with zero-order hold (`EpisodeReader.sample`); state and action are
read up front (small). Views missing before their first frame are zero images.

Views, two ways:
- `image_size=None`: the 224 px views are decoded lazily, by seeking at the sample's time, for
  every sample drawn (~100 ms per sample for three JPEG/PNG views: it dominates a CPU step).
- `image_size=S` (training): each episode's views are decoded once, in one sequential pass,
  resized to S x S with the model's own deterministic resize (`policy.augment.resize_view`, what
  inference applies to a 224 px observation) and kept as uint8 `(T, 3, S, S, 3)`, in memory
  and in an `.npz` file of the decoded-sample cache (`default_cache_dir()`), keyed by the
  episode file (path, size, mtime), its trim, the rate and S; a later run (another variant, a
  resume) loads it instead of decoding. At S = 64, 55 samples (5.5 s) of three views are 2 MB.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from pathlib import Path
from typing import Any

import numpy as np

from policy.augment import resize_view
from policy.config import OBS_IMAGE_SIZE, STATE_DIM, VIEW_KEYS, PolicyError
from policy.data import LowDim, Sample, chunk_actions

log = logging.getLogger(__name__)

POLICY_RATE_HZ = 10.0  # [Hz] the rate /action is recorded at (the scripted operators' rate)
SUCCESS, UNLABELLED = "success", "unlabelled"  # recorder.sidecar labels
CACHE_VERSION = 1  # bump when what a cache file holds changes
CACHE_ENV = "SAFENIGHT_CACHE_DIR"


def default_cache_dir() -> Path:
    """`$SAFENIGHT_CACHE_DIR`, else `$XDG_CACHE_HOME/safenight/decoded` (~/.cache/...)."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "safenight" / "decoded"


class McapEpisodes:
    """Samples of the training episodes of one dataset folder, chunked with `horizon`."""

    def __init__(
        self,
        data_dir: str | Path,
        *,
        horizon: int,
        rate_hz: float = POLICY_RATE_HZ,
        image_size: int | None = None,
        cache_dir: str | Path | None = None,
    ) -> None:
        # Deferred (mcap, protobuf) and by submodule, so it works however `recorder` is on the path.
        from recorder.dataset import Dataset
        from recorder.errors import RecorderError
        from recorder.reader import EpisodeReader

        if rate_hz <= 0:
            raise PolicyError(f"rate_hz must be > 0, got {rate_hz!r}")
        if image_size is not None and image_size < 1:
            raise PolicyError(f"image_size must be >= 1 px, got {image_size!r}")
        self.horizon, self.image_size, self.rate_hz = horizon, image_size, rate_hz
        self.cache_dir = Path(cache_dir) if cache_dir is not None else default_cache_dir()
        self.cache_hits = 0
        try:
            with Dataset.open(data_dir) as dataset:
                rows, _ = dataset.episodes()
                chosen = self.select(rows)
                paths = [dataset.path(row) for row in chosen]
        except RecorderError as exc:
            raise PolicyError(f"cannot read dataset {str(data_dir)!r}: {exc}") from exc
        if not chosen:
            labels = sorted({row.label for row in rows})
            raise PolicyError(
                f"no training episodes in {str(data_dir)!r}: {len(rows)} episodes, labels "
                f"{labels}; label some 'success' (safenight dataset label) or record more"
            )
        self._readers: list[Any] = []
        self._prompts: list[str] = []
        self._times: list[np.ndarray] = []  # per episode: (T,) sample times [ns]
        self._states: list[np.ndarray] = []  # (T, 8)
        self._actions: list[np.ndarray] = []  # (T, 7)
        self._views: list[np.ndarray] = []  # image_size set: per episode (T, 3, S, S, 3) uint8
        self._index: list[tuple[int, int]] = []
        self._operators: list[str] = []  # per episode: who drove it (recorder catalog)
        gains: dict[str, list[str]] = {}
        for row, path in zip(chosen, paths, strict=True):
            reader = EpisodeReader.open(path)
            frames = list(
                reader.sample(rate_hz, start_s=row.trim_start_s, end_s=row.trim_end_s, views=())
            )
            if not frames:
                log.warning("skipping %s: no samples at %.1f Hz", path.name, rate_hz)
                reader.close()
                continue
            gain = reader.meta.thermal_gain if reader.meta is not None else "auto"
            gains.setdefault(gain, []).append(path.name)
            e = len(self._readers)
            self._readers.append(reader)
            self._prompts.append(row.prompt)
            self._operators.append(row.operator)
            self._times.append(np.array([f.t_ns for f in frames], dtype=np.int64))
            self._states.append(np.stack([self._state(f.state) for f in frames]))
            self._actions.append(np.stack([np.asarray(f.action, np.float32) for f in frames]))
            if image_size is not None:
                self._views.append(self._decoded(reader, path, row, self._times[-1], image_size))
            self._index += [(e, k) for k in range(len(frames))]
        if len(gains) > 1:
            self.close()
            mixed = "; ".join(f"{g}: {len(n)} (e.g. {n[0]})" for g, n in sorted(gains.items()))
            raise PolicyError(
                f"{str(data_dir)!r} mixes episodes recorded with different thermal gains "
                f"({mixed}); train on one gain (safenight collect --thermal-gain)"
            )
        self.thermal_gain = next(iter(gains), "auto")
        log.info("%d episodes, %d samples from %s", len(self._readers), len(self), data_dir)

    def _cache_path(self, path: Path, row: Any, size: int) -> Path:
        st = path.stat()
        key = json.dumps(
            [
                CACHE_VERSION,
                str(path.resolve()),
                st.st_size,
                st.st_mtime_ns,
                row.trim_start_s,
                row.trim_end_s,
                self.rate_hz,
                size,
            ]
        )
        digest = hashlib.sha256(key.encode()).hexdigest()[:20]
        return self.cache_dir / f"{path.stem}-{size}px-{digest}.npz"

    def _decoded(
        self, reader: Any, path: Path, row: Any, times: np.ndarray, size: int
    ) -> np.ndarray:
        """The episode's views at the sample times as `(T, 3, S, S, 3)` uint8, from the cache
        or decoded once (one sequential pass) and written to it."""
        from recorder import topics

        cache = self._cache_path(path, row, size)
        if cache.is_file():
            try:
                with np.load(cache) as z:
                    if np.array_equal(z["t_ns"], times):
                        self.cache_hits += 1
                        return np.ascontiguousarray(z["views"])
            except (OSError, ValueError, KeyError) as exc:
                log.warning("ignoring unreadable cache file %s: %s", cache, exc)
        present = tuple(k for k in VIEW_KEYS if topics.VIEWS[k][0] in reader.topics)
        frames = reader.sample(
            self.rate_hz, start_s=row.trim_start_s, end_s=row.trim_end_s, views=present
        )
        views = np.zeros((len(times), len(VIEW_KEYS), size, size, 3), np.uint8)
        n = 0
        for n, frame in enumerate(frames, start=1):
            if n > len(times) or frame.t_ns != times[n - 1]:
                raise PolicyError(f"{path.name}: views and state are sampled at other times")
            for v, key in enumerate(VIEW_KEYS):
                if key in present:
                    views[n - 1, v] = resize_view(frame.images[key], size)
        if n != len(times):
            raise PolicyError(f"{path.name}: {n} view samples for {len(times)} state samples")
        try:
            self.cache_dir.mkdir(parents=True, exist_ok=True)
            tmp = cache.with_name(f".{cache.name}.{os.getpid()}.tmp.npz")
            np.savez(tmp, views=views, t_ns=times)
            os.replace(tmp, cache)  # atomic: a reader never sees half a file
        except OSError as exc:
            log.warning("decoded-sample cache not written (%s): %s", cache, exc)
        log.info("decoded %s: %d samples at %d px", path.name, len(times), size)
        return views

    @staticmethod
    def select(rows: list[Any]) -> list[Any]:
        """The rows to train on: labelled successful, or all of them if none is labelled."""
        if all(row.label == UNLABELLED for row in rows):
            return list(rows)
        return [row for row in rows if row.label == SUCCESS]

    @staticmethod
    def _state(joints: Any) -> np.ndarray:
        if joints is None:  # before the first joint reading
            return np.zeros(STATE_DIM, np.float32)
        return np.array([*joints.position, joints.gripper], dtype=np.float32)

    def __len__(self) -> int:
        return len(self._index)

    def __getitem__(self, index: int) -> Sample:
        if not 0 <= index < len(self):
            raise IndexError(f"sample {index} out of range [0, {len(self)})")
        from recorder import topics

        e, k = self._index[index]
        if self._views:
            actions, mask = chunk_actions(self._actions[e], k, self.horizon)
            decoded = {key: self._views[e][k, v] for v, key in enumerate(VIEW_KEYS)}
            return Sample(decoded, self._states[e][k], self._prompts[e], actions, mask)
        reader, t_ns = self._readers[e], int(self._times[e][k])
        views: dict[str, np.ndarray] = {}
        for key in VIEW_KEYS:
            msg = (
                reader.seek(topics.VIEWS[key][0], t_ns)
                if topics.VIEWS[key][0] in reader.topics
                else None
            )
            image = getattr(msg, "image", None)
            views[key] = (
                np.zeros((OBS_IMAGE_SIZE, OBS_IMAGE_SIZE, 3), np.uint8) if image is None else image
            )
        actions, mask = chunk_actions(self._actions[e], k, self.horizon)
        return Sample(views, self._states[e][k], self._prompts[e], actions, mask)

    def step_in_episode(self) -> np.ndarray:
        """`(N,)` each sample's index within its episode (0 at the episode's first sample)."""
        return np.array([k for _, k in self._index], dtype=np.int64)

    def operator_of_sample(self) -> list[str]:
        """Each sample's episode operator (`correction` for on-policy corrections)."""
        return [self._operators[e] for e, _ in self._index]

    def prompts(self) -> tuple[str, ...]:
        return tuple(sorted(set(self._prompts)))

    def low_dim(self) -> LowDim:
        return LowDim(np.concatenate(self._states), np.concatenate(self._actions))

    def close(self) -> None:
        for reader in self._readers:
            reader.close()
        self._readers.clear()

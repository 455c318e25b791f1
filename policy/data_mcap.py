"""`McapEpisodes`: recorded MCAP episodes as an `EpisodeSource`, through the recorder's reader.

Episodes come from the dataset folder's catalog (`recorder.Dataset`): those labelled successful,
or every episode when none is labelled at all; each catalog trim is honoured. Every episode is
resampled at the policy rate with zero-order hold (`EpisodeReader.sample`); state and action are
read up front (small), the three views lazily by seeking at the sample's time, so a dataset of
many episodes needs little memory. Views missing before their first frame are zero images.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np

from policy.config import OBS_IMAGE_SIZE, STATE_DIM, VIEW_KEYS, PolicyError
from policy.data import LowDim, Sample, chunk_actions

log = logging.getLogger(__name__)

POLICY_RATE_HZ = 10.0  # [Hz] the rate /action is recorded at (the scripted operators' rate)
SUCCESS, UNLABELLED = "success", "unlabelled"  # recorder.sidecar labels


class McapEpisodes:
    """Samples of the training episodes of one dataset folder, chunked with `horizon`."""

    def __init__(
        self, data_dir: str | Path, *, horizon: int, rate_hz: float = POLICY_RATE_HZ
    ) -> None:
        # Deferred (mcap, protobuf) and by submodule, so it works however `recorder` is on the path.
        from recorder.dataset import Dataset
        from recorder.errors import RecorderError
        from recorder.reader import EpisodeReader

        if rate_hz <= 0:
            raise PolicyError(f"rate_hz must be > 0, got {rate_hz!r}")
        self.horizon = horizon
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
        self._index: list[tuple[int, int]] = []
        for row, path in zip(chosen, paths, strict=True):
            reader = EpisodeReader.open(path)
            frames = list(
                reader.sample(rate_hz, start_s=row.trim_start_s, end_s=row.trim_end_s, views=())
            )
            if not frames:
                log.warning("skipping %s: no samples at %.1f Hz", path.name, rate_hz)
                reader.close()
                continue
            e = len(self._readers)
            self._readers.append(reader)
            self._prompts.append(row.prompt)
            self._times.append(np.array([f.t_ns for f in frames], dtype=np.int64))
            self._states.append(np.stack([self._state(f.state) for f in frames]))
            self._actions.append(np.stack([np.asarray(f.action, np.float32) for f in frames]))
            self._index += [(e, k) for k in range(len(frames))]
        log.info("%d episodes, %d samples from %s", len(self._readers), len(self), data_dir)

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

    def prompts(self) -> tuple[str, ...]:
        return tuple(sorted(set(self._prompts)))

    def low_dim(self) -> LowDim:
        return LowDim(np.concatenate(self._states), np.concatenate(self._actions))

    def close(self) -> None:
        for reader in self._readers:
            reader.close()
        self._readers.clear()

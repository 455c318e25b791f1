"""Which samples a training micro-batch draws.

Every draw comes from a generator seeded by (seed, step, micro-step, rank), so a resumed run
draws exactly what an uninterrupted one would. Correction episodes can be weighted
(`correction_weight`) and a share of each batch taken from episode starts (`early_frac`).
"""

from __future__ import annotations

import dataclasses
import logging

import numpy as np

from policy.config import PolicyError, TrainConfig
from policy.data import EpisodeSource

log = logging.getLogger(__name__)


def sample_probabilities(source: EpisodeSource, cfg: TrainConfig) -> np.ndarray | None:
    """Per-sample draw probabilities with correction samples weighted `correction_weight`
    times a demonstration's (None when all are uniform: the weight is 1 or no sample is a
    correction, and the draw stays `integers`, as before the weight existed)."""
    if cfg.correction_weight == 1.0:
        return None
    operators = getattr(source, "operator_of_sample", None)
    if operators is None:
        raise PolicyError(
            f"correction_weight needs a source that names each sample's operator; {type(source)}"
        )
    from recorder.metadata import CORRECTION_OPERATOR

    is_correction = np.array(operators()) == CORRECTION_OPERATOR
    weights = np.where(is_correction, cfg.correction_weight, 1.0)
    if np.all(weights == 1.0):
        log.warning(
            "correction_weight %.3g: no correction episode to weight", cfg.correction_weight
        )
        return None
    return weights / weights.sum()


def early_samples(source: EpisodeSource, cfg: TrainConfig) -> np.ndarray | None:
    """Indices of the samples within `cfg.early_steps` of their episode's start (None when
    `early_frac` is 0); a source must tell each sample's step to be oversampled."""
    if cfg.early_frac <= 0:
        return None
    steps = getattr(source, "step_in_episode", None)
    if steps is None:
        raise PolicyError(f"early_frac needs a source with step_in_episode(); {type(source)}")
    early = np.flatnonzero(np.asarray(steps()) < cfg.early_steps)
    if not len(early):
        raise PolicyError("early_frac: no sample within early_steps of an episode start")
    return early


@dataclasses.dataclass(frozen=True)
class Draws:
    """Which samples each micro-batch draws, from a generator seeded by (seed, step, micro,
    rank): uniform, or weighted by `probabilities`, with the first `n_early` of a batch from
    the `early` samples."""

    n: int
    cfg: TrainConfig
    rank: int
    probabilities: np.ndarray | None
    early: np.ndarray | None

    def __call__(self, step: int, micro: int) -> tuple[np.ndarray, np.random.Generator]:
        cfg = self.cfg
        rng = np.random.default_rng([cfg.seed, step, micro, self.rank])
        if self.probabilities is None:
            idx = rng.integers(0, self.n, size=cfg.batch_size)
        else:
            idx = rng.choice(self.n, size=cfg.batch_size, p=self.probabilities)
        if self.early is not None:
            n_early = int(round(cfg.early_frac * cfg.batch_size))
            idx[:n_early] = self.early[rng.integers(0, len(self.early), size=n_early)]
        return idx, rng

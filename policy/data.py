"""Training samples for the policy: the `EpisodeSource` protocol, a synthetic source, batching.

A source yields `Sample`s at the policy rate: three 224x224x3 uint8 views, the slave joint state,
the prompt and the chunk of the next `horizon` actions. `SyntheticEpisodes` renders a small
hot/cold task in which the prompted bottle is only distinguishable in the thermal view, so an
`rgbt` policy can solve it and an `rgb` one cannot. Recorded episodes come through
`policy.data_mcap.McapEpisodes` (the recorder's reader).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np
import torch

from policy.augment import DEFAULT_RGB_AUGMENT, RGBAugment, augment_rgb, resize_view
from policy.backbones import PromptCache
from policy.config import (
    ACTION_DIM,
    DEPTH,
    OBS_IMAGE_SIZE,
    RGB,
    STATE_DIM,
    THERMAL,
    VIEW_KEYS,
    PolicyError,
)


@dataclass(frozen=True)
class Sample:
    """One training example. views: {rgb, thermal, depth}: (H, W, 3) uint8 (224 px as observed, or
    already at the model's image size from the decoded-sample cache); state: (8,);
    actions: (horizon, 7); action_mask: (horizon,) bool, False past the episode's end."""

    views: dict[str, np.ndarray]
    state: np.ndarray
    prompt: str
    actions: np.ndarray
    action_mask: np.ndarray


class LowDim(NamedTuple):
    """Every sample's state `(N, 8)` and current action `(N, 7)`, for normaliser statistics."""

    states: np.ndarray
    actions: np.ndarray


@runtime_checkable
class EpisodeSource(Protocol):
    """Random access to the samples of a set of episodes, chunked with `horizon`.

    An implementation samples its episodes at the policy rate, aligns views, state and action at
    each step, keeps only the episodes it should train on (labelled successful, or all if none is
    labelled) and chunks actions with `chunk_actions`.
    """

    horizon: int

    def __len__(self) -> int: ...

    def __getitem__(self, index: int) -> Sample: ...

    def prompts(self) -> tuple[str, ...]: ...

    def low_dim(self) -> LowDim: ...


def chunk_actions(actions: np.ndarray, t: int, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """The chunk `actions[t : t + horizon]` of an episode's `(T, 7)` actions, zero-padded past the
    end (gripper held), with its validity mask `(horizon,)`."""
    chunk = np.zeros((horizon, actions.shape[1]), dtype=np.float32)
    part = actions[t : t + horizon]
    chunk[: len(part)] = part
    chunk[len(part) :, -1] = actions[-1, -1]
    return chunk, np.arange(horizon) < len(part)


class Normalizer:
    """Per-dimension standardisation `(x - mean) / std` with a floor on std."""

    def __init__(self, mean: Sequence[float], std: Sequence[float]) -> None:
        self.mean = torch.tensor(list(mean), dtype=torch.float32)
        self.std = torch.tensor(list(std), dtype=torch.float32)

    @classmethod
    def fit(cls, x: np.ndarray, floor: float = 1e-4) -> Normalizer:
        x = np.asarray(x, dtype=np.float64)
        return cls(x.mean(axis=0).tolist(), np.maximum(x.std(axis=0), floor).tolist())

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean.to(x.device)) / self.std.to(x.device)

    def denormalize(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.std.to(x.device) + self.mean.to(x.device)

    def state(self) -> dict[str, list[float]]:
        return {"mean": self.mean.tolist(), "std": self.std.tolist()}


class Batch(NamedTuple):
    """images: (B, 3, 3, S, S) uint8; text: (B, text_dim); state: (B, 8) and actions:
    (B, horizon, 7) normalised; mask: (B, horizon) bool."""

    images: torch.Tensor
    text: torch.Tensor
    state: torch.Tensor
    actions: torch.Tensor
    mask: torch.Tensor

    def to(self, device: torch.device | str) -> Batch:
        return Batch(*(x.to(device, non_blocking=True) for x in self))


def stack_views(
    views: Sequence[dict[str, np.ndarray]],
    size: int,
    rng: np.random.Generator | None,
    aug: RGBAugment = DEFAULT_RGB_AUGMENT,
) -> torch.Tensor:
    """`(B, 3, 3, size, size)` uint8 from per-sample view dicts; RGB augmented (`aug`) when
    `rng` is set."""
    out = np.empty((len(views), len(VIEW_KEYS), size, size, 3), dtype=np.uint8)
    for b, sample_views in enumerate(views):
        for v, key in enumerate(VIEW_KEYS):
            image = sample_views[key]
            if rng is not None and key == RGB:
                out[b, v] = augment_rgb(image, size, rng, aug)
            else:
                out[b, v] = resize_view(image, size)
    return torch.from_numpy(out).permute(0, 1, 4, 2, 3).contiguous()


def collate(
    samples: Sequence[Sample],
    *,
    image_size: int,
    prompts: PromptCache,
    state_norm: Normalizer,
    action_norm: Normalizer,
    rng: np.random.Generator | None = None,
    aug: RGBAugment = DEFAULT_RGB_AUGMENT,
) -> Batch:
    """Stack samples into a `Batch`; with `rng`, the RGB views are augmented by `aug` (training)."""
    return Batch(
        images=stack_views([s.views for s in samples], image_size, rng, aug),
        text=prompts.get(s.prompt for s in samples),
        state=state_norm.normalize(torch.from_numpy(np.stack([s.state for s in samples]))),
        actions=action_norm.normalize(torch.from_numpy(np.stack([s.actions for s in samples]))),
        mask=torch.from_numpy(np.stack([s.action_mask for s in samples])),
    )


class SyntheticEpisodes:
    """Scripted hot/cold picks rendered as 224 px views: the EE (visible in rgb and depth, and
    linear in the joint state) moves over the table to the prompted bottle and closes the gripper.
    Both bottles look identical in rgb; only thermal tells hot from cold."""

    PROMPTS = ("pick the hot water bottle", "pick the cold water bottle")
    WORKSPACE = 0.6  # [m] side of the square table area seen by the cameras

    def __init__(
        self, num_episodes: int = 8, steps: int = 24, *, horizon: int = 16, seed: int = 0
    ) -> None:
        if num_episodes < 1 or steps < 2 or horizon < 1:
            raise PolicyError(
                f"need num_episodes >= 1, steps >= 2, horizon >= 1; got "
                f"{num_episodes}, {steps}, {horizon}"
            )
        self.horizon, self.steps = horizon, steps
        # ee position -> "joints": one fixed linear map (the robot), whatever the seed
        self._J = np.random.default_rng(7).normal(size=(3, STATE_DIM - 1))
        self._episodes = [
            self._script(np.random.default_rng([seed, e])) for e in range(num_episodes)
        ]
        self._cache: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def _script(self, rng: np.random.Generator) -> dict[str, Any]:
        bottles = rng.uniform(0.1, 0.5, size=(2, 2))  # [m] table positions
        while np.linalg.norm(bottles[0] - bottles[1]) < 0.15:
            bottles[1] = rng.uniform(0.1, 0.5, size=2)
        hot, want_hot = int(rng.integers(2)), bool(rng.integers(2))
        target = bottles[hot if want_hot else 1 - hot]
        ee, goal = np.array([*rng.uniform(0.05, 0.55, size=2), 0.3]), np.array([*target, 0.05])
        positions, actions, grip = [], [], 0.0
        for _ in range(self.steps):
            delta = np.clip(0.25 * (goal - ee), -0.04, 0.04)  # [m]
            grip = 1.0 if np.linalg.norm(goal - ee) < 0.03 else grip
            positions.append(np.array([*ee, grip]))
            actions.append(np.array([*delta, 0.0, 0.0, 0.0, grip]))
            ee = ee + delta
        return {
            "bottles": bottles,
            "hot": hot,
            "prompt": self.PROMPTS[0 if want_hot else 1],
            "ee": np.array(positions, dtype=np.float32),  # (steps, 4): x, y, z [m], gripper
            "actions": np.array(actions, dtype=np.float32),
            "light": float(rng.uniform(0.6, 1.0)),
        }

    def __len__(self) -> int:
        return len(self._episodes) * self.steps

    def _state(self, ee: np.ndarray) -> np.ndarray:
        return np.concatenate([ee[:3] @ self._J, ee[3:]]).astype(np.float32)

    def _px(self, xy_m: np.ndarray) -> np.ndarray:
        return xy_m / self.WORKSPACE * OBS_IMAGE_SIZE

    def _background(self, e: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The episode's static rgb / thermal / depth views (table, bottles), cached."""
        if e not in self._cache:
            ep, S = self._episodes[e], OBS_IMAGE_SIZE
            yy, xx = np.mgrid[0:S, 0:S].astype(np.float32)
            rgb = np.empty((S, S, 3), np.float32)
            rgb[:] = np.array([120, 100, 80]) * ep["light"]
            thermal, depth = np.empty_like(rgb), np.empty_like(rgb)
            thermal[:], depth[:] = (40, 0, 70), (30, 60, 200)
            radius = self._px(np.array(0.035))
            for i, (cx, cy) in enumerate(self._px(ep["bottles"])):
                disc = (xx - cx) ** 2 + (yy - cy) ** 2 < radius**2
                rgb[disc] = (200, 200, 210)
                thermal[disc] = (255, 230, 60) if i == ep["hot"] else (20, 20, 120)
                depth[disc] = (60, 220, 120)
            self._cache[e] = (
                rgb.astype(np.uint8),
                thermal.astype(np.uint8),
                depth.astype(np.uint8),
            )
        return self._cache[e]

    def _render(self, e: int, ee: np.ndarray) -> dict[str, np.ndarray]:
        rgb, thermal, depth = (v.copy() for v in self._background(e))
        center, half = self._px(ee[:2]), float(self._px(np.array(0.02)))
        x0, y0 = np.clip(np.rint(center - half), 0, OBS_IMAGE_SIZE).astype(int)
        x1, y1 = np.clip(np.rint(center + half), 0, OBS_IMAGE_SIZE).astype(int)
        rgb[y0:y1, x0:x1] = (220, 40, 40) if ee[3] < 0.5 else (40, 220, 40)
        depth[y0:y1, x0:x1] = (255, int(255 * np.clip(ee[2] / 0.3, 0, 1)), 0)
        return {RGB: rgb, THERMAL: thermal, DEPTH: depth}

    def __getitem__(self, index: int) -> Sample:
        if not 0 <= index < len(self):
            raise IndexError(f"sample {index} out of range [0, {len(self)})")
        e, t = divmod(index, self.steps)
        ep = self._episodes[e]
        actions, mask = chunk_actions(ep["actions"], t, self.horizon)
        return Sample(
            self._render(e, ep["ee"][t]), self._state(ep["ee"][t]), ep["prompt"], actions, mask
        )

    def step_in_episode(self) -> np.ndarray:
        """`(N,)` each sample's index within its episode."""
        return np.tile(np.arange(self.steps, dtype=np.int64), len(self._episodes))

    def prompts(self) -> tuple[str, ...]:
        return tuple(sorted({ep["prompt"] for ep in self._episodes}))

    def low_dim(self) -> LowDim:
        states = [self._state(ee) for ep in self._episodes for ee in ep["ee"]]
        actions = np.concatenate([ep["actions"] for ep in self._episodes])
        return LowDim(np.stack(states), actions.reshape(-1, ACTION_DIM))


def open_source(
    data: str, *, horizon: int, seed: int = 0, image_size: int | None = None
) -> EpisodeSource:
    """`synthetic` or `synthetic:EPISODES` -> SyntheticEpisodes; a directory -> McapEpisodes
    (with `image_size`, its views decoded once at that size through the decoded-sample cache)."""
    if data == "synthetic" or data.startswith("synthetic:"):
        count = data.partition(":")[2] or "16"
        if not count.isdigit() or int(count) < 1:
            raise PolicyError(
                f"synthetic data takes an episode count, 'synthetic:16'; got {data!r}"
            )
        return SyntheticEpisodes(int(count), horizon=horizon, seed=seed)
    if not Path(data).is_dir():
        raise PolicyError(f"data {data!r} is neither a directory nor 'synthetic[:EPISODES]'")
    from policy.data_mcap import McapEpisodes  # deferred: it imports the recorder (mcap)

    return McapEpisodes(data, horizon=horizon, image_size=image_size)

"""Asymmetric augmentation (the paper's "Multimodal Input Processing").

Only the RGB view is perturbed, strongly: a random resized crop (none when the run's
`TrainConfig.rgb_crop` is 1, as in the cpu preset), brightness (down to night-like levels),
contrast, per-channel colour gain, saturation and Gaussian noise (all of them off, the crop
kept, when `TrainConfig.rgb_photometric` is False: the augmentation's ablation). Thermal and
depth get the same deterministic resize as at inference, so the policy learns to lean on them
when the visible image is unreliable. All images here are `(H, W, 3)` uint8.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from policy.config import DEFAULT_RGB_CROP, PolicyError


@dataclass(frozen=True)
class RGBAugment:
    """Ranges of the RGB-only perturbations (factors are multiplicative)."""

    crop_scale: tuple[float, float] = (DEFAULT_RGB_CROP, 1.0)  # area fraction the crop keeps
    brightness: tuple[float, float] = (0.25, 1.3)
    contrast: tuple[float, float] = (0.6, 1.4)
    saturation: tuple[float, float] = (0.5, 1.5)
    channel_gain: float = 0.15  # each channel scaled by U(1 - g, 1 + g)
    noise_std: tuple[float, float] = (0.0, 12.0)  # [uint8 levels]

    def __post_init__(self) -> None:
        for name in ("crop_scale", "brightness", "contrast", "saturation", "noise_std"):
            lo, hi = getattr(self, name)
            if not 0.0 <= lo <= hi:
                raise PolicyError(f"RGBAugment.{name} must be 0 <= lo <= hi, got {(lo, hi)!r}")
        if not 0.0 < self.crop_scale[1] <= 1.0:
            raise PolicyError(f"RGBAugment.crop_scale must be within (0, 1], got {self.crop_scale}")
        if not 0.0 <= self.channel_gain < 1.0:
            raise PolicyError(f"RGBAugment.channel_gain must be in [0, 1), got {self.channel_gain}")

    @classmethod
    def crop_only(cls, crop_scale: tuple[float, float]) -> RGBAugment:
        """The random resized crop alone: every photometric factor 1, no noise."""
        one = (1.0, 1.0)
        return cls(
            crop_scale,
            brightness=one,
            contrast=one,
            saturation=one,
            channel_gain=0.0,
            noise_std=(0.0, 0.0),
        )


DEFAULT_RGB_AUGMENT = RGBAugment()


def resize_view(image: np.ndarray, size: int) -> np.ndarray:
    """Deterministic resize `(H, W, 3) -> (size, size, 3)` uint8 (area filter when shrinking)."""
    if image.shape[:2] == (size, size):
        return image
    interp = cv2.INTER_AREA if image.shape[0] > size else cv2.INTER_LINEAR
    return cv2.resize(image, (size, size), interpolation=interp)


def augment_rgb(
    image: np.ndarray, size: int, rng: np.random.Generator, aug: RGBAugment = DEFAULT_RGB_AUGMENT
) -> np.ndarray:
    """A random photometric perturbation of an RGB view, resized to `size`, after a random
    resized crop (none when `aug.crop_scale` is (1, 1))."""
    H, W = image.shape[:2]
    scale = rng.uniform(*aug.crop_scale)
    ch, cw = max(1, int(round(H * np.sqrt(scale)))), max(1, int(round(W * np.sqrt(scale))))
    y0, x0 = int(rng.integers(0, H - ch + 1)), int(rng.integers(0, W - cw + 1))
    x = resize_view(np.ascontiguousarray(image[y0 : y0 + ch, x0 : x0 + cw]), size)
    x = x.astype(np.float32)
    gray = x.mean(axis=-1, keepdims=True)
    x = gray + (x - gray) * rng.uniform(*aug.saturation)
    x = x.mean() + (x - x.mean()) * rng.uniform(*aug.contrast)
    gains = rng.uniform(1.0 - aug.channel_gain, 1.0 + aug.channel_gain, size=3)
    x = x * gains * rng.uniform(*aug.brightness)
    x = x + rng.standard_normal(x.shape, dtype=np.float32) * rng.uniform(*aug.noise_std)
    return np.clip(np.rint(x), 0, 255).astype(np.uint8)

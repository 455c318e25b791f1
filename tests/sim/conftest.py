from __future__ import annotations

import json
from functools import cache
from pathlib import Path

import cv2
import numpy as np
import pytest

from studio.sim.scene import WorldConfig
from studio.sim.snapshot import take_snapshot


class Snap:
    def __init__(self, root: Path):
        self.root = root
        self.meta = json.loads((root / "meta.json").read_text())

    def image(self, view: str) -> np.ndarray:
        return cv2.imread(str(self.root / f"{view}.png"))[..., ::-1]

    def mask(self, obj: str, view: str) -> np.ndarray:
        entry = self.meta["objects"][obj]["views"][view]
        return cv2.imread(str(self.root / entry["mask"]), cv2.IMREAD_GRAYSCALE) > 0

    @property
    def thermal_c(self) -> np.ndarray:
        return np.load(self.root / "thermal_celsius.npy")

    @property
    def depth_m(self) -> np.ndarray:
        return np.load(self.root / "depth_m.npy")


@pytest.fixture(scope="session")
def snapshot(tmp_path_factory: pytest.TempPathFactory):
    """snapshot(scenario, **config) -> Snap, rendered once per distinct config in the session."""
    root = tmp_path_factory.mktemp("snapshots")

    @cache
    def take(scenario: str, **kw) -> Snap:
        out = root / "_".join([scenario, *(f"{k}-{v}" for k, v in sorted(kw.items()))]).replace(
            " ", "_"
        )
        take_snapshot(WorldConfig(scenario, **kw), out)
        return Snap(out)

    return lambda scenario, **kw: take(scenario, **kw)

"""The 3D camera presets frame the tool from where their names say (world: x forward over the
table, y left, z up)."""

from __future__ import annotations

import numpy as np
import pytest

from studio.app.camera_presets import PRESETS, preset_view

TCP = np.array([0.45, 0.0, 0.28])


def _looking(name: str) -> np.ndarray:
    position, look_at = preset_view(name, TCP)
    d = look_at - position
    return d / np.linalg.norm(d)


def test_each_preset_looks_at_the_tool_from_its_side():
    assert _looking("Top")[2] < -0.99  # straight down
    assert _looking("Side")[1] > 0.9  # from the robot's right (-y), towards +y
    behind = _looking("Behind")
    assert behind[0] > 0.7 and behind[2] < 0  # from behind the tool, forwards and down
    np.testing.assert_array_equal(preset_view("Follow", TCP), preset_view("Behind", TCP))
    for name in PRESETS:  # the tool is in front of the camera, 0.8-1.2 m away
        position, _ = preset_view(name, TCP)
        assert 0.8 <= np.linalg.norm(TCP - position) <= 1.2


def test_an_unknown_preset_lists_the_choices():
    with pytest.raises(ValueError, match="accepted"):
        preset_view("fisheye", TCP)

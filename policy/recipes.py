"""The recipes `safenight reproduce` trains with: a preset plus what each scenario's runs change.

Named here, beside the presets, so a recipe is read in one place (policy/config.py has the
presets; the measured reasons are in docs/experiments/).
"""

from __future__ import annotations

from typing import Any

from policy.config import PRESETS

# Model fields a scenario's runs change from a keypoints-backbone preset (the cpu one). Fourier
# features of the keypoint coordinates let the head read displacements of a few pixels (buried's
# thermal bloom, Scenario III's box), and cross-view keypoints let hot/cold compare a bottle in RGB
# with its heat at one cell; without them the measured runs did not read those views
# (docs/experiments/2026-12-17-fourier-features.md).
SCENARIO_RECIPES: dict[str, dict[str, Any]] = {
    "buried": {"keypoint_fourier": 6},
    "mirror": {"keypoint_fourier": 6},
    "hot_cold": {"keypoint_fourier": 6, "keypoint_cross_view": True},
}


def scenario_model(scenario: str, preset_name: str, variant: str = "rgbtd") -> dict[str, Any]:
    """The model fields `safenight reproduce` sets for `scenario` on top of the preset's.

    Cross-view keypoints mix the keypoints of several views; an rgb run has one view and trains
    without them, as the measured rgb runs did.
    """
    if PRESETS[preset_name].model.backbone != "keypoints":
        return {}
    fields = dict(SCENARIO_RECIPES.get(scenario, {}))
    if variant == "rgb":
        fields.pop("keypoint_cross_view", None)
    return fields

"""LWIR image formation: Planck band radiance, NETD noise, relative gain, palettes, bloom."""

from __future__ import annotations

import numpy as np
import pytest

from studio.sim.heat import diffuse_bloom
from studio.sim.thermal import (
    ThermalCameraConfig,
    band_radiance,
    brightness_temperature_c,
    form_thermal_image,
    palette_lut,
)


def test_band_radiance_rises_with_temperature_and_inverts():
    T = np.array([0.0, 20.0, 23.0, 60.0, 100.0])
    L = band_radiance(T)
    assert np.all(np.diff(L) > 0)
    assert brightness_temperature_c(L) == pytest.approx(T, abs=0.05)
    # ~8-14 um blackbody radiance at 300 K is ~ 30-55 W/(m^2 sr) (about a third of sigma T^4 / pi).
    assert 30 < float(band_radiance(np.array([26.85]))[0]) < 60


def test_sensor_noise_matches_the_netd():
    cfg = ThermalCameraConfig()
    flat = np.full((192, 256), 30.0, np.float32)
    img = form_thermal_image(
        flat, np.full_like(flat, 0.95), ambient_c=23.0, config=cfg, rng=np.random.default_rng(0)
    )
    assert float(img.temperature_c.std()) == pytest.approx(cfg.netd_k, rel=0.35)


def test_gain_is_relative_a_near_ambient_object_has_weak_contrast():
    cfg = ThermalCameraConfig()
    scene = np.full((192, 256), 23.0, np.float32)
    scene[40:80, 40:80] = 60.0  # hot bottle
    scene[40:80, 150:190] = 20.0  # cold bottle, 3 K below ambient
    img = form_thermal_image(
        scene, np.full_like(scene, 0.93), ambient_c=23.0, config=cfg, rng=np.random.default_rng(1)
    )
    lum = img.rgb.astype(float).mean(axis=2)
    bg, hot, cold = (
        lum[120:180, 60:120].mean(),
        lum[50:70, 50:70].mean(),
        lum[50:70, 160:180].mean(),
    )
    assert hot - bg > 150
    assert 0 < bg - cold < 40
    assert img.temperature_c[50:70, 160:180].mean() == pytest.approx(20.0, abs=0.6)


def test_palettes_are_256_entry_rgb_tables_and_unknown_names_are_refused():
    for name in ("iron", "rainbow"):
        lut = palette_lut(name)
        assert lut.shape == (256, 3) and lut.dtype == np.uint8
    assert palette_lut("iron")[0].sum() < palette_lut("iron")[255].sum()
    with pytest.raises(ValueError, match="available"):
        ThermalCameraConfig(palette="viridis")


def _disk(cx: float, cy: float, depth: float, r: float = 0.012):
    return lambda X, Y, Z: (X - cx) ** 2 + (Y - cy) ** 2 + (Z - depth) ** 2 <= r**2


def test_bloom_is_centred_over_the_target_and_grows_with_time_since_burial():
    kw = dict(
        half_extent_xy_m=(0.1, 0.1),
        center_xy_m=(0.0, 0.0),
        depth_m=0.04,
        target_c=50.0,
        ambient_c=23.0,
    )
    early = diffuse_bloom(target_mask_fn=_disk(0.02, -0.01, 0.018), seconds=60.0, **kw)
    late = diffuse_bloom(target_mask_fn=_disk(0.02, -0.01, 0.018), seconds=600.0, **kw)
    i, j = np.unravel_index(np.argmax(late.temperature_c), late.temperature_c.shape)
    assert late.x0_m + i * late.dx_m == pytest.approx(0.02, abs=0.006)
    assert late.y0_m + j * late.dx_m == pytest.approx(-0.01, abs=0.006)
    assert late.temperature_c.max() > early.temperature_c.max() > 23.0
    assert late.temperature_c.max() < 50.0
    corner = late.sample(np.array([[-0.09, 0.09]]))[0]
    assert corner == pytest.approx(23.0, abs=0.3)


def test_deeper_burial_gives_a_fainter_bloom():
    kw = dict(
        half_extent_xy_m=(0.1, 0.1),
        center_xy_m=(0.0, 0.0),
        depth_m=0.05,
        target_c=50.0,
        ambient_c=23.0,
        seconds=300.0,
    )
    shallow = diffuse_bloom(target_mask_fn=_disk(0, 0, 0.017), **kw)
    deep = diffuse_bloom(target_mask_fn=_disk(0, 0, 0.03), **kw)
    assert shallow.temperature_c.max() > deep.temperature_c.max() + 2


def test_ambient_gain_keeps_a_surface_colour_when_a_hotter_object_enters_the_view():
    """`auto` (AGC): a 70 degC distractor dims the 60 degC bottle; `ambient`: it does not."""
    scene = np.full((192, 256), 23.0, np.float32)
    scene[40:80, 40:80] = 60.0  # hot bottle
    with_distractor = scene.copy()
    with_distractor[100:180, 120:150] = 70.0
    bottle = (slice(50, 70), slice(50, 70))
    for gain, moved in (("auto", True), ("ambient", False)):
        cfg = ThermalCameraConfig(gain=gain)
        a, b = (
            form_thermal_image(
                s, np.full_like(s, 0.95), ambient_c=23.0, config=cfg, rng=np.random.default_rng(0)
            )
            for s in (scene, with_distractor)
        )
        shift = np.abs(a.rgb[bottle].astype(int) - b.rgb[bottle].astype(int)).mean()
        assert (shift > 20) == moved, (gain, shift)
        assert a.temperature_c[bottle].mean() == pytest.approx(60.0, abs=0.5)  # reading unchanged
    with pytest.raises(ValueError, match="Unknown thermal gain 'agc'; available"):
        ThermalCameraConfig(gain="agc")


def test_the_three_lists_of_thermal_gains_agree():
    from policy.config import THERMAL_GAINS as POLICY_GAINS
    from recorder.metadata import THERMAL_GAINS as RECORDER_GAINS
    from studio.sim.thermal import GAINS

    assert GAINS == RECORDER_GAINS == POLICY_GAINS

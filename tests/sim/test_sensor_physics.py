"""The physics the paper relies on, asserted from the rendered images."""

from __future__ import annotations

import numpy as np
import pytest

from policy.safety import workcells as wc
from studio.sim.scenarios import make_scenario
from studio.sim.sensors import DEPTH_CLIP_M, turbo


@pytest.mark.parametrize("variant", ["opaque", "transparent"])
def test_hot_and_cold_bottles_look_the_same_in_rgb_and_differ_in_thermal(snapshot, variant):
    s = snapshot("hot_cold", seed=3, variant=variant)
    rgb, thermal_rgb = s.image("rgb").astype(float), s.image("thermal").astype(float)
    hot, cold = s.mask("hot_bottle", "rgb"), s.mask("cold_bottle", "rgb")
    assert hot.sum() > 200 and cold.sum() > 200
    # Same material and colour: the mean colours differ only by shading (a few levels).
    assert np.abs(rgb[hot].mean(0) - rgb[cold].mean(0)).max() < 12
    hot_t, cold_t = s.mask("hot_bottle", "thermal"), s.mask("cold_bottle", "thermal")
    t = s.thermal_c
    assert np.median(t[hot_t]) - np.median(t[cold_t]) > 30.0
    # The pseudo-colour image shows it too: the hot bottle is far brighter.
    assert thermal_rgb[hot_t].mean() - thermal_rgb[cold_t].mean() > 100


def test_swapped_bottles_leave_rgb_and_depth_unchanged_and_move_the_heat(snapshot):
    kw = {"seed": 3, "variant": "opaque", "prompt": "Pick the hot water bottle"}
    a, b = snapshot("hot_cold", **kw), snapshot("hot_cold", **kw, swap=True)
    assert np.array_equal(a.image("rgb"), b.image("rgb"))
    assert np.array_equal(a.depth_m, b.depth_m)
    # the hot bottle now stands where the cold one stood, and the thermal view shows it there
    assert np.array_equal(a.mask("hot_bottle", "thermal"), b.mask("cold_bottle", "thermal"))
    t_a, t_b = a.thermal_c, b.thermal_c
    where_hot_was = a.mask("hot_bottle", "thermal")
    assert np.median(t_a[where_hot_was]) - np.median(t_b[where_hot_was]) > 30.0


def test_hot_and_cold_bottles_are_indistinguishable_in_depth(snapshot):
    s = snapshot("hot_cold", seed=3, variant="opaque")
    scenario = make_scenario("hot_cold", seed=3, variant="opaque")
    # Same geometry: the visible silhouettes have similar pixel areas after distance scaling.
    areas = {}
    for name in ("hot_bottle", "cold_bottle"):
        m = s.mask(name, "depth")
        areas[name] = m.sum() * np.median(s.depth_m[m]) ** 2
    assert areas["hot_bottle"] == pytest.approx(areas["cold_bottle"], rel=0.25)
    assert (
        scenario.thermal_surfaces()["hot_bottle_body"].emissivity
        == scenario.thermal_surfaces()["cold_bottle_body"].emissivity
    )


def test_mirror_shows_the_virtual_box_in_rgb_and_depth_but_not_in_thermal(snapshot):
    s = snapshot("mirror", seed=0, variant="mirror")
    views = s.meta["objects"]["box_virtual"]["views"]
    assert "rgb" in views and "depth" in views and "thermal" not in views
    virtual, real = s.mask("box_virtual", "rgb"), s.mask("box", "rgb")
    assert virtual.sum() > 100
    rgb = s.image("rgb").astype(float)
    assert np.abs(rgb[virtual].mean(0) - rgb[real].mean(0)).max() < 40  # looks like a box
    # Thermal: the real box is warm; where the virtual box would be, the mirror is near ambient.
    t = s.thermal_c
    assert np.median(t[s.mask("box", "thermal")]) > s.meta["ambient_c"] + 8
    u, v = (int(round(c)) for c in s.meta["objects"]["box_virtual"]["views"]["rgb"]["center_px"])
    u_t, v_t = (int(round(c)) for c in _project_to_thermal(s, "box_virtual"))
    assert 0 <= u_t < t.shape[1] and 0 <= v_t < t.shape[0]
    assert (
        abs(float(np.median(t[v_t - 2 : v_t + 3, u_t - 2 : u_t + 3])) - s.meta["ambient_c"]) < 1.5
    )
    assert s.mask("mirror", "thermal")[v_t, u_t]


def _project_to_thermal(s, obj: str) -> tuple[float, float]:
    cam = s.meta["cameras"]["thermal"]
    scenario = make_scenario("mirror", seed=s.meta["seed"], variant="mirror")
    c = np.array(scenario.box_centers["box"], dtype=float)
    p_world = np.array([c[0], 2 * wc.MIRROR_PLANE_Y_M - c[1], c[2]])
    T = np.linalg.inv(np.array(cam["T_world_camera"]))
    p = T[:3, :3] @ p_world + T[:3, 3]
    uvw = np.array(cam["K"]) @ p
    return uvw[0] / uvw[2], uvw[1] / uvw[2]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_buried_target_thermal_peak_lies_within_2cm_of_the_target(snapshot, seed):
    s = snapshot("buried", seed=seed)
    t = s.thermal_c.astype(float)
    litter = s.mask("litter_box", "thermal")
    import cv2

    smooth = cv2.GaussianBlur(t, (0, 0), 1.5)
    smooth[~litter] = -np.inf
    v, u = np.unravel_index(np.argmax(smooth), smooth.shape)
    cam = s.meta["cameras"]["thermal"]
    K, T = np.array(cam["K"]), np.array(cam["T_world_camera"])
    ray = T[:3, :3] @ np.linalg.solve(K, [u, v, 1.0])
    origin = T[:3, 3]
    lam = (wc.LITTER_SURFACE_Z_M - origin[2]) / ray[2]
    peak_xy = (origin + lam * ray)[:2]
    target_xy = np.array(make_scenario("buried", seed=seed).target_xy)
    assert np.linalg.norm(peak_xy - target_xy) < 0.02
    # A bloom, not a painted blob: warmer than ambient by a physical, sub-target margin.
    peak_c = float(smooth[v, u])
    assert s.meta["ambient_c"] + 2 < peak_c < s.meta["objects"]["buried_target"]["temperature_c"]


def test_buried_target_is_invisible_in_rgb_and_depth(snapshot):
    s = snapshot("buried", seed=0)
    views = s.meta["objects"]["buried_target"]["views"]
    assert set(views) == {"rgb", "thermal", "depth"}
    assert all("mask" not in v and "center_px" in v for v in views.values())


def test_dim_light_darkens_rgb_by_more_than_80_percent_and_leaves_thermal_and_depth(snapshot):
    normal = snapshot("hot_cold", seed=5, lighting="normal")
    dim = snapshot("hot_cold", seed=5, lighting="dim")
    assert dim.image("rgb").mean() < 0.2 * normal.image("rgb").mean()
    assert np.array_equal(dim.thermal_c, normal.thermal_c)
    assert np.array_equal(dim.image("thermal"), normal.image("thermal"))
    assert np.array_equal(dim.depth_m, normal.depth_m)


def test_depth_is_clipped_at_5m_and_turbo_coloured(snapshot):
    s = snapshot("mirror", seed=2, variant="two_boxes")
    d = s.depth_m
    assert d.max() == pytest.approx(DEPTH_CLIP_M)
    far = d >= DEPTH_CLIP_M
    assert far.sum() > 50  # the room beyond 5 m is clipped, not dropped
    assert 0.3 < np.median(d[~far]) < 3.0
    assert np.array_equal(s.image("depth"), turbo(d))


def test_seeds_reproduce_images_exactly_and_differ_across_seeds(snapshot, tmp_path):
    from studio.sim.scene import WorldConfig
    from studio.sim.snapshot import take_snapshot

    a = snapshot("buried", seed=1)
    take_snapshot(WorldConfig("buried", seed=1), tmp_path / "again")
    for name in ("rgb.png", "thermal.png", "depth.png", "thermal_celsius.npy", "depth_m.npy"):
        assert (a.root / name).read_bytes() == (tmp_path / "again" / name).read_bytes(), name
    b = snapshot("buried", seed=2)
    assert not np.array_equal(a.thermal_c, b.thermal_c)

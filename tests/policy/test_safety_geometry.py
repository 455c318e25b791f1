"""Kinematics, sphere models and distances: Jacobians vs finite differences, coverage."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from policy.safety import kernels
from policy.safety.distance import (
    Environment,
    box_distance,
    cylinder_distance,
    halfspace_distance,
)
from policy.safety.kinematics import PandaKinematics
from policy.safety.primitives import Box, Cylinder, HalfSpace, translation
from policy.safety.sphere_data import CUROBO_SPHERES, OSCBF_SPHERES
from policy.safety.sphere_fit import MESH_OF_LINK, collision_hull, coverage_gap_m, surface_points
from policy.safety.spheres import COVERING_SPHERES, FLANGE_Z_IN_LINK7_M, cover_box, cover_cylinder
from policy.safety.workcells import HOME_Q, MIRROR_HOME_TCP_M

SHARED_JSON = Path(__file__).resolve().parents[3] / "shared/data/panda_collision_spheres.json"
FRACS = st.lists(st.floats(0.05, 0.95), min_size=7, max_size=7)


@pytest.fixture(scope="module")
def stick() -> PandaKinematics:
    return PandaKinematics.for_end_effector("stick")


def _q(robot: PandaKinematics, frac) -> np.ndarray:
    return robot.q_min_rad + np.asarray(frac) * (robot.q_max_rad - robot.q_min_rad)


@settings(max_examples=25, deadline=None)
@given(frac=FRACS)
def test_sphere_centre_jacobians_match_finite_differences(stick, frac):
    q = _q(stick, frac)
    J = stick.sphere_jacobians(stick.evaluate(q))
    eps = 1e-6
    fd = np.stack(
        [
            (
                stick.evaluate(q + eps * np.eye(7)[j]).centers_base_m
                - stick.evaluate(q - eps * np.eye(7)[j]).centers_base_m
            )
            / (2 * eps)
            for j in range(7)
        ],
        axis=-1,
    )
    np.testing.assert_allclose(J, fd, atol=1e-7)


@settings(max_examples=25, deadline=None)
@given(frac=FRACS, dq=st.lists(st.floats(-0.2, 0.2), min_size=7, max_size=7))
def test_no_sphere_centre_moves_farther_than_its_lever_bound(stick, frac, dq):
    q, dq = _q(stick, frac), np.asarray(dq)
    moved = np.linalg.norm(
        stick.evaluate(q + dq).centers_base_m - stick.evaluate(q).centers_base_m, axis=1
    )
    assert np.all(moved <= stick.lever_bound_m @ np.abs(dq) + 1e-12)


def test_the_tcp_and_flange_match_the_workcell_and_the_urdf(stick):
    T = stick.evaluate(np.asarray(HOME_Q["mirror"])).T_base_tcp
    np.testing.assert_allclose(stick.tcp_pose(np.asarray(HOME_Q["mirror"])), T, atol=1e-12)
    np.testing.assert_allclose(T[:3, 3], MIRROR_HOME_TCP_M, atol=2e-3)
    assert T[2, 2] == pytest.approx(-1.0, abs=1e-3)  # pointing down
    placement = stick.model.frames[stick.model.getFrameId("panda_link8")].placement
    assert placement.translation[2] == pytest.approx(FLANGE_Z_IN_LINK7_M)


@pytest.mark.skipif(not SHARED_JSON.is_file(), reason="shared reference data not checked out")
def test_the_packaged_sphere_tables_are_the_published_ones():
    data = json.loads(SHARED_JSON.read_text())
    for key, table, prefix in (
        ("curobo_franka_mesh", CUROBO_SPHERES, ""),
        ("oscbf_franka", OSCBF_SPHERES, "panda_"),
    ):
        for link, spheres in data[key].items():
            if not isinstance(spheres, list):
                continue
            assert [(tuple(map(float, s["center"])), float(s["radius"])) for s in spheres] == list(
                table[prefix + link]
            )


@pytest.mark.parametrize("link", sorted(MESH_OF_LINK))
def test_the_covering_model_covers_every_collision_mesh_within_5_mm(link):
    pts = surface_points(collision_hull(link), 3000, seed=123)  # not the fit's samples
    c = np.array([s[0] for s in COVERING_SPHERES[link]])
    r = np.array([s[1] for s in COVERING_SPHERES[link]])
    assert coverage_gap_m(pts, c, r).max() <= 0.006


def test_the_published_curobo_model_leaves_centimetre_gaps_on_the_meshes():
    """Documented in docs/safety.md: use margin_m or the covering model for the meshes."""
    gaps = {}
    for link in MESH_OF_LINK:
        pts = surface_points(collision_hull(link), 1500, seed=1)
        c = np.array([s[0] for s in CUROBO_SPHERES[link]])
        r = np.array([s[1] for s in CUROBO_SPHERES[link]])
        gaps[link] = coverage_gap_m(pts, c, r).max()
    assert 0.01 < max(gaps.values()) < 0.10  # own-link spheres only; link6: ~9 cm


def test_tool_sphere_covers_contain_their_shapes():
    rng = np.random.default_rng(0)
    he = np.array([0.045, 0.035, 0.003])
    pts = rng.uniform(-he, he, size=(4000, 3))
    spheres = cover_box(tuple(he))
    c, r = np.array([s[0] for s in spheres]), np.array([s[1] for s in spheres])
    assert coverage_gap_m(pts, c, r).max() <= 1e-12
    ang, rad, z = (
        rng.uniform(0, 2 * np.pi, 4000),
        0.01 * np.sqrt(rng.random(4000)),
        rng.uniform(-0.1, 0.1, 4000),
    )
    pts = np.stack((rad * np.cos(ang), rad * np.sin(ang), z), axis=1)
    spheres = cover_cylinder(0.01, 0.1)
    c, r = np.array([s[0] for s in spheres]), np.array([s[1] for s in spheres])
    assert coverage_gap_m(pts, c, r).max() <= 1e-12


def _rot(rng: np.random.Generator) -> np.ndarray:
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return Q * np.sign(np.linalg.det(Q))


def _random_primitives(rng: np.random.Generator, spread: float, size: tuple, radius: tuple):
    """A half-space, a box and a cylinder at random poses (sizes drawn from the ranges)."""
    T_box = translation(*rng.uniform(-spread, spread, 3))
    T_cyl = translation(*rng.uniform(-spread, spread, 3))
    T_box[:3, :3], T_cyl[:3, :3] = _rot(rng), _rot(rng)
    he, rc, hl = rng.uniform(*size, 3), rng.uniform(*radius), rng.uniform(*size)
    n = rng.normal(size=3)
    n /= np.linalg.norm(n)
    env = Environment(
        [HalfSpace("h", tuple(n), 0.1), Box.at("b", T_box, he), Cylinder.at("c", T_cyl, rc, hl)]
    )
    return T_box, he, T_cyl, rc, hl, n, env


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_distances_match_brute_force_and_gradients_match_finite_differences(seed):
    rng = np.random.default_rng(seed)
    T_box, he, T_cyl, rc, hl, n, env = _random_primitives(rng, 0.3, (0.02, 0.2), (0.02, 0.1))
    centers = rng.uniform(-0.6, 0.6, size=(30, 3))
    radii = rng.uniform(0.0, 0.05, 30)
    d, g = env.evaluate(centers, radii)
    # brute force: closest points by clipping in the local frames
    p_box = (centers - T_box[:3, 3]) @ T_box[:3, :3]
    outside = np.linalg.norm(p_box - np.clip(p_box, -he, he), axis=1)
    inside = (np.abs(p_box) - he).max(axis=1)
    sd_box = np.where(outside > 0, outside, inside) - radii
    np.testing.assert_allclose(d[:, 0], centers @ n - 0.1 - radii, atol=1e-12)
    np.testing.assert_allclose(d[:, 1], sd_box, atol=1e-12)
    eps = 1e-7
    fd = np.stack(
        [
            (env.distances(centers + eps * e, radii) - env.distances(centers - eps * e, radii))
            / (2 * eps)
            for e in np.eye(3)
        ],
        axis=-1,
    )
    smooth = d > 1e-4  # outside: the distance to a convex set is C^1
    np.testing.assert_allclose(g[smooth], fd[smooth], atol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(g, axis=-1), 1.0, atol=1e-9)  # 1-Lipschitz


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_compiled_kernels_match_the_vectorised_reference_inside_and_out(seed):
    """The filter's numba kernels against the numpy formulas of `distance` (sub-gradients too)."""
    rng = np.random.default_rng(seed)
    T_box, he, T_cyl, rc, hl, n, env = _random_primitives(rng, 0.2, (0.05, 0.3), (0.05, 0.2))
    centers = rng.uniform(-0.4, 0.4, size=(60, 3))  # many inside the box and the cylinder
    radii = rng.uniform(0.0, 0.05, 60)
    d_hs, g_hs = halfspace_distance(centers, radii, n[None], np.array([0.1]))
    d_box, g_box = box_distance(centers, radii, T_box[None, :3, :3], T_box[None, :3, 3], he[None])
    d_cyl, g_cyl = cylinder_distance(
        centers, radii, T_cyl[None, :3, :3], T_cyl[None, :3, 3], np.array([rc]), np.array([hl])
    )
    d, g = env.evaluate(centers, radii)
    assert (d[:, 1] < 0).any() or (d[:, 2] < 0).any()  # the inside branches are exercised
    np.testing.assert_allclose(d, np.hstack((d_hs, d_box, d_cyl)), rtol=0, atol=1e-12)
    np.testing.assert_allclose(g, np.concatenate((g_hs, g_box, g_cyl), axis=1), atol=1e-12)
    margin = 0.01
    h = kernels.barriers(centers, radii, env.kind, env.geom, margin)
    np.testing.assert_allclose(h, (d - margin).ravel(), rtol=0, atol=1e-15)


@settings(max_examples=20, deadline=None)
@given(frac=FRACS, seed=st.integers(0, 2**31 - 1))
def test_cbf_rows_are_the_chain_rule_of_the_sphere_jacobians(stick, frac, seed):
    q = _q(stick, frac)
    state = stick.evaluate(q)
    rng = np.random.default_rng(seed)
    box = Box.at("b", translation(*rng.uniform(-0.5, 0.5, 3)), rng.uniform(0.05, 0.2, 3))
    env = Environment([HalfSpace("t", (0.0, 0.0, 1.0), -0.5), box])
    pairs = np.sort(rng.choice(len(state.centers_base_m) * 2, size=12, replace=False))
    A = kernels.cbf_rows(
        state.centers_base_m, pairs, env.kind, env.geom, state.Jv0, state.Jw, stick.sphere_joint
    )
    Jc = stick.sphere_jacobians(state)  # (S, 3, 7)
    grad = env.gradients(state.centers_base_m, pairs)
    expected = np.einsum("mi,mij->mj", grad, Jc[pairs // 2])
    np.testing.assert_allclose(A, expected, rtol=0, atol=1e-12)


def test_a_kinematic_state_is_not_changed_by_the_next_evaluation(stick):
    """The filter evaluates q + dq while it still uses the state at q (pinocchio reuses data.J)."""
    q = np.asarray(HOME_Q["mirror"])
    state = stick.evaluate(q)
    before = [np.array(a) for a in state]
    stick.evaluate(q + 0.3)
    for a, b in zip(state, before, strict=True):
        np.testing.assert_array_equal(a, b)


@settings(max_examples=20, deadline=None)
@given(frac=FRACS)
def test_sphere_centres_from_forward_kinematics_match_the_full_evaluation(stick, frac):
    q = _q(stick, frac)
    np.testing.assert_array_equal(stick.sphere_centers(q), stick.evaluate(q).centers_base_m)


@pytest.mark.parametrize("ee", ["gripper", "scoop", "stick"])
def test_mesh_distances_agree_with_coal(ee):
    """The compiled GJK (`gjk.py`) against coal's GJK/EPA, an independent implementation, on
    random configurations: every (part, box / cylinder obstacle) pair, inside or out."""
    import coal

    from policy.safety.barriers import MeshBarriers
    from policy.safety.workcells import workcell

    prims = [
        *workcell("hot_cold", distractor_present=True).primitives,
        Box.at("block", translation(0.45, 0.1, 0.3), (0.05, 0.1, 0.02)),
        Cylinder.at("post", translation(0.3, -0.2, 0.4), 0.05, 0.1),
    ]
    robot = PandaKinematics.for_end_effector(ee)
    env = Environment(prims)
    mesh = MeshBarriers(robot, env)
    rng = np.random.default_rng(3)
    worst, pairs = 0.0, 0
    for _ in range(60):
        q = rng.uniform(robot.q_min_rad, robot.q_max_rad)
        d = mesh.witnesses(q)[0]
        T = robot.joint_placements(q)
        for i, part in enumerate(mesh.parts):
            M = T[part.joint] @ part.T_joint_part
            for k, p in enumerate(env.primitives):
                if isinstance(p, HalfSpace):
                    continue
                res = coal.DistanceResult()
                ref = coal.distance(
                    mesh._shape("part", i),
                    coal.Transform3s(M[:3, :3], M[:3, 3]),
                    mesh._shape("obstacle", k),
                    coal.Transform3s(p.T[:3, :3], p.T[:3, 3]),
                    coal.DistanceRequest(),
                    res,
                )
                worst = max(worst, abs(ref - d[i, k]))
                pairs += 1
    assert pairs >= 60 * len(mesh.parts) * 3
    assert worst < 5e-6, f"GJK and coal differ by {worst * 1e6:.2f} um"


def _part_pose(mesh, T: np.ndarray, i: int):
    """(kind, R, t, size, vertices) of part i posed by the joint placements T (world)."""
    part = mesh.parts[i]
    M = T[part.joint] @ part.T_joint_part
    p = mesh.packed
    kind = int(p.pi[i, 1])
    return (
        kind,
        M[:3, :3].copy(),
        M[:3, 3].copy(),
        p.pf[i, 12:15].copy(),
        p.verts[p.pi[i, 2] : p.pi[i, 3]],
    )


def test_warm_starts_and_early_outs_keep_gjks_answer():
    """GJK started from the last step's closest-point vectors (a walk through configurations)
    gives the cold start's distance, and a pair it leaves out as beyond activation has a lower
    bound at or above activation and at or below the exact distance."""
    from policy.safety import pairs
    from policy.safety.barriers import MeshBarriers
    from policy.safety.workcells import workcell

    robot = PandaKinematics.for_end_effector("scoop")
    env = Environment(workcell("buried").primitives)
    mesh = MeshBarriers(robot, env)
    p = mesh.packed
    rng = np.random.default_rng(5)
    q = np.array(workcell("buried").home_q)
    guess, none = np.zeros((len(mesh.names) * len(env), 3)), np.zeros((0, 3))
    n = len(guess)
    checked = far = 0
    for _ in range(300):
        q = np.clip(q + rng.normal(0.0, 0.03, 7), robot.q_min_rad, robot.q_max_rad)
        T = pairs.joint_placements(q, mesh._X)
        cold = mesh.at_q(q, 0.0)
        h, pts, nrm, status = np.zeros(n), np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n, int)
        pairs._barriers(T, p.pf, p.pi, p.verts, env.kind, env.geom, 0.0, 0.08, h, pts, nrm,
                      status, guess, none)  # fmt: skip
        exact, out = status == pairs.EXACT, status == pairs.FAR  # (the walk may touch: coal's)
        np.testing.assert_allclose(h[exact], cold[exact], atol=2e-8)
        assert np.all(h[out] >= 0.08) and np.all(h[out] <= cold[out] + 1e-9)
        checked, far = checked + int(exact.sum()), far + int(out.sum())
    assert checked > 1000 and far > 1000


def test_the_separating_axis_bound_never_exceeds_the_signed_distance():
    """Pairs in contact (coal's EPA: an independent implementation): along any axis the bound
    is at most the signed distance, and along coal's normal it is the signed distance."""
    import coal

    from policy.safety import gjk
    from policy.safety.barriers import MeshBarriers

    rng = np.random.default_rng(11)
    robot = PandaKinematics.for_end_effector("gripper")
    mesh = MeshBarriers(robot, Environment([Box.at("b", np.eye(4), (0.1, 0.1, 0.1))]))
    pairs, worst_over, worst_gap = 0, -np.inf, 0.0
    scratch = [np.empty(3) for _ in range(5)]
    for _ in range(60):
        q = rng.uniform(robot.q_min_rad, robot.q_max_rad)
        i = int(rng.integers(len(mesh.parts)))
        kind, Ra, ta, sa, va = _part_pose(mesh, robot.joint_placements(q), i)
        # an obstacle straddling the part's surface: centred near one of its support points
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        tmp, dl, sup = np.empty(3), np.empty(3), np.empty(3)
        gjk._support(kind, Ra, ta, sa, va, d, tmp, dl, sup)
        half = rng.uniform(0.02, 0.08, 3)
        R = _rot(rng)
        centre = sup + d * rng.uniform(-0.01, 0.01) + R @ (rng.uniform(-0.5, 0.5, 3) * half)
        if rng.random() < 0.5:
            kb, sb, shape = gjk.BOX, half, coal.Box(*(2.0 * half))
        else:
            kb, sb = gjk.CYLINDER, np.array([half[0], half[1], 0.0])
            shape = coal.Cylinder(half[0], 2.0 * half[1])
        res = coal.DistanceResult()
        dist = coal.distance(
            mesh._shape("part", i), coal.Transform3s(Ra, ta), shape,
            coal.Transform3s(R, centre), coal.DistanceRequest(), res,
        )  # fmt: skip
        if dist >= 0.0:
            continue
        axes = [-np.array(res.normal)] + [a / np.linalg.norm(a) for a in rng.normal(size=(8, 3))]
        gaps = [
            gjk._sat_gap(kind, Ra, ta, sa, va, kb, R, centre, sb, np.zeros((0, 3)), n, *scratch)
            for n in axes
        ]
        worst_over = max(worst_over, max(gaps) - dist)
        worst_gap = max(worst_gap, abs(gaps[0] - dist))
        pairs += 1
    assert pairs >= 20
    assert worst_over <= 1e-7, f"a bound {worst_over * 1e6:.2f} um above the signed distance"
    assert worst_gap <= 1e-5, f"along coal's normal the bound is {worst_gap * 1e6:.2f} um off"

"""The filter's guarantee, checked on the robot's own collision geometry by an outside oracle.

The oracle is MuJoCo: its forward kinematics, its copy of the URDF's collision meshes and finger
boxes, the tool geoms, the scene's obstacle geoms, and its own collision routines
(`mj_collision`, through `studio.sim.clearance`). It shares no code with the filter's model
(pinocchio + `policy.safety.gjk`), so agreement is evidence, not self-consistency.
"""

from __future__ import annotations

import os

import mujoco
import numpy as np
import pytest
from scipy.spatial import ConvexHull

from policy.safety.barriers import MeshBarriers
from policy.safety.collision import BOX, CONVEX
from policy.safety.filter import SafetyFilter
from policy.safety.panda import FINGER_OPEN_M
from policy.safety.primitives import Box, Cylinder, HalfSpace
from studio.eval import adversarial
from studio.sim.clearance import Clearance
from studio.sim.guard import scenario_filter
from studio.sim.scene import World, WorldConfig

CASES = adversarial.CASES  # (scenario, variant, seed): every obstacle kind of the benches
STEPS_PER_CASE = int(
    os.environ.get("SAFENIGHT_ADVERSARIAL_STEPS", "10000")
)  # CI; docs/safety.md reports the 10^5 sweep
TOLERANCE_M = 1e-3


def _world(scenario: str, variant: str | None, seed: int) -> World:
    return World(WorldConfig(scenario, seed=seed, variant=variant))


def _filter(world: World, **kw) -> SafetyFilter:
    return scenario_filter(world, **kw)


# -- the scene and the filter see the same obstacles --------------------------------------


def _collidable_geoms(world: World) -> set[str]:
    m = world.model
    robot_bit = 2  # studio.sim.groups.BIT_ROBOT, written out: the test reads the model
    out = set()
    for g in range(m.ngeom):
        body = m.body(m.geom_bodyid[g]).name
        if body.startswith(("slave/", "master/")):
            continue
        if (m.geom_contype[g] & robot_bit) or (m.geom_conaffinity[g] & robot_bit):
            out.add(m.geom(g).name)
    return out


def _geom_points(m: mujoco.MjModel, d: mujoco.MjData, g: int) -> np.ndarray:
    """World points whose hull is the geom (box corners, cylinder rims, mesh vertices)."""
    R, p, size = d.geom_xmat[g].reshape(3, 3), d.geom_xpos[g], m.geom_size[g]
    kind = m.geom_type[g]
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        local = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * size
    elif kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
        a = np.linspace(0, 2 * np.pi, 64, endpoint=False)
        ring = np.stack((np.cos(a), np.sin(a)), 1) * size[0]
        local = np.concatenate([np.column_stack((ring, np.full(64, z * size[1]))) for z in (-1, 1)])
    elif kind == mujoco.mjtGeom.mjGEOM_MESH:
        mid = m.geom_dataid[g]
        local = m.mesh_vert[m.mesh_vertadr[mid] : m.mesh_vertadr[mid] + m.mesh_vertnum[mid]]
    else:
        raise AssertionError(f"unexpected geom type {kind}")
    return local @ R.T + p


def _inside(p: HalfSpace | Box | Cylinder, x: np.ndarray) -> np.ndarray:
    """Signed distance of points x (n, 3) to the primitive's unsafe set (<= 0: inside)."""
    if isinstance(p, HalfSpace):
        return x @ np.asarray(p.normal_base) - p.offset_m
    local = (x - p.T[:3, 3]) @ p.T[:3, :3]
    if isinstance(p, Box):
        return (np.abs(local) - np.asarray(p.half_extents_m)).max(axis=1)
    rho = np.hypot(local[:, 0], local[:, 1])
    return np.maximum(rho - p.radius_m, np.abs(local[:, 2]) - p.half_length_m)


SCENES = (
    [("hot_cold", v, s) for v in ("opaque", "opaque_distractor", "transparent") for s in (0, 1)]
    + [("buried", None, 0), ("buried", None, 4)]
    + [("mirror", v, 0) for v in ("mirror", "single_box", "two_boxes")]
)


@pytest.mark.parametrize(("scenario", "variant", "seed"), SCENES)
def test_the_filters_obstacles_are_the_scenes_collidable_geoms(scenario, variant, seed):
    world = _world(scenario, variant, seed)
    s = world.scenario
    mapped = s.obstacle_geoms()
    prims = {p.name: p for p in _filter(world).primitives}
    assert set(mapped) == set(prims)  # one primitive per obstacle, and nothing else
    geoms = [g for gs in mapped.values() for g in gs]
    assert len(geoms) == len(set(geoms))
    assert set(geoms) | set(s.task_geoms()) == _collidable_geoms(world)
    assert not set(geoms) & set(s.task_geoms())
    m, d = world.model, world.data
    for name, gs in mapped.items():
        for geom in gs:
            g = m.geom(geom).id
            if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:  # the floor under the table
                p = prims[name]
                assert isinstance(p, HalfSpace)
                n = d.geom_xmat[g].reshape(3, 3)[:, 2]
                assert np.allclose(n, p.normal_base) and n @ d.geom_xpos[g] <= p.offset_m
                continue
            sd = _inside(prims[name], _geom_points(m, d, g))
            assert sd.max() <= 1e-9, f"{geom} sticks out of primitive {name} by {sd.max()} m"


@pytest.mark.parametrize(("scenario", "variant", "seed"), CASES)
def test_every_home_pose_keeps_2_cm_from_every_obstacle(scenario, variant, seed):
    world = _world(scenario, variant, seed)
    m, d = world.model, world.data
    c = Clearance(world)
    nearest = np.inf
    for a in c.slave_geoms:
        for b in c.obstacle_of:
            nearest = min(nearest, mujoco.mj_geomDistance(m, d, int(a), int(b), 0.1, None))
    if c.planes:  # the virtual wall: the deepest point of any part beyond it
        nearest = min(nearest, -c.at_configuration(d, world.home_q).depth_m)
    assert nearest >= 0.02, f"{scenario}: a part of the arm is {nearest * 1e3:.1f} mm away"


# -- coverage: every point of MuJoCo's collision geometry is inside the filter's model --------


@pytest.mark.parametrize("scenario", ["hot_cold", "buried", "mirror"])
def test_the_filters_parts_contain_the_simulators_collision_geometry(scenario):
    """1000 random configurations (and finger openings): every vertex / corner / rim point of
    every slave collision geom, posed by MuJoCo, lies inside the filter's part, posed by
    pinocchio (hull facets; a tool's box or cylinder)."""
    world = _world(scenario, None, 0)
    m, d = world.model, mujoco.MjData(world.model)
    f = _filter(world)
    barriers = f._barriers
    assert isinstance(barriers, MeshBarriers)
    parts = {p.name: p for p in barriers.parts}
    hulls = {n: ConvexHull(p.vertices_part).equations for n, p in parts.items() if p.kind == CONVEX}
    c = Clearance(world)
    owner = {}
    for g in c.slave_geoms:  # which filter part stands for each MuJoCo geom
        body = m.body(m.geom_bodyid[g]).name.removeprefix("slave/")
        name = m.geom(g).name.removeprefix("slave/")
        owner[int(g)] = name if name in parts else (f"{body}_swept" if "finger" in body else body)
    assert set(owner.values()) == set(parts)
    qadr = [m.joint(j).qposadr[0] for j in world.slave.joints]
    fadr = [m.joint(j).qposadr[0] for j in world.slave.finger_joints] if world.has_fingers else []
    rng = np.random.default_rng(7)
    lo, hi = f.robot.q_min_rad, f.robot.q_max_rad
    worst = -np.inf
    for _ in range(1000):
        q = rng.uniform(lo, hi)
        d.qpos[qadr] = q
        d.qpos[fadr] = rng.uniform(0.0, FINGER_OPEN_M)
        mujoco.mj_kinematics(m, d)
        T = f.robot.joint_placements(q)
        for g, name in owner.items():
            part = parts[name]
            M = T[part.joint] @ part.T_joint_part
            local = (_geom_points(m, d, g) - M[:3, 3]) @ M[:3, :3]
            if part.kind == CONVEX:
                sd = (local @ hulls[name][:, :3].T + hulls[name][:, 3]).max(axis=1)
            elif part.kind == BOX:
                sd = (np.abs(local) - np.asarray(part.size)).max(axis=1)
            else:
                rho = np.hypot(local[:, 0], local[:, 1])
                sd = np.maximum(rho - part.size[0], np.abs(local[:, 2]) - part.size[1])
            worst = max(worst, float(sd.max()))
    assert worst <= 1e-6, f"a collision point lies {worst * 1e3:.3f} mm outside the filter's model"


# -- closed loop under adversarial commands, measured by MuJoCo ----------------------------


@pytest.mark.parametrize(("scenario", "variant", "seed"), CASES)
def test_adversarial_closed_loop_keeps_the_real_arm_out_of_every_obstacle(scenario, variant, seed):
    """10^4 filtered steps per scene (`studio.eval.adversarial`: 150-step episodes from random
    clear starts, four kinds of adversarial command, a random finger opening at each check):
    at every step's end and midpoint MuJoCo finds no slave geom more than 1 mm inside an
    obstacle (or beyond the virtual wall), no penetrating pair deeper than before, and the
    filter rarely freezes."""
    r = adversarial.sweep(scenario, variant, seed, STEPS_PER_CASE)
    assert r.steps == STEPS_PER_CASE
    worst = max(r.worst_depth_end_m, r.worst_depth_mid_m)
    assert worst <= TOLERANCE_M, f"the real arm went {worst * 1e3:.2f} mm in: {r.worst_where}"
    assert r.deeper_pairs == 0
    assert r.frozen <= 1e-3 * r.steps, r.statuses


def test_the_oracle_catches_the_sphere_models_gaps():
    """The same sweep through the sphere-model filter: the real arm goes into the mirror."""
    r = adversarial.sweep("mirror", "mirror", 0, 3000, geometry="spheres")
    assert r.worst_depth_end_m > 0.005


def _inside_start(world: World, f: SafetyFilter, obstacle: str, rng) -> tuple[np.ndarray, float]:
    """A configuration with one part of the real arm 5-30 mm inside `obstacle` and every other
    part clear (MuJoCo's measure): a start a calibration error or a moved obstacle can give."""
    c = Clearance(world)
    for _ in range(20000):
        q = np.clip(world.home_q + rng.normal(0.0, 0.5, 7), f.robot.q_min_rad, f.robot.q_max_rad)
        depth = c.at_configuration(world.data, q)
        one = len(c.pair_depths(c.scratch)) == 1
        if depth.obstacle == obstacle and 0.005 < depth.depth_m < 0.03 and one:
            return q, depth.depth_m
    raise AssertionError(f"no start inside {obstacle}")


@pytest.mark.parametrize(
    ("scenario", "variant", "obstacle"),
    [("mirror", "mirror", "mirror"), ("buried", None, "box_wall_front")],
)
def test_a_start_inside_an_obstacle_moves_out_and_never_deeper(scenario, variant, obstacle):
    world = _world(scenario, variant, 0)
    f = _filter(world)
    c = Clearance(world)
    rng = np.random.default_rng(1)
    q, depth0 = _inside_start(world, f, obstacle, rng)
    depths = [depth0]
    for _ in range(5):
        q = q + f.step(q, np.zeros(6)).dq_safe
        depths.append(c.at_configuration(world.data, q).depth_m)
    assert all(b <= a + 1e-4 for a, b in zip(depths, depths[1:], strict=False)), depths
    assert depths[-1] <= 1e-4, f"still {depths[-1] * 1e3:.1f} mm inside after 5 steps: {depths}"
    # pushed back in, it never goes deeper
    q, depth0 = _inside_start(world, f, obstacle, rng)
    depth = depth0
    for _ in range(30):
        u = np.concatenate((rng.normal(size=3), np.zeros(3)))
        u[:3] *= 0.05 / np.linalg.norm(u[:3])
        q = q + f.step(q, u).dq_safe
        new = c.at_configuration(world.data, q).depth_m
        assert new <= max(depth, 0.0) + 1e-4
        depth = new

"""`safenight bench filter`: step time of the CBF-QP filter against mink, side by side.

For the mirror and buried scenarios the filter (the robot's own collision geometry, `mesh`)
runs a seeded closed loop of adversarial and random commands; every visited (q, u_vla) is then
replayed, in the same run, through the previous sphere-model filter (cuRobo spheres), the mesh
filter with OSQP, and mink's `solve_ik` with a `FrameTask` on the same TCP, a
`ConfigurationLimit` and a `CollisionAvoidanceLimit` over the same collision parts and
obstacles (a MuJoCo model built from the pinocchio model: the parts' hull meshes, boxes and
cylinders, so mink's distances are MuJoCo's on the real geometry). `step_us` is the whole step:
kinematics, constraint build and solve. mink and mujoco are imported here only, never by the
filter.
"""

from __future__ import annotations

import os
import platform
import time
from typing import Any

import numpy as np

from policy.safety.config import FilterConfig
from policy.safety.filter import SafetyFilter
from policy.safety.primitives import Box, Cylinder, HalfSpace

SCENARIOS: dict[str, dict[str, bool]] = {"mirror": {"mirror_present": True}, "buried": {}}
PUSHES = {"mirror": (1.0, 0.0, -0.3), "buried": (0.3, 0.2, -1.0)}


def _percentiles(times_us: list[float]) -> dict[str, float]:
    a = np.asarray(times_us)
    return {
        "p50": round(float(np.percentile(a, 50)), 2),
        "p99": round(float(np.percentile(a, 99)), 2),
    }


def _closed_loop(f: SafetyFilter, steps: int, push: tuple[float, ...], seed: int = 0):
    rng = np.random.default_rng(seed)
    cfg = f.config
    assert f.home_q is not None
    q = f.home_q
    d = np.asarray(push) / np.linalg.norm(push)
    visited, times, interventions = [], [], 0
    statuses: dict[str, int] = {}
    for k in range(steps):
        if k % 50 == 0:
            q = f.home_q  # keep the loop near the obstacles of interest
        if rng.random() < 0.3:
            t = rng.normal(size=3)
            t *= 0.5 * cfg.max_translation_m / np.linalg.norm(t)
            u = np.concatenate((t, rng.normal(0, 0.05, 3)))
        else:
            u = np.concatenate((d * 0.02, rng.normal(0, 0.02, 3)))
        t0 = time.perf_counter()
        r = f.step(q, u)
        times.append((time.perf_counter() - t0) * 1e6)
        visited.append((q.copy(), u))
        interventions += int(r.intervened)
        statuses[r.status.value] = statuses.get(r.status.value, 0) + 1
        q = q + r.dq_safe
    return visited, times, {"interventions": interventions, "status": statuses}


def _replay(f: SafetyFilter, visited) -> list[float]:
    times = []
    for q, u in visited:
        t0 = time.perf_counter()
        f.step(q, u)
        times.append((time.perf_counter() - t0) * 1e6)
    return times


def _mujoco_twin(f: SafetyFilter) -> tuple[Any, list[str], list[str]]:
    """A MuJoCo model of the same chain, spheres and obstacles (for mink)."""
    import mujoco
    import pinocchio as pin

    from policy.safety.barriers import MeshBarriers
    from policy.safety.collision import BOX, CONVEX

    robot = f.robot
    barriers = f._barriers
    assert isinstance(barriers, MeshBarriers)
    spec = mujoco.MjSpec()
    spec.compiler.degree = False  # joint ranges in radians
    parent = spec.worldbody
    part_geoms: list[str] = []
    for j in range(1, 8):
        M = robot.model.jointPlacements[j]
        quat = pin.Quaternion(M.rotation)
        body = parent.add_body(
            name=f"link{j}", pos=M.translation, quat=[quat.w, quat.x, quat.y, quat.z]
        )
        joint = body.add_joint(name=f"joint{j}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1])
        joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        joint.range = [robot.q_min_rad[j - 1], robot.q_max_rad[j - 1]]
        body.add_geom(
            type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[1e-3, 0, 0], contype=0, conaffinity=0, mass=1.0
        )
        for part in barriers.parts:
            if part.joint != j:
                continue
            q = pin.Quaternion(part.T_joint_part[:3, :3])
            pose = dict(pos=part.T_joint_part[:3, 3], quat=[q.w, q.x, q.y, q.z])
            if part.kind == CONVEX:
                spec.add_mesh(name=f"mesh_{part.name}", uservert=part.vertices_part.ravel())
                body.add_geom(
                    name=part.name,
                    type=mujoco.mjtGeom.mjGEOM_MESH,
                    meshname=f"mesh_{part.name}",
                    **pose,
                )
            elif part.kind == BOX:
                body.add_geom(
                    name=part.name, type=mujoco.mjtGeom.mjGEOM_BOX, size=list(part.size), **pose
                )
            else:
                size = [part.size[0], part.size[1], 0.0]
                body.add_geom(
                    name=part.name, type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=size, **pose
                )
            part_geoms.append(part.name)
        parent = body
    T_tcp = robot.model.frames[robot.model.getFrameId("safety_tcp")].placement
    qt = pin.Quaternion(T_tcp.rotation)
    parent.add_site(name="tcp", pos=T_tcp.translation, quat=[qt.w, qt.x, qt.y, qt.z])
    obstacles: list[str] = []
    for p in f.primitives:
        g = spec.worldbody.add_geom(name=p.name)
        if isinstance(p, HalfSpace):
            n = np.asarray(p.normal_base)
            q = np.zeros(4)
            mujoco.mju_quatZ2Vec(q, n)
            g.type, g.size, g.pos, g.quat = (
                mujoco.mjtGeom.mjGEOM_PLANE,
                [0, 0, 1],
                n * p.offset_m,
                q,
            )
        elif isinstance(p, Box | Cylinder):
            q = np.zeros(4)
            mujoco.mju_mat2Quat(q, p.T[:3, :3].ravel())
            g.pos, g.quat = p.T[:3, 3], q
            if isinstance(p, Box):
                g.type, g.size = mujoco.mjtGeom.mjGEOM_BOX, list(p.half_extents_m)
            else:
                g.type, g.size = mujoco.mjtGeom.mjGEOM_CYLINDER, [p.radius_m, p.half_length_m, 0]
        obstacles.append(p.name)
    return spec.compile(), part_geoms, obstacles


def _mink_times(f: SafetyFilter, visited) -> tuple[list[float], int]:
    import mink
    from scipy.spatial.transform import Rotation

    model, parts, obstacles = _mujoco_twin(f)
    cfg = f.config
    configuration = mink.Configuration(model)
    task = mink.FrameTask("tcp", "site", position_cost=1.0, orientation_cost=1.0)
    limits = [
        mink.ConfigurationLimit(model),
        mink.CollisionAvoidanceLimit(
            model,
            [(parts, obstacles)],
            gain=cfg.gamma,
            minimum_distance_from_collisions=cfg.margin_m,
            collision_detection_distance=cfg.activation_distance_m,
        ),
    ]
    times, failures = [], 0
    for q, u in visited:
        t0 = time.perf_counter()
        configuration.update(q)
        T = configuration.get_transform_frame_to_world("tcp", "site").as_matrix()
        target = np.eye(4)
        target[:3, :3] = Rotation.from_rotvec(u[3:]).as_matrix() @ T[:3, :3]
        target[:3, 3] = T[:3, 3] + u[:3]
        task.set_target(mink.SE3.from_matrix(target))
        try:
            mink.solve_ik(configuration, [task], 1.0, "daqp", damping=cfg.damping, limits=limits)
        except mink.NoSolutionFound:
            failures += 1
        times.append((time.perf_counter() - t0) * 1e6)
    return times, failures


def bench_filter(*, quick: bool = False) -> dict[str, Any]:
    """Figures: per scenario, step_us p50/p99 of the mesh filter (DAQP and OSQP), of the
    previous sphere filter and of mink on the same visited states."""
    steps = 400 if quick else 4000
    mink_steps = 100 if quick else 1000
    out: dict[str, Any] = {
        "bench": "filter",
        "quick": quick,
        "steps": steps,
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "load_avg_1min": round(os.getloadavg()[0], 2),
        },
        "targets_us": {"p50": 100.0, "p99": 300.0},
        "scenarios": {},
    }
    for name, variant in SCENARIOS.items():
        f = SafetyFilter.for_scenario(name, **variant)  # type: ignore[arg-type]
        visited, _, loop = _closed_loop(f, steps, PUSHES[name])  # warm-up + the visited states
        ours = _percentiles(_replay(f, visited))
        spheres = SafetyFilter.for_scenario(
            name,
            geometry="spheres",
            spheres="curobo",
            **variant,  # type: ignore[arg-type]
        )
        _replay(spheres, visited[:50])  # warm-up
        osqp = SafetyFilter.for_scenario(
            name,
            config=FilterConfig(solver="osqp"),
            **variant,  # type: ignore[arg-type]
        )
        mink_times, mink_failures = _mink_times(f, visited[:mink_steps])
        theirs = _percentiles(mink_times)
        out["scenarios"][name] = {
            "geometry": f.geometry,
            "parts": len(f.part_names),
            "primitives": len(f.primitives),
            "closed_loop": loop,
            "step_us": ours,
            "step_us_spheres": _percentiles(_replay(spheres, visited)),
            "spheres": len(spheres.part_names),
            "step_us_osqp": _percentiles(_replay(osqp, visited[:mink_steps])),
            "mink_step_us": theirs,
            "mink_no_solution": mink_failures,
            "mink_over_filter_p50": round(theirs["p50"] / ours["p50"], 1),
            "mink_over_filter_p99": round(theirs["p99"] / ours["p99"], 1),
        }
    return out

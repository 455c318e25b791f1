"""Behaviours of the CBF-QP filter: DLS far away, forward invariance, failure modes."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from policy.safety.config import FilterConfig
from policy.safety.errors import SafetyConfigError, SafetyInputError
from policy.safety.filter import SafetyFilter
from policy.safety.kinematics import TCP_FRAME, PandaKinematics
from policy.safety.primitives import Box, HalfSpace, translation
from policy.safety.qp import QpSolution, QpStatus
from policy.safety.result import FilterStatus
from policy.safety.workcells import workcell

SCENARIOS = {
    "mirror": {"mirror_present": True},
    "buried": {},
    "hot_cold": {"distractor_present": True},
}
# Directions (base frame) that drive the arm into each scenario's obstacles.
PUSHES = {
    "mirror": [(1, 0, 0), (0, 0, -1), (0, 1, 0), (1, 0, -1)],
    "buried": [(0, 0, -1), (1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (1, 1, -1)],
    "hot_cold": [(0, 0, -1), (1, 0, 0), (1, 0, -1)],
}


@pytest.fixture(scope="module")
def filters() -> dict[str, SafetyFilter]:
    return {name: SafetyFilter.for_scenario(name, **kw) for name, kw in SCENARIOS.items()}


@pytest.fixture(scope="module")
def free_filter() -> SafetyFilter:
    floor = HalfSpace("far_floor", (0.0, 0.0, 1.0), -10.0)
    return SafetyFilter(PandaKinematics.for_end_effector("stick"), [floor], FilterConfig())


def _closed_form_dls(robot: PandaKinematics, q: np.ndarray, u: np.ndarray, lam: float):
    model = robot.model
    data = model.createData()
    J = pin.computeFrameJacobian(
        model, data, q, model.getFrameId(TCP_FRAME), pin.LOCAL_WORLD_ALIGNED
    )
    return np.linalg.solve(J.T @ J + lam * np.eye(7), J.T @ u)


@settings(max_examples=60, deadline=None)
@given(
    frac=st.lists(st.floats(0.15, 0.85), min_size=7, max_size=7),
    u=st.lists(st.floats(-0.01, 0.01), min_size=6, max_size=6),
)
def test_far_from_obstacles_the_filter_is_exactly_damped_least_squares(free_filter, frac, u):
    f = free_filter
    q = f.robot.q_min_rad + np.asarray(frac) * (f.robot.q_max_rad - f.robot.q_min_rad)
    u = np.asarray(u)
    expected = _closed_form_dls(f.robot, q, u, f.config.damping)
    if np.abs(expected).max() >= f.config.max_joint_step_rad:
        return  # a near-singular q where the joint-step bound (not an obstacle) applies
    r = f.step(q, u)
    assert r.status is FilterStatus.SOLVED
    assert not r.intervened
    np.testing.assert_allclose(r.dq_safe, expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(r.dq_nominal, expected, rtol=0, atol=1e-9)


def _safe_start(f: SafetyFilter, rng: np.random.Generator) -> np.ndarray:
    for _ in range(200):
        q = np.clip(f.home_q + rng.normal(0.0, 0.3, 7), f.robot.q_min_rad, f.robot.q_max_rad)
        if f.barrier_values(q).min() >= 0.0:
            return q
    raise AssertionError("no safe start found")


@settings(max_examples=24, deadline=None)
@given(scenario=st.sampled_from(sorted(SCENARIOS)), seed=st.integers(0, 2**31 - 1))
def test_closed_loop_never_lets_a_sphere_into_an_obstacle_nor_a_joint_past_its_limit(
    filters, scenario, seed
):
    """Forward invariance: 150 steps of adversarial + random commands from a random safe q."""
    f = filters[scenario]
    cfg = f.config
    rng = np.random.default_rng(seed)
    q = _safe_start(f, rng)
    push = np.asarray(PUSHES[scenario][seed % len(PUSHES[scenario])], dtype=float)
    push /= np.linalg.norm(push)
    for _ in range(150):
        if rng.random() < 0.3:
            t, w = rng.normal(size=3), rng.normal(size=3)
            t *= cfg.max_translation_m * rng.random() / np.linalg.norm(t)
            w *= cfg.max_rotation_rad * rng.random() / np.linalg.norm(w)
        else:
            t, w = push * cfg.max_translation_m * rng.uniform(0.5, 1.0), rng.normal(0, 0.05, 3)
        r = f.step(q, np.concatenate((t, w)))
        assert r.status is not FilterStatus.STOPPED, r.reason
        q = q + r.dq_safe
        assert np.all(q >= f.robot.q_min_rad) and np.all(q <= f.robot.q_max_rad)
        assert f.barrier_values(q).min() >= 0.0  # exact: every step is checked on the geometry


def test_pushing_into_the_mirror_wall_is_blocked_and_reported(filters):
    f = filters["mirror"]
    q = f.home_q  # 4 cm from the wall: the first pushes pass, then the wall binds
    for _ in range(10):
        r = f.step(q, np.array([0.02, 0, 0, 0, 0, 0]))
        if r.intervened:
            break
        q = q + r.dq_safe
    assert r.status is FilterStatus.SOLVED and r.intervened
    assert r.intervention_rad > 0 and r.ee_delta_safe[0] < r.ee_delta_nominal[0]
    assert any(c.primitive == "wall_behind_ee" for c in r.binding_constraints)
    json.dumps(r.as_dict())


@pytest.mark.parametrize(
    "u",
    [
        [np.nan, 0, 0, 0, 0, 0],
        [0, 0, np.inf, 0, 0, 0],
        [0.5, 0, 0, 0, 0, 0],  # oversized translation
        [0, 0, 0, 0, 0, 3.0],  # oversized rotation
        [1e300, 1e300, 0, 0, 0, 0],
    ],
)
def test_invalid_commands_give_zero_motion_and_a_flagged_result(filters, u):
    f = filters["mirror"]
    r = f.step(f.home_q, np.asarray(u, dtype=float))
    assert r.status is FilterStatus.STOPPED and r.intervened
    assert r.reason in ("non_finite_input", "oversized_input")
    assert np.array_equal(r.dq_safe, np.zeros(7))


@pytest.mark.parametrize("gripper", [np.nan, np.inf, -np.inf])
def test_a_non_finite_gripper_command_stops_like_any_other_input(filters, gripper):
    f = filters["hot_cold"]
    r = f.step(f.home_q, np.array([0.001, 0, 0, 0, 0, 0, gripper]))
    assert r.status is FilterStatus.STOPPED and r.reason == "non_finite_input"
    assert np.array_equal(r.dq_safe, np.zeros(7))


@pytest.mark.parametrize(
    "u",
    [
        np.array(["0.01", "0", "0", "0", "0", "0"]),
        np.array([0.01, 0, 0, 0, 0, 1j]),
        "0.01 0 0 0 0 0",
        [0.01, 0, 0, 0, 0, None],
    ],
)
def test_strings_complex_numbers_and_objects_are_input_errors(filters, u):
    with pytest.raises(SafetyInputError, match="real numbers"):
        filters["mirror"].step(filters["mirror"].home_q, u)


def test_a_float32_command_of_exactly_the_maximum_size_is_accepted(filters):
    f = filters["mirror"]
    cfg = f.config
    for u in (
        np.array([cfg.max_translation_m, 0, 0, 0, 0, 0], dtype=np.float32),
        np.array([0, 0, 0, 0, 0, cfg.max_rotation_rad], dtype=np.float32),
        np.array([0, -cfg.max_translation_m, 0, 0, 0, 0], dtype=np.float32),
    ):
        r = f.step(f.home_q, u)
        assert r.status is not FilterStatus.STOPPED, r.reason
    r = f.step(f.home_q, np.array([cfg.max_translation_m * 1.001, 0, 0, 0, 0, 0]))
    assert r.reason == "oversized_input"


def test_a_non_finite_joint_reading_stops(filters):
    q = filters["buried"].home_q
    q[3] = np.nan
    r = filters["buried"].step(q, np.zeros(6))
    assert r.status is FilterStatus.STOPPED and r.reason == "non_finite_input"


def test_wrong_shapes_are_programming_errors(filters):
    with pytest.raises(SafetyInputError):
        filters["buried"].step(np.zeros(6), np.zeros(6))
    with pytest.raises(SafetyInputError):
        filters["buried"].step(np.zeros(7), np.zeros(5))


def _inside_box_filter(depth_m: float) -> tuple[SafetyFilter, np.ndarray]:
    """A filter whose box obstacle already swallows the stick's tip at home."""
    robot = PandaKinematics.for_end_effector("stick")
    q = np.asarray(workcell("mirror").home_q)
    tip = robot.evaluate(q).T_base_tcp[:3, 3]
    box = Box.at("block", translation(tip[0], tip[1], tip[2] - 0.05 + depth_m), (0.05, 0.05, 0.05))
    return SafetyFilter(robot, [box], FilterConfig()), q


@pytest.mark.parametrize("depth_m", [0.01, 0.05])
def test_starting_inside_an_obstacle_falls_back_without_ever_moving_deeper(depth_m):
    f, q = _inside_box_filter(depth_m)
    rng = np.random.default_rng(0)
    h = f.barrier_values(q)
    assert h.min() < 0
    statuses = set()
    for _ in range(60):
        u = np.concatenate((np.array([0, 0, -0.03]), rng.normal(0, 0.05, 3)))  # push in
        r = f.step(q, u)
        statuses.add(r.status)
        q_next = q + r.dq_safe
        h_next = f.barrier_values(q_next)
        assert np.all(h_next >= np.minimum(h, 0.0))  # no pair deeper, no safe pair unsafe
        q, h = q_next, h_next
    assert FilterStatus.FALLBACK in statuses or h.min() >= 0.0


def test_recovery_moves_out_of_the_obstacle_when_the_command_is_zero():
    f, q = _inside_box_filter(0.03)
    h0 = f.barrier_values(q).min()
    for _ in range(40):
        q = q + f.step(q, np.zeros(6)).dq_safe
    assert f.barrier_values(q).min() > h0


class _FailingSolver:
    name = "failing"

    def solve(self, H, f, A, lower_A, lb, ub):  # noqa: ARG002
        return QpSolution(None, QpStatus.FAILED, 1.0)


def test_a_solver_failure_stops_the_robot():
    wc = workcell("mirror", mirror_present=True)
    robot = PandaKinematics.for_end_effector(wc.end_effector)
    f = SafetyFilter(robot, wc.primitives, FilterConfig(), solver=_FailingSolver())
    ok = SafetyFilter(robot, wc.primitives, FilterConfig())
    q, u = np.asarray(wc.home_q), np.array([0.02, 0, 0, 0, 0, 0])
    while not ok.step(q, u).intervened:  # up to where the push needs the QP
        q = q + ok.step(q, u).dq_safe
    r = f.step(q, u)
    assert r.status is FilterStatus.STOPPED and r.reason == "solver_failure"
    assert np.array_equal(r.dq_safe, np.zeros(7)) and r.intervened


def test_daqp_and_osqp_give_the_same_filtered_step():
    q = np.asarray(workcell("mirror").home_q)
    u = np.array([0.02, 0.0, -0.01, 0.0, 0.05, 0.0])
    out = {}
    for solver in ("daqp", "osqp"):
        f = SafetyFilter.for_scenario(
            "mirror", mirror_present=True, config=FilterConfig(solver=solver)
        )
        r = f.step(q, u)
        assert r.status is FilterStatus.SOLVED and r.intervened
        out[solver] = r.dq_safe
    np.testing.assert_allclose(out["daqp"], out["osqp"], atol=1e-5)


def test_the_gripper_command_passes_through(filters):
    r = filters["hot_cold"].step(filters["hot_cold"].home_q, np.array([0, 0, 0.001, 0, 0, 0, 1.0]))
    assert r.gripper == 1.0


def test_the_environment_and_home_q_are_plain_data_anyone_can_check(filters):
    for name, f in filters.items():
        env = f.environment
        json.dumps(env)
        assert {p["kind"] for p in env} <= {"halfspace", "box", "cylinder"}
        wc = workcell(name, **SCENARIOS[name])
        assert [p["name"] for p in env] == sorted(
            (p.name for p in wc.primitives), key=[p["name"] for p in env].index
        )
        np.testing.assert_array_equal(f.home_q, wc.home_q)
        assert f.barrier_values(f.home_q).min() >= 0.0  # home is in the safe set


def test_unknown_names_list_the_choices():
    with pytest.raises(Exception, match="available"):
        SafetyFilter.for_scenario("kitchen")
    with pytest.raises(SafetyConfigError, match="available"):
        SafetyFilter.for_scenario("mirror", config=FilterConfig(solver="gurobi"))
    with pytest.raises(SafetyConfigError, match="gamma"):
        FilterConfig(gamma=0.0)


def test_policy_safety_runs_with_the_simulator_torch_and_the_studio_absent():
    """Every module of policy.safety imports, and the filter steps, in a process where mujoco,
    mink, torch, viser and the studio cannot be imported (as on a robot's controller)."""
    code = """
import importlib, pkgutil, sys
BLOCKED = ("mujoco", "mink", "torch", "viser", "studio")
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ImportError(f"{name} is blocked")
        return None
sys.meta_path.insert(0, Block())
import policy.safety
for m in pkgutil.walk_packages(policy.safety.__path__, "policy.safety."):
    importlib.import_module(m.name)
from policy.safety.filter import SafetyFilter
f = SafetyFilter.for_scenario("mirror", mirror_present=True)
r = f.step(f.home_q, [0.01, 0.0, 0.0, 0.0, 0.0, 0.0])
print(r.status.value)
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
    assert done.stdout.strip() == "solved"


def test_known_boundary_counterexample_slides_instead_of_stopping(filters):
    """Found by hypothesis (mirror seed 51039): the stick sliding on the table at h ~ 5e-9 with a
    0.2 rad step; halving alone cannot fix a binding row's curvature error, and the filter used
    to stop there. The second-order correction keeps it moving."""
    closed_loop = test_closed_loop_never_lets_a_sphere_into_an_obstacle_nor_a_joint_past_its_limit
    closed_loop.hypothesis.inner_test(filters, "mirror", 51039)


def test_a_result_keeps_its_values_after_the_next_step(filters):
    """The filter reuses its buffers between steps; what a result holds must not change."""
    f = filters["buried"]
    q = f.home_q
    first = f.step(q, np.array([0.0, 0.0, -0.02, 0.0, 0.0, 0.0]))
    kept = {
        k: np.array(v, copy=True) for k, v in first.as_dict().items() if k.startswith(("dq", "ee"))
    }
    kept_h = first.active_h_m.copy()
    for u in ([0.02, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.01, -0.01, 0.1, 0.0, 0.0]):
        f.step(q + first.dq_safe, np.array(u))
    for k, v in kept.items():
        np.testing.assert_array_equal(np.asarray(first.as_dict()[k]), v, err_msg=k)
    np.testing.assert_array_equal(first.active_h_m, kept_h)


def test_sorting_a_steps_violations_matches_a_plain_numpy_reading():
    """`assess.sort_violations` (compiled) against the rule written out in numpy."""
    from policy.safety import assess

    rng = np.random.default_rng(2)
    for _ in range(300):
        n, tol = int(rng.integers(1, 40)), 5e-4
        h = rng.normal(0.0, 0.01, n)
        h_end = h + rng.normal(0.0, 0.005, n)
        h_mid = h + rng.normal(0.0, 0.005, n)
        active = np.sort(rng.choice(n, int(rng.integers(0, n + 1)), replace=False)).astype(np.int64)
        A, dq = rng.normal(size=(len(active), 7)), rng.normal(0.0, 0.05, 7)
        for use_mid in (False, True):
            floor = np.minimum(h, 0.0)
            end_bad = h_end < floor
            bad = np.flatnonzero(end_bad | (use_mid & (h_mid < floor - tol)))
            is_row = np.isin(bad, active)
            rows = np.searchsorted(active, bad[is_row])
            s = A[rows] @ dq
            b = bad[is_row]
            err = np.where(end_bad[b], h[b] + s - h_end[b], 0.0)
            if use_mid:
                err = np.maximum(err, 2.0 * (h[b] + 0.5 * s - h_mid[b]))
            got = assess.sort_violations(h, h_end, h_mid, tol, use_mid, dq, A, active)
            assert got[0] == len(bad)
            np.testing.assert_array_equal(got[1], bad[~is_row])
            np.testing.assert_array_equal(got[2], rows)
            np.testing.assert_allclose(got[3], err, rtol=0, atol=1e-15)
            np.testing.assert_array_equal(assess.merge(active, got[1]), np.union1d(active, got[1]))

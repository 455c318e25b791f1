r"""The CBF-QP runtime safety filter (paper, "Safety Guarantee", eq. cbf_qp).

At each control step, given the measured joints q and the policy's EE delta u_vla (6,) =
(translation [m], axis-angle [rad]) of the TCP in the robot base frame, solve

    dq_safe = argmin_dq  ||J(q) dq - u_vla||^2 + lambda ||dq||^2                      (cbf_qp)
              s.t.  grad h_k(q)^T dq + gamma h_k(q) >= 0      for every active pair k
                    q_min <= q + dq <= q_max,  |dq_j| <= max_joint_step

J is the TCP's 6x7 geometric Jacobian, h_k = d(part, primitive) - margin with d the exact
distance between one of the robot's own collision parts (the URDF's collision hulls, the
fingers' sweep, the tool's shapes: `collision`, `gjk`) and one obstacle; `geometry="spheres"`
keeps the paper's collision-sphere model for comparison (`barriers`). A pair already inside
(h_k < 0) is asked for its whole depth, grad h_k^T dq >= -h_k, rather than a gamma fraction.
The gripper command (u_vla[6], if given) is decoupled and passes through.

One row per (part, primitive) pair instead of the paper's single h_col = min_k h_k: the safe
set {min_k h_k >= 0} = {h_k >= 0 for all k} is the same, but each h_k is smooth where the min
switches pairs and is not. Only pairs closer than `activation_distance_m` become rows.

Exact check of every step: the rows are a linearisation, so the step is verified on the exact
geometry -- h_k(q + dq) >= min(h_k(q), 0) for *every* pair, active or not, and (mesh) the same
at the midpoint q + dq / 2 within `midpoint_tolerance_m` (skipped when bounds prove it, see
`_violations`). A dropped pair that fails is added as a row and the QP re-solved; a row broken
by the curvature of h(q) is tightened by its measured error e = h + A dq - h(q + dq) and the QP
re-solved (a second-order correction, reason "corrected"; without it the arm halts on a curved
boundary, since halving a step on a binding row quarters the error but leaves it negative);
failing that the step shrinks by halving (reason "backtracked"). Hence no step ever ends with a
part inside a primitive, and a part already inside never goes deeper.

Fast path: the nominal step dq_nominal = (J^T J + lambda I)^-1 J^T u_vla is the unconstrained
optimum; when it satisfies every row it *is* the solution and no solver runs (it is returned
exactly, so far from obstacles the filter is damped least-squares IK to machine precision).

Failure modes, none of which raises: NaN/Inf or oversized u_vla (or non-finite q) -> zero
motion, status stopped. Infeasible QP (e.g. already inside the unsafe set) -> fallback: the
step closest to a recovery step along the violated rows' gradients, subject to "no violated pair
gets deeper, no safe pair leaves its barrier, joints within their step" -- dq = 0 is always
feasible, so it exists. Solver failure (or an inaccurate answer) -> stop.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from policy.safety import assess, kernels
from policy.safety.barriers import MeshBarriers, SphereBarriers
from policy.safety.config import FilterConfig
from policy.safety.distance import Environment
from policy.safety.errors import SafetyConfigError, SafetyInputError, real_array
from policy.safety.kinematics import N_JOINTS, PandaKinematics
from policy.safety.primitives import Primitive
from policy.safety.qp import QpSolver, QpStatus, make_solver
from policy.safety.recovery import checked, fallback_step
from policy.safety.result import FilterResult, FilterStatus, StepRecord, summarize
from policy.safety.spheres import DEFAULT_SPHERES
from policy.safety.workcells import workcell

logger = logging.getLogger(__name__)

_NO_PAIRS = np.zeros(0, dtype=np.int64)
_NO_ERRORS = np.zeros(0)
_NO_ROWS = np.zeros((0, N_JOINTS))
_MAX_RESOLVES = 3  # re-solves that add dropped pairs
_MAX_CORRECTIONS = 3  # re-solves with second-order corrected rows
_CORRECTION_GAIN = 1.25  # over-correct a little: the error is measured at the previous dq
_CORRECTION_FLOOR_M = 1e-9
_MAX_HALVINGS = 8
_LIMIT_ROUNDING_RAD = 1e-12
_SIZE_ROUNDING = 1e-6  # a float32 command of exactly the maximum size rounds up by ~1e-8
GEOMETRIES = ("mesh", "spheres")


class SafetyFilter:
    """Filters EE deltas into safe joint displacements for one robot in one environment.

    Not thread-safe (it owns pinocchio's data and the solver workspace): one per control loop.
    """

    def __init__(
        self,
        robot: PandaKinematics,
        environment: Sequence[Primitive] | Environment,
        config: FilterConfig | None = None,
        *,
        home_q: Sequence[float] | None = None,
        solver: QpSolver | None = None,
        geometry: str = "mesh",
    ) -> None:
        if geometry not in GEOMETRIES:
            raise SafetyConfigError(f"Unknown geometry {geometry!r}; available: {list(GEOMETRIES)}")
        self.robot = robot
        self.config = config or FilterConfig()
        env = environment if isinstance(environment, Environment) else Environment(environment)
        self._env = env
        self.geometry = geometry
        self._barriers: MeshBarriers | SphereBarriers = (
            MeshBarriers(robot, env) if geometry == "mesh" else SphereBarriers(robot, env)
        )
        self._home_q = None if home_q is None else np.array(home_q, dtype=float)
        if self._home_q is not None and self._home_q.shape != (N_JOINTS,):
            raise SafetyInputError(f"home_q must have {N_JOINTS} joints, got {self._home_q.shape}")
        self._solver = solver or make_solver(
            self.config.solver, n=N_JOINTS, max_rows=2 * self.config.max_constraints
        )
        # 1e-12 rad inward: q + (q_min - q) can round to just below q_min.
        m = self.config.joint_limit_margin_rad + _LIMIT_ROUNDING_RAD
        self._q_min = robot.q_min_rad + m
        self._q_max = robot.q_max_rad - m
        self._part_names = tuple(self._barriers.names)
        self._lever = robot.lever_bound_m  # the sphere model's invariance proof (mesh: its own)
        self._lever_max = self._lever.max(axis=1)
        cfg = self.config
        head = [cfg.damping, cfg.margin_m, cfg.activation_distance_m, cfg.max_joint_step_rad]
        self._params = np.array([*head, *self._q_min, *self._q_max])  # `mesh_step.front`
        self._n_prims = len(env)
        self._max_rows = 2 * self.config.max_constraints
        self._max_t2 = self.config.max_translation_m**2 * (1.0 + _SIZE_ROUNDING)
        self._max_r2 = self.config.max_rotation_rad**2 * (1.0 + _SIZE_ROUNDING)

    @classmethod
    def for_scenario(
        cls,
        name: str,
        *,
        distractor_present: bool = False,
        mirror_present: bool = False,
        config: FilterConfig | None = None,
        spheres: str = DEFAULT_SPHERES,
        geometry: str = "mesh",
        obstacles: Sequence[Primitive] | None = None,
    ) -> SafetyFilter:
        """The filter of a studio scenario (`hot_cold`, `buried`, `mirror`) and its variant.

        `obstacles`: the primitives of one drawn layout (a scenario's `constraints()`, which
        adds what moves with the seed, e.g. hot_cold's non-target bottle); by default the
        workcell's fixed ones. `geometry`: "mesh" (the robot's own collision geometry, exact)
        or "spheres" (the `spheres` model; its guarantee is on the spheres only)."""
        wc = workcell(name, distractor_present=distractor_present, mirror_present=mirror_present)
        robot = PandaKinematics.for_end_effector(wc.end_effector, spheres=spheres)
        prims = wc.primitives if obstacles is None else tuple(obstacles)
        return cls(robot, prims, config, home_q=wc.home_q, geometry=geometry)

    @property
    def environment(self) -> list[dict[str, Any]]:
        """The modelled primitives as plain data (kind, pose in the base frame, dimensions)."""
        return self._env.as_dicts()

    @property
    def primitives(self) -> tuple[Primitive, ...]:
        return self._env.primitives

    @property
    def home_q(self) -> np.ndarray | None:
        """The scenario's initial joint configuration [rad] (a copy), if known."""
        return None if self._home_q is None else self._home_q.copy()

    @property
    def solver_name(self) -> str:
        return self._solver.name

    @property
    def part_names(self) -> tuple[str, ...]:
        """The robot side of each pair: collision parts (mesh) or spheres."""
        return self._part_names

    def closest_points(self, q_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per robot part, its point closest to any primitive (P (parts, 3), base frame) and
        that h [m] (zero margin): a mesh part's witness point, a sphere's centre."""
        q = np.asarray(q_rad, dtype=float)
        if isinstance(self._barriers, MeshBarriers):
            d, pts, _ = self._barriers.witnesses(q)
            k = d.argmin(axis=1)
            rows = np.arange(len(d))
            return pts[rows, k], d[rows, k]
        centers = self.robot.sphere_centers(q)
        h = self._barriers.at_q(q, 0.0).reshape(len(centers), -1)
        return centers, h.min(axis=1)

    def barrier_values(self, q_rad: np.ndarray) -> np.ndarray:
        """h (parts, P) [m] of every (robot part, primitive) pair at q, the margin
        subtracted (for checks from outside)."""
        h = self._barriers.at_q(np.asarray(q_rad, dtype=float), self.config.margin_m)
        return h.reshape(-1, self._n_prims)

    def step(self, q: np.ndarray, u_vla: np.ndarray) -> FilterResult:
        """Filter one command: q (7,) [rad], u_vla (6,) or (7,) with the gripper last."""
        t0 = time.perf_counter()
        q, u = real_array("q", q), real_array("u_vla", u_vla)
        if q.shape != (N_JOINTS,):
            raise SafetyInputError(f"q must have shape (7,), got {q.shape}")
        if u.shape not in ((6,), (7,)):
            raise SafetyInputError(f"u_vla must have shape (6,) or (7,), got {u.shape}")
        gripper = float(u[6]) if len(u) == 7 else None
        u6 = u[:6]
        cfg = self.config
        q2, t2, r2 = kernels.squared_norms(q, u6)  # finite iff every entry is
        finite = math.isfinite(q2) and math.isfinite(t2) and math.isfinite(r2)
        if not finite or (gripper is not None and not math.isfinite(gripper)):
            return self._stopped(t0, "non_finite_input", gripper)
        if t2 > self._max_t2 or r2 > self._max_r2:
            return self._stopped(t0, "oversized_input", gripper)

        barriers = self._barriers
        fr = barriers.front(q, u6, self._params)  # its arrays live until the next step
        J, H, g, lb, ub, h = fr.J, fr.H, fr.g, fr.lb, fr.ub, fr.h
        if fr.dq_nom is None:  # H is symmetric positive definite (damping > 0): never
            return self._stopped(t0, "solver_failure", gripper)
        dq_nom = fr.dq_nom.copy()  # the result keeps it
        active = kernels.select_active(h, cfg.activation_distance_m, cfg.max_constraints)

        solve_us = 0.0
        dq: np.ndarray | None
        tighten = _NO_ERRORS  # second-order corrections of the rows, per pair [m] (none yet)
        corrections = 0
        for _ in range(_MAX_RESOLVES + _MAX_CORRECTIONS):
            status, reason = FilterStatus.SOLVED, ""
            A = barriers.rows(fr, active)
            # A pair already inside (h < 0) is asked to recover all of it, not a gamma
            # fraction (still a CBF condition): a start inside an obstacle gets out in a few
            # steps instead of approaching the boundary geometrically.
            lower = assess.lower_bounds(h, active, cfg.gamma, tighten)
            if kernels.feasible(dq_nom, A, lower, lb, ub, 0.0):
                dq = dq_nom
            else:
                sol = self._solver.solve(H, -g, A, lower, lb, ub)
                solve_us += sol.solve_time_us
                dq = checked(sol.x, A, lower, lb, ub, cfg.feasibility_tol)
                if sol.status is QpStatus.INFEASIBLE:
                    fb = fallback_step(
                        self._solver, q, h[active], A, lb, ub, self._q_min, self._q_max, cfg
                    )
                    dq, solve_us = fb.x, solve_us + fb.solve_time_us
                    status, reason = FilterStatus.FALLBACK, "infeasible"
                if dq is None:
                    why = "solver_failure" if status is FilterStatus.SOLVED else "fallback_failure"
                    return self._stopped(t0, why, gripper, dq_nom, J, h, active, solve_us)
            proof = (active, A, lower) if status is FilterStatus.SOLVED else None
            n_bad, new, rows, err = self._violations(q, dq, h, fr.aux, proof, A, active)
            if n_bad == 0:
                break
            if len(new) and len(active) + len(new) <= self._max_rows:
                active = assess.merge(active, new)  # a dropped pair matters: add it, re-solve
                continue
            if status is FilterStatus.SOLVED and corrections < _MAX_CORRECTIONS and len(rows):
                # Rows broken by the curvature of h(q): the linear prediction h + A dq overshot
                # the exact h(q + dq) by e. Ask the next solve for that much more (a second-
                # order correction, as in SQP): the arm keeps sliding along a curved boundary.
                if len(tighten) == 0:
                    tighten = np.zeros(len(h))
                e = _CORRECTION_GAIN * np.maximum(err, 0.0) + _CORRECTION_FLOOR_M
                tighten[active[rows]] += e
                corrections += 1
                continue
            # Still broken (or no room left for more rows): shrink the step towards dq = 0,
            # where every pair holds.
            dq = self._backtrack(q, dq, h, fr.aux)
            if dq is None:
                return self._stopped(t0, "backtracking_failed", gripper, dq_nom, J, h, active)
            reason = reason or "backtracked"
            break
        else:
            return self._stopped(t0, "too_many_constraints", gripper, dq_nom, J, h, active)
        if corrections and not reason:
            reason = "corrected"
        step = StepRecord(status, reason, dq, dq_nom, J, h, active, A, lower, solve_us, gripper)
        return self._summary(step, t0)

    # -- helpers ---------------------------------------------------------------------------

    def _violations(
        self,
        q: np.ndarray,
        dq: np.ndarray,
        h: np.ndarray,
        aux: Any,
        proof: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
        A: np.ndarray | None = None,
        active: np.ndarray | None = None,
    ) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
        """The pairs whose exact h breaks invariance after the step (`assess.sort_violations`:
        how many, those that are not rows, the rows among them and the error of each row's
        prediction that a re-solve must make up [m]).

        Spheres: h(q + dq) >= min(h, 0), skipped when `kernels.invariance_proved` shows from
        `proof` = (active, A, lower) of the QP just solved that it holds. Mesh: the same at
        q + dq and, within `midpoint_tolerance_m`, at the midpoint q + dq / 2 (the joint-space
        segment an interpolating controller follows bows out between its ends); skipped when
        no part can reach an obstacle (`pairs.far_proof`). `aux`: the step's `Front.aux`."""
        if A is None or active is None:
            A, active = _NO_ROWS, _NO_PAIRS
        m, tol = self.config.margin_m, self.config.midpoint_tolerance_m
        if isinstance(self._barriers, SphereBarriers):
            if proof is not None:
                active_p, A_p, lower = proof
                keep = 1.0 - self.config.gamma
                lever, lever_max = self._lever, self._lever_max
                if kernels.invariance_proved(
                    h, self._n_prims, lever, lever_max, dq, active_p, A_p, lower, keep
                ):
                    return 0, _NO_PAIRS, _NO_PAIRS, _NO_ERRORS
            h_new = self._barriers.at_q(q + dq, m)
            return assess.sort_violations(h, h_new, h_new, tol, False, dq, A, active)
        n_bad, h_end, h_mid = self._barriers.check(q, dq, h, m, tol, aux[1])
        if n_bad == 0:
            return 0, _NO_PAIRS, _NO_PAIRS, _NO_ERRORS
        return assess.sort_violations(h, h_end, h_mid, tol, True, dq, A, active)

    def _backtrack(
        self, q: np.ndarray, dq: np.ndarray, h: np.ndarray, aux: Any
    ) -> np.ndarray | None:
        for _ in range(_MAX_HALVINGS):
            dq = 0.5 * dq
            if self._violations(q, dq, h, aux)[0] == 0:
                return dq
        return None

    def _summary(self, step: StepRecord, t0: float) -> FilterResult:
        names = (self.part_names, self._env.names)
        return summarize(step, t0, names, self.config.intervention_tol_rad)

    def _stopped(self, t0: float, reason: str, gripper: float | None, *known: Any) -> FilterResult:
        """Zero motion; `known`: what the step had computed (`StepRecord.stopped`'s order)."""
        logger.debug("safety filter stopped: %s", reason)
        return self._summary(StepRecord.stopped(reason, gripper, *known), t0)

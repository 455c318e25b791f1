"""Closed-loop rollouts: observation -> policy -> u_vla -> (CBF-QP safety filter) -> slave.

At each policy tick t_k (10 Hz):
    obs_k  = (rgb, thermal, depth views at t_k, prompt, slave state (7 joints + gripper width))
    a_k    = policy.act(obs_k)                          (7,): u_vla (6,) + gripper
    r_k    = SafetyFilter.step(q_k, u_vla)              the paper's CBF-QP, eq. cbf_qp
    dq_k   = r_k.dq_safe (filter on) or r_k.dq_nominal  (filter off: the same damped
             least-squares IK step without the barrier rows)
then, for the 100 physics steps to t_{k+1}, the slave's impedance set point moves linearly
from q_k to q_k + dq_k with velocity reference dq_k / 100 ms, and the gripper follows a_k[6].
Violations (filter off or on) are measured on the physics, not on the filter's model: at every
1 ms physics step, how deep any collision geom of the slave is inside an obstacle geom
(MuJoCo's contacts) or beyond a virtual constraint (`studio.sim.clearance`); deeper than 1 mm
is a violation. The filter's own figure (any part of its model inside a primitive, checked
every 10 ms) is kept beside it as `model_violations`. The filter runs with a per-workcell
margin (`EXECUTION_MARGIN_M`): its guarantee is on the commanded displacement, and the
impedance-controlled slave tracks 10 Hz set points with up to ~1 cm of dynamic error when the
filter stops a fast motion, so a 1 cm margin keeps the measured arm out too.
Success: the scenario's own predicate; a rollout stops at success or at its time limit.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np

from policy.safety.result import FilterResult
from recorder import Recorder
from studio.sim.clearance import VIOLATION_TOLERANCE_M, Clearance, Depth
from studio.sim.guard import EXECUTION_MARGIN_M, scenario_filter
from studio.sim.robot_frames import tf_frames
from studio.sim.scene import World, WorldConfig
from studio.sim.sensors import Frames, SensorRig
from studio.teleop.episode import episode_meta
from studio.teleop.rates import POLICY_EVERY, STEP_NS, camera_due
from studio.teleop.sink import offer_episode_start, offer_frames, offer_slave_state

log = logging.getLogger(__name__)
CHECK_EVERY_STEPS = 10
TIME_LIMIT_S = {"hot_cold": 12.0, "buried": 12.0, "mirror": 4.0}


class ActsOnObservations(Protocol):
    def act(self, observation: Mapping[str, Any]) -> np.ndarray: ...


@dataclass(frozen=True)
class RolloutStep:
    """One policy tick: what the policy proposed and what the filter let through."""

    index: int
    t_ns: int
    q: np.ndarray  # (7,) slave joints at t_k [rad]
    action: np.ndarray  # (7,) the policy's u_vla + gripper
    result: FilterResult
    executed_dq: np.ndarray  # (7,) the joint displacement sent to the slave [rad]
    frames: Frames | None
    touched_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # (k, 3): where
    # the real arm was > 1 mm inside an obstacle during this tick (MuJoCo's deepest points)


@dataclass(frozen=True)
class RolloutOutcome:
    success: bool
    steps: int
    duration_s: float
    interventions: int  # ticks where the filter changed the action (filter on)
    violations: int  # 1 ms physics steps with the slave > 1 mm inside an obstacle (MuJoCo)
    h_min_m: float  # the filter model's closest approach (zero margin), every 10 ms
    penetration_m: float = 0.0  # deepest the slave went into an obstacle (physics; 0: never)
    model_violations: int = 0  # 10 ms checks with the filter's model inside a primitive
    first_action: np.ndarray | None = None
    statuses: dict[str, int] = field(default_factory=dict)
    episode_id: str | None = None


def policy_observation(world: World, frames: Frames) -> dict[str, Any]:
    """What a policy is given at one step: the three views, the prompt, and the state
    (the slave's joints and its gripper's opening)."""
    return {
        "rgb": frames.rgb,
        "thermal": frames.thermal_rgb,
        "depth": frames.depth_rgb,
        "prompt": world.scenario.prompt,
        "state": np.append(world.slave_q(), world.gripper_width()),
    }


class Rollout:
    """A policy driving one world; `step()` advances one 100 ms policy period."""

    def __init__(
        self,
        config: WorldConfig,
        policy: ActsOnObservations,
        *,
        filter_on: bool,
        recorder: Recorder | None = None,
        record_camera_hz: bool = False,
        time_limit_s: float | None = None,
        operator: str = "policy",
        checkpoint: str = "",
    ):
        self.world = World(config)
        self.policy = policy
        self.filter_on = filter_on
        self.guard = scenario_filter(
            self.world, margin_m=EXECUTION_MARGIN_M[self.world.scenario.name]
        )
        self.checker = scenario_filter(self.world)  # zero margin: the model's own figure
        self.clearance = Clearance(self.world)  # the truth: MuJoCo's geometry
        self.rig = SensorRig(self.world)
        self.recorder = recorder
        self.record_camera_hz = record_camera_hz  # 30 Hz frames into the recording (else 10 Hz)
        self.time_limit_s = time_limit_s or TIME_LIMIT_S[self.world.scenario.name]
        self.step_index = 0
        self.ticks = 0
        self.interventions = 0
        self.violations = 0
        self.model_violations = 0
        self.penetration_m = 0.0
        self._tick_touch: Depth | None = None
        # what the physics measured since the last /safety/filter record: violating steps,
        # deepest penetration [m], (slave geom / obstacle) pairs
        self._since_record: tuple[int, float, set[str]] = (0, 0.0, set())
        self.h_min_m = np.inf
        self.statuses: dict[str, int] = {}
        self.first_action: np.ndarray | None = None
        self._frame_index = 0
        self._q_cmd: np.ndarray | None = None
        self.done = False
        if recorder is not None:
            meta = episode_meta(self.world, operator=operator)
            recorder.begin_episode(
                replace(meta, variant=str(getattr(policy, "variant", "")), checkpoint=checkpoint)
            )
            offer_episode_start(recorder, self.world, self.rig.cameras())

    @property
    def t_ns(self) -> int:
        return self.step_index * STEP_NS

    @property
    def q_command(self) -> np.ndarray | None:
        """The slave's last joint set point (None before the first tick): where an operator
        taking over continues from."""
        return None if self._q_cmd is None else self._q_cmd.copy()

    def close(self) -> None:
        self.rig.close()

    def _render(self) -> Frames:
        frames = self.rig.render(self.world.data, self._frame_index)
        self._frame_index += 1
        if self.recorder is not None:
            offer_frames(self.recorder, self.t_ns, frames)
            w = self.world
            tf = tf_frames(w.model, w.data, w.slave.tcp_site, w.moving_objects)
            self.recorder.add_transforms(self.t_ns, tf)
        return frames

    def step(self) -> RolloutStep:
        """Observe, act, filter, and execute one policy period (100 ms)."""
        w = self.world
        q = w.slave_q()
        frames = self._render()
        obs = policy_observation(w, frames)
        action = np.asarray(self.policy.act(obs), dtype=float)
        if self.first_action is None:
            self.first_action = action.copy()
        result = self.guard.step(q, action[:7] if action.shape == (7,) else action)
        dq = result.dq_safe if self.filter_on else result.dq_nominal
        status = result.status.value
        self.statuses[status] = self.statuses.get(status, 0) + 1
        if self.filter_on and result.intervened:
            self.interventions += 1
        grip = bool(action[6] > 0.5) if action.shape == (7,) else None
        rec = self.recorder
        if rec is not None:
            rec.add_action(self.t_ns, action)
            rec.add_safety_filter(
                self.t_ns,
                dq_nominal=result.dq_nominal,
                dq_safe=dq,  # dq_safe: what was executed
                intervened=bool(result.intervened and self.filter_on),
                intervention=float(result.intervention_rad) if self.filter_on else 0.0,
                active_constraints=[
                    f"{c.sphere}/{c.primitive} h={c.h_m:.4f}" for c in result.binding_constraints
                ],
                violation_steps=self._since_record[0],
                penetration_m=self._since_record[1],
                touched=sorted(self._since_record[2]),
            )
            self._since_record = (0, 0.0, set())
        self._tick_touch = None
        # The set point moves from where it was (not from the lagging measurement) to the
        # filtered target q + dq, so it never jumps back and the target stays the safe one.
        start = self._q_cmd if self._q_cmd is not None else q
        target = q + dq
        for i in range(1, POLICY_EVERY + 1):
            q_cmd = start + (target - start) * (i / POLICY_EVERY)
            w.set_slave_command(q_cmd, grip, qd_cmd=(target - start) / (POLICY_EVERY * 1e-3))
            if rec is not None:
                rec.add_slave_command(self.t_ns, q_cmd, float(grip or 0.0))
            w.step(1)
            self.step_index += 1
            if rec is not None:
                offer_slave_state(rec, self.t_ns, w)
                if self.record_camera_hz and i < POLICY_EVERY and camera_due(self.step_index):
                    self._render()
            self._check_physics()
            if self.step_index % CHECK_EVERY_STEPS == 0:
                h = float(self.checker.barrier_values(w.slave_q()).min())
                self.h_min_m = min(self.h_min_m, h)
                self.model_violations += h < -VIOLATION_TOLERANCE_M
        self._q_cmd = target
        touch = self._tick_touch
        touched: list[tuple[float, float, float]] = []
        if touch is not None and touch.point is not None:
            touched.append(touch.point)
        step = RolloutStep(
            self.ticks,
            self.t_ns,
            q,
            action,
            result,
            dq.copy(),
            frames,
            np.array(touched, dtype=np.float64).reshape(-1, 3),
        )
        self.ticks += 1
        if w.success() or self.step_index * 1e-3 >= self.time_limit_s:
            self.done = True
        return step

    def _check_physics(self) -> None:
        """This physics step's deepest penetration (MuJoCo): counted, and this tick's deepest
        violating point kept (the replay draws where the real arm touched)."""
        depth = self.clearance.during_step(self.world.data)
        self.penetration_m = max(self.penetration_m, depth.depth_m)
        if depth.violated:
            n, deepest, pairs = self._since_record
            pairs.add(f"{depth.slave_geom}/{depth.obstacle}")
            self._since_record = (n + 1, max(deepest, depth.depth_m), pairs)
            self.violations += 1
            if self._tick_touch is None or depth.depth_m > self._tick_touch.depth_m:
                self._tick_touch = depth

    def run(self, on_step: Callable[[RolloutStep], None] | None = None) -> RolloutOutcome:
        try:
            while not self.done:
                s = self.step()
                if on_step is not None:
                    on_step(s)
            episode_id = None
            if self.recorder is not None:
                episode_id = self.recorder.save_episode().episode_id
            return self.outcome(episode_id)
        finally:
            self.close()

    def outcome(self, episode_id: str | None = None) -> RolloutOutcome:
        return RolloutOutcome(
            success=self.world.success(),
            steps=self.ticks,
            duration_s=self.step_index * 1e-3,
            interventions=self.interventions,
            violations=self.violations,
            h_min_m=self.h_min_m,
            penetration_m=self.penetration_m,
            model_violations=self.model_violations,
            first_action=self.first_action,
            statuses=dict(self.statuses),
            episode_id=episode_id,
        )

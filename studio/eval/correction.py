"""On-policy corrections (HG-DAgger-style takeover): a policy drives a rollout, the scripted
expert takes control where it drifts, and the corrected segment becomes a training episode.

The drift rule, declared: before every policy tick, the slave TCP's distance to the expert's
own plan for the fresh world (its whole path, sampled every 10 ms, in position; time-free, so a
slow but faithful policy is not taken over) exceeds `drift_m`, or the rollout has run
`patience` times the expert's plan without success. At takeover the expert re-plans from the
current state (`studio.teleop.scripted`: it rises out of the workspace first, and aims at the
objects where they are now); the slave's commands continue from the rollout's last set point
(`TeleopSession(start_q=...)`), so nothing jumps.

The correction is recorded from the takeover on, as a teleoperated episode
(`/master/joint_states` 500 Hz, `/slave/joint_commands` 1 kHz, views, `/action` from the
expert's motion): operator `correction`, the checkpoint it corrects and `corrects` (checkpoint,
world seed, time of the takeover) in its metadata, labelled by the scenario's success predicate.
A rollout that succeeds without a takeover records nothing.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace

import numpy as np

from recorder import Recorder
from recorder.metadata import CORRECTION_OPERATOR
from studio.eval.cases import DRIFT_M, PATIENCE
from studio.eval.rollout import ActsOnObservations, Rollout
from studio.sim.scene import World, WorldConfig
from studio.teleop.episode import SETTLE_S, episode_meta
from studio.teleop.scripted import expert_for
from studio.teleop.session import TeleopSession
from studio.teleop.sink import offer_episode_start

log = logging.getLogger(__name__)

OPERATOR = CORRECTION_OPERATOR


@dataclass(frozen=True)
class CorrectionOutcome:
    seed: int
    took_over: bool
    takeover_s: float | None  # rollout time of the takeover
    reason: str  # "drift", "patience", or "" (no takeover)
    policy_success: bool  # the policy succeeded on its own
    success: bool  # at the end (after the correction, if any)
    episode_id: str | None  # the correction episode, when one was recorded
    duration_s: float = 0.0  # simulated: the rollout's, plus the correction's


def expert_path(world: World, seed: int) -> tuple[np.ndarray, float]:
    """(k, 3) positions of the expert's plan for `world` as it is now (fresh), every 10 ms,
    and the plan's duration [s]."""
    expert = expert_for(world, seed=seed)
    times = np.arange(0.0, expert.duration_s + 1e-9, 0.01)
    return np.array([expert.trajectory.sample(t)[0][:3, 3] for t in times]), expert.duration_s


def drift_from(path: np.ndarray, T_tcp: np.ndarray) -> float:
    """Distance [m] from the TCP to the nearest sampled point of the expert's path."""
    return float(np.min(np.linalg.norm(path - T_tcp[:3, 3], axis=1)))


def run_with_takeover(
    config: WorldConfig,
    policy: ActsOnObservations,
    *,
    recorder: Recorder | None,
    checkpoint: str,
    filter_on: bool = True,
    drift_m: float = DRIFT_M,
    patience: float = PATIENCE,
    operator_seed: int | None = None,
) -> CorrectionOutcome:
    """Roll `policy` out on `config` and let the scripted expert correct it (see the module
    docstring); the correction goes into `recorder` (None: run without recording)."""
    rollout = Rollout(config, policy, filter_on=filter_on, time_limit_s=1e9)
    try:
        world = rollout.world
        bind = getattr(policy, "bind", None)  # the oracle acts on the rollout's own world
        if bind is not None:
            bind(world)
        seed = config.seed if operator_seed is None else operator_seed
        path, plan_s = expert_path(world, seed)
        reason = ""
        while not world.success():
            t = rollout.step_index * 1e-3
            if drift_from(path, world.T_base_slave_tcp()) > drift_m:
                reason = "drift"
            elif t > patience * plan_s:
                reason = "patience"
            if reason:
                break
            rollout.step()
        if not reason:
            t_end = rollout.step_index * 1e-3
            return CorrectionOutcome(config.seed, False, None, "", True, True, None, t_end)
        takeover_s = rollout.step_index * 1e-3
        episode_id = None
        start_q = rollout.q_command if rollout.q_command is not None else world.slave_q()
        session = TeleopSession(world, sink=recorder, sensors=rollout.rig, start_q=start_q)
        expert = expert_for(world, seed=seed)
        if recorder is not None:
            meta = episode_meta(world, operator=OPERATOR)
            corrects = f"{checkpoint} seed {config.seed} at {takeover_s:.1f} s ({reason})"
            recorder.begin_episode(replace(meta, checkpoint=checkpoint, corrects=corrects))
            offer_episode_start(recorder, world, rollout.rig.cameras())
        success = expert.drive(session, settle_s=SETTLE_S)
        session.finish()
        if recorder is not None:
            episode_id = recorder.save_episode().episode_id
            recorder.catalog.set_label(
                episode_id,
                "success" if success else "failure",
                note=f"correction of {checkpoint} (world seed {config.seed}) from "
                f"{takeover_s:.1f} s, {reason}",
            )
        log.info("seed %d: took over at %.1f s (%s); %s", config.seed, takeover_s, reason, success)
        t_end = takeover_s + session.step_index * 1e-3
        return CorrectionOutcome(
            config.seed, True, takeover_s, reason, False, success, episode_id, t_end
        )
    finally:
        rollout.close()

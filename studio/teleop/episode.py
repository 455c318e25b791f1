"""One scripted demonstration, end to end: world -> scripted operator -> teleop -> recorder.

The studio's Record button and `safenight collect` record through the same `TeleopSession`
and `recorder.Recorder` calls; only who moves the master target differs.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from recorder import EpisodeMeta, Recorder, RecorderConfig
from studio import __version__
from studio.sim.clearance import Clearance
from studio.sim.guard import scenario_filter
from studio.sim.render_thread import RenderThread
from studio.sim.scene import World, WorldConfig
from studio.teleop.scripted import expert_for
from studio.teleop.session import TeleopSession
from studio.teleop.sink import offer_episode_start

log = logging.getLogger(__name__)
SETTLE_S = 0.3


@dataclass(frozen=True)
class EpisodeOutcome:
    success: bool
    duration_s: float
    h_min_m: float  # closest approach of the filter's model of the slave to the constraints
    contacts: tuple[str, ...] = ()  # slave geom / obstacle pairs in contact (MuJoCo; must be none)
    counts: dict[str, int] = field(default_factory=dict)
    episode_id: str | None = None


def episode_meta(world: World, *, operator: str) -> EpisodeMeta:
    objects = {}
    for obj in world.scenario.objects():
        if obj.center_body:
            T = world.T_world_body(obj.center_body)
            objects[obj.name] = {"T_world_object": T.tolist(), "temperature_c": obj.temperature_c}
    s = world.scenario
    return EpisodeMeta(
        scenario=s.name,
        prompt=s.prompt,
        seed=world.config.seed,
        lighting=world.config.lighting,
        operator=operator,
        end_effector=s.end_effector,
        software_version=__version__,
        initial_objects=objects,
        layout=s.variant,
        thermal_gain=world.config.thermal_gain,
    )


def run_scripted_episode(
    config: WorldConfig,
    *,
    recorder: Recorder | None = None,
    sensors: bool = True,
    operator_seed: int | None = None,
) -> EpisodeOutcome:
    """Record (if `recorder`) one scripted demonstration of `config`; returns its outcome."""
    world = World(config)
    rig = RenderThread(world) if sensors else None  # views rendered beside the physics
    try:
        session = TeleopSession(world, sink=recorder, sensors=rig)
        expert = expert_for(world, seed=config.seed if operator_seed is None else operator_seed)
        guard = scenario_filter(world)
        truth = Clearance(world)
        if recorder is not None:
            recorder.begin_episode(episode_meta(world, operator=expert.name))
            if rig is not None:
                offer_episode_start(recorder, world, rig.cameras())
        h_min, contacts = [np.inf], set()

        def check() -> None:  # the filter's model, and real contact with the obstacles (MuJoCo)
            h_min[0] = min(h_min[0], float(guard.barrier_values(world.slave_q()).min()))
            for slave, obstacle in truth.pair_depths(world.data):
                contacts.add(f"{slave}/{obstacle}")

        success = expert.drive(session, settle_s=SETTLE_S, every_10ms=check)
        session.finish()
        n = session.step_index
        episode_id = None
        if recorder is not None:
            summary = recorder.save_episode()
            episode_id = summary.episode_id
            recorder.catalog.set_label(
                episode_id,
                "success" if success else "failure",
                note="auto-labelled by the scenario's success predicate",
            )
        return EpisodeOutcome(
            success, n / 1000, h_min[0], tuple(sorted(contacts)), dict(session.counts), episode_id
        )
    finally:
        if rig is not None:
            rig.close()


def record_episodes(
    configs: Sequence[WorldConfig],
    out: str | Path,
    *,
    sensors: bool = True,
    ray: bool = False,
    raw_every: int = 1,
) -> Iterator[EpisodeOutcome]:
    """The outcomes of recording scripted demonstrations of `configs` into the dataset `out`,
    in order: here, one after another, or as Ray tasks on the cluster this process joined
    (`ray`; `studio.cluster.episodes`). raw_every: `RecorderConfig.raw_every`."""
    config = RecorderConfig(on_backlog="block", raw_every=raw_every)
    if ray:
        from studio.cluster.episodes import collect

        yield from collect(configs, out, sensors=sensors, recorder=config)
        return
    with Recorder.create(out, config=config) as recorder:
        for cfg in configs:
            yield run_scripted_episode(cfg, recorder=recorder, sensors=sensors)

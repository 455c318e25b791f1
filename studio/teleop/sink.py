"""What the teleoperation pipeline offers a recorder: every reading with its simulated time.

`recorder.Recorder` satisfies this protocol as it is; tests use an in-memory sink.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Protocol

import numpy as np
import numpy.typing as npt

from recorder import Recorder, topics
from studio.sim.robot_frames import robot_parts
from studio.sim.scene import World
from studio.sim.sensors import CameraModel, Frames


class TeleopSink(Protocol):
    def add_master_joints(self, t_ns: int, q: npt.ArrayLike, gripper: float) -> bool: ...

    def add_slave_command(self, t_ns: int, q: npt.ArrayLike, gripper: float) -> bool: ...

    def add_slave_state(
        self,
        t_ns: int,
        q: npt.ArrayLike,
        dq: npt.ArrayLike,
        tau: npt.ArrayLike,
        gripper_width: float,
    ) -> bool: ...

    def add_camera_frames(
        self,
        t_ns: int,
        *,
        rgb: np.ndarray | None = None,
        thermal: np.ndarray | None = None,
        depth: np.ndarray | None = None,
        temperature_c: np.ndarray | None = None,
        depth_m: np.ndarray | None = None,
    ) -> bool: ...

    def add_transforms(
        self,
        t_ns: int,
        T_parent_frames: Mapping[str, np.ndarray | tuple[str, np.ndarray]],
        *,
        parent: str = ...,
    ) -> bool: ...

    def add_action(self, t_ns: int, action: npt.ArrayLike) -> bool: ...

    def add_safety_filter(
        self,
        t_ns: int,
        *,
        dq_nominal: npt.ArrayLike,
        dq_safe: npt.ArrayLike,
        intervened: bool,
        intervention: float,
        active_constraints: Sequence[str] = ...,
        violation_steps: int | None = ...,
        penetration_m: float = ...,
        touched: Sequence[str] = ...,
    ) -> bool: ...


def offer_slave_state(sink: TeleopSink, t_ns: int, world: World) -> None:
    """The slave's measured joint state after a physics step (1 kHz)."""
    sink.add_slave_state(
        t_ns, world.slave_q(), world.slave_qd(), world.slave_tau(), world.gripper_width()
    )


def offer_frames(sink: TeleopSink, t_ns: int, frames: Frames) -> None:
    """One camera tick: the three pseudo-colour views and the raw arrays."""
    sink.add_camera_frames(
        t_ns,
        rgb=frames.rgb,
        thermal=frames.thermal_rgb,
        depth=frames.depth_rgb,
        temperature_c=frames.thermal_c,
        depth_m=frames.depth_m,
    )


def offer_episode_start(
    recorder: Recorder, world: World, cameras: Mapping[str, CameraModel]
) -> None:
    """At t = 0 of an episode: each camera's calibration and pose (static `/tf` frames, repeated
    in every later message) and the slave arm's meshes (`/robot`)."""
    frames = {"rgb": topics.FRAME_RGBD, "thermal": topics.FRAME_THERMAL}
    for view, frame in frames.items():
        cam = cameras[view]
        recorder.add_calibration(0, frame, cam.K, cam.width, cam.height)
    poses = {frame: cameras[view].T_world_camera for view, frame in frames.items()}
    recorder.add_transforms(0, poses, static=True)
    recorder.add_robot_model(0, robot_parts(world.model))

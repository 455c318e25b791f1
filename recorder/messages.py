"""Decoded episode messages, as the reader hands them out. Times are ns from episode start."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class JointSample:
    """One reading of a joint topic. position/velocity/effort: (7,) [rad, rad/s, N m]."""

    t_ns: int
    position: np.ndarray
    gripper: float  # command 0/1 on command topics, width [m] on /slave/joint_states
    velocity: np.ndarray | None = None
    effort: np.ndarray | None = None


@dataclass(frozen=True)
class ImageSample:
    """A pseudo-colour view as the policy sees it. image: (H, W, 3) uint8 RGB."""

    t_ns: int
    frame_id: str
    image: np.ndarray


@dataclass(frozen=True)
class RawSample:
    """A raw float image. values: (H, W) float32, [degC] or [m]."""

    t_ns: int
    frame_id: str
    values: np.ndarray


@dataclass(frozen=True)
class ActionSample:
    """action: (7,) = EE translation delta [m], axis-angle delta [rad], gripper 0/1."""

    t_ns: int
    action: np.ndarray


@dataclass(frozen=True)
class CalibrationSample:
    """Pinhole intrinsics. K: (3, 3) [px]."""

    t_ns: int
    frame_id: str
    K: np.ndarray
    width: int
    height: int


@dataclass(frozen=True)
class TransformsSample:
    """transforms: child frame -> (parent frame, T_parent_child (4, 4) [m])."""

    t_ns: int
    transforms: dict[str, tuple[str, np.ndarray]] = field(default_factory=dict)


@dataclass(frozen=True)
class SafetySample:
    """One CBF-QP filter step: dq_nominal, dq_safe: (7,) [rad]."""

    t_ns: int
    dq_nominal: np.ndarray
    dq_safe: np.ndarray
    intervened: bool
    intervention: float
    active_constraints: tuple[str, ...]
    violation_steps: int = 0  # physics steps since the previous sample with the robot inside
    penetration_m: float = 0.0  # deepest penetration since the previous sample [m]
    touched: tuple[str, ...] = ()  # robot geom / obstacle pairs inside each other meanwhile


@dataclass(frozen=True)
class SceneSample:
    """A `/robot` message: entity (link frame id) -> (meshes, triangles)."""

    t_ns: int
    entities: dict[str, tuple[int, int]] = field(default_factory=dict)


Sample = (
    JointSample
    | ImageSample
    | RawSample
    | ActionSample
    | CalibrationSample
    | TransformsSample
    | SafetySample
    | SceneSample
)

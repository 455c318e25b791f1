"""Human-like target trajectories: minimum-jerk segments plus hand tremor.

Minimum jerk (Flash & Hogan 1985) between poses over a duration D, with s = t / D:
    x(t) = x0 + (x1 - x0) (10 s^3 - 15 s^4 + 6 s^5)
Orientation is interpolated with the same profile (slerp). Hand noise: a smooth random offset
(white noise low-pass filtered, ~1-2 mm) added to positions, as a person's hand drifts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation


def min_jerk(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s**3 * (10 - 15 * s + 6 * s * s)


@dataclass(frozen=True)
class Waypoint:
    """Reach `T_base_tcp` over `duration_s` (min jerk), then hold `hold_s`; gripper after it."""

    T_base_tcp: np.ndarray
    duration_s: float
    hold_s: float = 0.0
    gripper_closed: bool | None = None


class TargetTrajectory:
    """Piecewise min-jerk target poses through waypoints, sampled at any time [s]."""

    def __init__(
        self,
        start: np.ndarray,
        waypoints: list[Waypoint],
        *,
        rng: np.random.Generator,
        noise_m: float = 0.0015,
        start_pause_s: float = 0.0,
    ):
        self.segments: list[tuple[float, float, np.ndarray, np.ndarray, Waypoint]] = []
        t, prev = start_pause_s, start
        for wp in waypoints:
            self.segments.append((t, t + wp.duration_s, prev, wp.T_base_tcp, wp))
            t += wp.duration_s + wp.hold_s
            prev = wp.T_base_tcp
        self.start, self.duration_s = start, t
        # log(R_a^T R_b) of each segment, once: sampling at 500 Hz then costs one exp.
        self._log = [
            Rotation.from_matrix(a[:3, :3].T @ b[:3, :3]).as_rotvec()
            for _, _, a, b, _ in self.segments
        ]
        n = int(self.duration_s * 50) + 4  # tremor knots at 50 Hz, smoothed
        raw = rng.standard_normal((n, 3))
        kernel = np.exp(-0.5 * (np.arange(-6, 7) / 3.0) ** 2)
        kernel /= np.sqrt((kernel**2).sum())
        smooth = np.stack([np.convolve(raw[:, i], kernel, mode="same") for i in range(3)], axis=1)
        self._noise = smooth * noise_m

    def noise(self, t: float) -> np.ndarray:
        x = t * 50
        i = int(np.clip(x, 0, len(self._noise) - 2))
        f = x - i
        return (1 - f) * self._noise[i] + f * self._noise[i + 1]

    def sample(self, t: float) -> tuple[np.ndarray, bool | None]:
        """Target pose at time t and the gripper command in force then (None = unchanged)."""
        active, grip = -1, None
        for k, (t0, t1, _, _, wp) in enumerate(self.segments):
            if t < t0:
                break
            active = k
            if t >= t1 and wp.gripper_closed is not None:
                grip = wp.gripper_closed
        if active < 0:
            out = self.start.copy()
        else:
            t0, t1, a, b, _ = self.segments[active]
            out = _interp(a, b, min_jerk((t - t0) / max(t1 - t0, 1e-9)), self._log[active])
        out[:3, 3] += self.noise(t)
        return out, grip


def _interp(a: np.ndarray, b: np.ndarray, s: float, log_ab: np.ndarray) -> np.ndarray:
    """Pose at profile value s from a to b; log_ab = log(R_a^T R_b) as a rotation vector."""
    T = np.eye(4)
    T[:3, 3] = a[:3, 3] + s * (b[:3, 3] - a[:3, 3])
    theta = float(np.sqrt(log_ab @ log_ab))
    if s >= 1.0 or theta < 1e-12:
        T[:3, :3] = b[:3, :3] if s >= 1.0 else a[:3, :3]
    else:  # slerp: R(s) = R_a exp(s log(R_a^T R_b)), exp by Rodrigues' formula
        k = log_ab / theta
        K = np.array(((0.0, -k[2], k[1]), (k[2], 0.0, -k[0]), (-k[1], k[0], 0.0)))
        a_s = s * theta
        T[:3, :3] = a[:3, :3] @ (np.eye(3) + np.sin(a_s) * K + (1.0 - np.cos(a_s)) * (K @ K))
    return T


def pose(x: float, y: float, z: float, R: np.ndarray | None = None) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0]) if R is None else R
    T[:3, 3] = (x, y, z)
    return T

"""The safety filter on a real bench: built from the bench file's `[workcell]`, and refused where
its guarantee would not hold.

The filter's robot model is example-robot-data's Panda URDF (`policy.safety.panda`): its
guarantee is about that kinematic chain. A bench whose `[workcell]` names the robot's own URDF
(e.g. the one its controller exports) is checked against it joint by joint (origin, axis type,
position and velocity limits of panda_joint1..7, and the flange's placement) with pinocchio,
and a difference past `ORIGIN_TOL_M` / `ANGLE_TOL_RAD` / `LIMIT_TOL_RAD` refuses to start in
one line naming the joint. A bench with no `[workcell]` is refused too: with no obstacles the
filter would let the arm go anywhere. The result's readings go through
`studio.teleop.reference.SafeReference`, as the simulated session's do.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from policy.safety.filter import SafetyFilter
from policy.safety.kinematics import PandaKinematics
from policy.safety.panda import ARM_JOINTS, FLANGE_LINK, panda_urdf_path
from studio.hardware import HardwareError
from studio.hardware.bench import BenchConfig

ORIGIN_TOL_M = 1e-4
ANGLE_TOL_RAD = 1e-4
LIMIT_TOL_RAD = 1e-3


def _load(path: Path) -> Any:
    import pinocchio as pin

    try:
        return pin.buildModelFromUrdf(str(path))
    except (OSError, ValueError, RuntimeError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise HardwareError(f"cannot read the robot's URDF {path}: {first}") from None


def _rotation_angle(R: np.ndarray) -> float:
    return float(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))


def urdf_difference(path: str | Path) -> str | None:
    """The first way the URDF at `path` differs from the filter's model, or None."""
    ours, theirs = _load(panda_urdf_path()), _load(Path(path))
    for joint in ARM_JOINTS:
        if not theirs.existJointName(joint):
            return f"it has no joint {joint}"
        a, b = ours.getJointId(joint), theirs.getJointId(joint)
        ja, jb = ours.joints[a], theirs.joints[b]
        if ja.shortname() != jb.shortname():
            return f"{joint} is {jb.shortname()}, the filter's {ja.shortname()}"
        Pa, Pb = ours.jointPlacements[a], theirs.jointPlacements[b]
        dp = float(np.linalg.norm(Pa.translation - Pb.translation))
        if dp > ORIGIN_TOL_M:
            return f"{joint}'s origin is {dp * 1e3:.2f} mm from the filter's"
        dr = _rotation_angle(Pa.rotation.T @ Pb.rotation)
        if dr > ANGLE_TOL_RAD:
            return f"{joint}'s origin is turned {np.degrees(dr):.3f} deg from the filter's"
        qa, qb = ja.idx_q, jb.idx_q
        for what, la, lb in (
            ("lower limit", ours.lowerPositionLimit[qa], theirs.lowerPositionLimit[qb]),
            ("upper limit", ours.upperPositionLimit[qa], theirs.upperPositionLimit[qb]),
            ("velocity limit", ours.velocityLimit[ja.idx_v], theirs.velocityLimit[jb.idx_v]),
        ):
            if abs(float(la) - float(lb)) > LIMIT_TOL_RAD:
                return f"{joint}'s {what} is {float(lb):.4f}, the filter's {float(la):.4f}"
    if not theirs.existFrame(FLANGE_LINK):
        return f"it has no {FLANGE_LINK} (the flange the tools mount on)"
    fa, fb = (
        ours.frames[ours.getFrameId(FLANGE_LINK)],
        theirs.frames[theirs.getFrameId(FLANGE_LINK)],
    )
    dp = float(np.linalg.norm(fa.placement.translation - fb.placement.translation))
    if dp > ORIGIN_TOL_M or _rotation_angle(fa.placement.rotation.T @ fb.placement.rotation) > (
        ANGLE_TOL_RAD
    ):
        return f"its {FLANGE_LINK} is placed differently from the filter's ({dp * 1e3:.2f} mm)"
    return None


def bench_filter(bench: BenchConfig, **kwargs: Any) -> SafetyFilter:
    """The safety filter of a real bench (its `[workcell]`), or a one-line `HardwareError` where
    it must not start. `kwargs` go to `SafetyFilter` (config, geometry)."""
    cell = bench.workcell
    where = bench.path or "the bench file"
    if cell is None:
        raise HardwareError(
            f"{where} has no [workcell]: the safety filter would know no obstacle; accepted: a "
            "[workcell] with the bench's table and obstacles (studio/hardware/workcell_file.py)"
        )
    if cell.urdf is not None:
        diff = urdf_difference(cell.urdf)
        if diff is not None:
            raise HardwareError(
                f"the robot's URDF {cell.urdf} does not match the safety filter's model: {diff}; "
                "the filter's guarantee would not hold, so it does not start"
            )
    robot = PandaKinematics.for_end_effector(cell.end_effector)
    return SafetyFilter(robot, cell.primitives, home_q=cell.home_q, **kwargs)

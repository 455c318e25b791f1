"""Fields of the bench file (TOML), each checked with a one-line error naming what it accepts."""

from __future__ import annotations

from typing import Any

import numpy as np

from studio.hardware import HardwareError


def choice(where: str, value: Any, accepted: tuple[str, ...]) -> str:
    if value not in accepted:
        raise HardwareError(f"{where} = {value!r}; accepted: {', '.join(accepted)}")
    return str(value)


def keys(where: str, table: dict[str, Any], accepted: set[str]) -> None:
    unknown = sorted(set(table) - accepted)
    if unknown:
        raise HardwareError(
            f"unknown key {where}.{unknown[0]}; accepted: {', '.join(sorted(accepted))}"
        )


def whole(where: str, value: Any, lo: int, hi: int) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or not lo <= value <= hi:
        raise HardwareError(f"{where} = {value!r}; accepted: a whole number in [{lo}, {hi}]")
    return value


def pose(where: str, value: Any) -> np.ndarray | None:
    if value is None:
        return None
    try:
        T = np.array(value, dtype=float)
    except (TypeError, ValueError):
        T = np.zeros(0)
    ok = T.shape == (4, 4) and np.all(np.isfinite(T)) and np.allclose(T[3], (0, 0, 0, 1))
    if ok:
        R = T[:3, :3]
        ok = bool(np.allclose(R.T @ R, np.eye(3), atol=1e-6) and np.linalg.det(R) > 0)
    if not ok:
        raise HardwareError(f"{where}: accepted: a 4x4 rigid transform (rows of 4 numbers) [m]")
    return T


def vector(where: str, value: Any, n: int = 3) -> np.ndarray:
    """`n` finite numbers."""
    try:
        v = np.array(value, dtype=float)
    except (TypeError, ValueError):
        v = np.zeros(0)
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise HardwareError(f"{where} = {value!r}; accepted: {n} numbers")
    return v


def positive(where: str, value: Any, hi: float = 10.0) -> float:
    """A length in (0, hi] [m]."""
    if not isinstance(value, int | float) or isinstance(value, bool) or not 0 < value <= hi:
        raise HardwareError(f"{where} = {value!r}; accepted: a number in (0, {hi}] [m]")
    return float(value)

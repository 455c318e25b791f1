"""The one error root of `policy.safety`.

`SafetyFilter.step` never raises for bad *data* (NaN, oversized commands, infeasible QPs, solver
failures): it stops and says so in its result. Errors are for misuse a caller must fix: wrong
shapes, unknown names, invalid configuration.
"""

from __future__ import annotations

import numpy as np


class SafetyError(Exception):
    """Root of every error raised by `policy.safety`."""


class SafetyConfigError(SafetyError, ValueError):
    """A configuration value, a solver or a sphere-model name is invalid."""


class SafetyInputError(SafetyError, ValueError):
    """An argument has the wrong shape or type (a programming error, not a sensor glitch)."""


def real_array(name: str, value: object) -> np.ndarray:
    """`value` as a float array; strings, complex numbers and objects are a caller's error."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as e:
        raise SafetyInputError(f"{name} must be an array of real numbers: {e}") from None
    if arr.dtype.kind not in "biuf":
        raise SafetyInputError(
            f"{name} must be an array of real numbers (bool, int or float), got dtype {arr.dtype}"
        )
    return arr.astype(float, copy=False)

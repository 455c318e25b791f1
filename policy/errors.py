"""The error root of `policy` (its safety filter, which runs alone on a robot, has its own:
`policy.safety.errors`)."""

from __future__ import annotations


class PolicyError(ValueError):
    """A bad input or checkpoint the user can fix; the message says what was wrong and what fits."""

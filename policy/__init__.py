"""The learned Safe-Night policy and its CBF-QP safety filter (`policy.safety`).

`policy.safety` is self-contained (no torch, no simulator) so it can guard a real robot.
"""

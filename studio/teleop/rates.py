"""The rates of the teleoperation pipeline, exact on the 1 ms physics grid.

The policy rate is 10 Hz: one action label per 100 ms (the paper's episodes have ~200
state-action pairs, i.e. ~20 s at 10 Hz; GR00T-style action chunks of 16 cover 1.6 s).
"""

PHYSICS_HZ = 1000
MASTER_HZ = 500  # master joint readings (paper: 500 Hz)
SLAVE_HZ = 1000  # slave joint commands (paper: 1 kHz)
CAMERA_HZ = 30
POLICY_HZ = 10

STEP_NS = 1_000_000_000 // PHYSICS_HZ
MASTER_EVERY = PHYSICS_HZ // MASTER_HZ  # physics steps per master reading
POLICY_EVERY = PHYSICS_HZ // POLICY_HZ


def camera_due(step: int, hz: float = CAMERA_HZ) -> bool:
    """Whether a camera frame falls in physics step `step` (a frame every 1/hz s, on the grid)."""
    return step == 0 or int(step * hz // PHYSICS_HZ) != int((step - 1) * hz // PHYSICS_HZ)

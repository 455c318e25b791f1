"""Master (500 Hz) -> slave (1 kHz) teleoperation on the simulated pair, and scripted operators.

A person in the browser and a scripted expert drive the same path: a target EE pose for the
MASTER -> mink IK -> 500 Hz joint readings -> upsampled 1 kHz slave commands -> physics.
"""

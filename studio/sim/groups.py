"""Geom groups (what each renderer draws) and contact bits (what touches what).

Sensors draw WORLD + SLAVE_VISUAL and one of RGB_ONLY / THERMAL_ONLY: the mirror's virtual
image exists only for the RGB-D camera, the mirror's LWIR-opaque glass only for the thermal
camera. The master arm (MASTER_VISUAL) is for the 3D page; no camera sees it.
"""

WORLD = 0
SLAVE_VISUAL = 1
MASTER_VISUAL = 2
COLLISION = 3
RGB_ONLY = 4
THERMAL_ONLY = 5

RGB_GROUPS = (WORLD, SLAVE_VISUAL, RGB_ONLY)
THERMAL_GROUPS = (WORLD, SLAVE_VISUAL, THERMAL_ONLY)

# Contact bits: geoms a and b collide if (a.contype & b.conaffinity) or (b.contype & a.conaffinity).
BIT_WORLD = 1
BIT_ROBOT = 2
BIT_BED = 4  # the litter bed carries the buried target but lets the scoop through

CONTACT_WORLD = (BIT_WORLD, BIT_WORLD | BIT_ROBOT)
CONTACT_ROBOT = (BIT_ROBOT, BIT_WORLD)  # no robot self-collision; touches the world
CONTACT_NONE = (0, 0)
CONTACT_BED = (BIT_BED, BIT_BED)
CONTACT_BURIED = (BIT_WORLD | BIT_BED, BIT_WORLD | BIT_ROBOT | BIT_BED)

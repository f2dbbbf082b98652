"""Where things are on the table: its height and extent, the apple's size, locations and placement jitter, the
plate. Data only, so that the task definitions (:mod:`handprior.sim.tasks`) and the scene builder
(:mod:`handprior.sim.scene`, which builds a task's scene from its definition) both read it without importing
each other.
"""

from __future__ import annotations

PELVIS_HEIGHT = 0.793
TABLE_TOP = 0.78
"""Height of the table surface, metres."""
TABLE_CENTER_XY = (0.44, 0.0)
TABLE_HALF_SIZE = (0.26, 0.45)
APPLE_RADIUS = 0.035
APPLE_MASS = 0.15
PLATE_RADIUS = 0.065
PLATE_HALF_HEIGHT = 0.006
PLATE_XY = (0.36, 0.0)
APPLE_XY: dict[str, tuple[float, float]] = {
    "left": (0.24, 0.10),
    "center": (0.21, 0.0),
    "right": (0.24, -0.10),
}
"""Nominal apple centre (x, y) per location, world frame, metres; jitter is added per episode."""
APPLE_JITTER = 0.015
"""The study's apple placement jitter around :data:`APPLE_XY`, metres: evaluation's and collection's default and
the pose checks' expert runs (the env itself places the apple exactly unless given a jitter)."""
APPLE_REST_Z = TABLE_TOP + APPLE_RADIUS

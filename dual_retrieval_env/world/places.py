"""The predefined places outside the shelf: standby poses and place slots (pure).

The paper predefines "all placing states" and one standby pose per robot. Both are
fixed by the robot's base, so the motion layer (``robots.py``, which plans to them)
and the geometry-only time model (:mod:`~dual_retrieval_env.mmas.time_model`, which measures distances to them)
share these functions and constants.

* Standby: the grasp frame ``STANDBY_DIST`` in front of the base along
  ``STANDBY_BEARING`` (deg from +y towards the robot's outer side), at height
  ``STANDBY_Z``: high, just in front of the opening, hand pointing +y, so a carried
  cylinder stays above every object.
* Place slots: ``N_SLOTS`` per robot on slim pedestals (top at ``SLOT_TOP_Z``) on an
  arc of radius ``SLOT_RADIUS`` around the base, on the robot's outer side. Slots
  are used round robin; an object left in a slot is cleared when its slot comes
  round again, so any number of relocations fits.
"""

from __future__ import annotations

import math

import numpy as np

from dual_retrieval_env.world.scene import Scene, outer_side  # noqa: F401  (re-exported: the side is the scene's)

STANDBY_DIST, STANDBY_BEARING, STANDBY_Z = 0.26, 0.0, 0.60
N_SLOTS = 4
SLOT_RADIUS = 0.55
SLOT_ANGLES = (80.0, 105.0, 130.0, 155.0)
#: Height of the slot pedestals' tops above the shelf floor (m).
SLOT_TOP_Z = 0.08


def bearing_dir(side: float, bearing_deg: float) -> np.ndarray:
    """Unit (x, y) direction at ``bearing_deg`` from +y towards the outer side."""
    a = math.radians(bearing_deg)
    return np.array([side * math.sin(a), math.cos(a)])


def standby_position(base_xy, side: float) -> np.ndarray:
    """World position (x, y, z) of the grasp frame at standby for a base and side."""
    d = bearing_dir(side, STANDBY_BEARING)
    return np.array([base_xy[0] + STANDBY_DIST * d[0], base_xy[1] + STANDBY_DIST * d[1], STANDBY_Z])


def standby_point(scene: Scene, robot: int) -> np.ndarray:
    """World position (x, y, z) of the robot's grasp frame at standby."""
    return standby_position(scene.robots[robot], outer_side(scene, robot))


def slot_positions(scene: Scene, robot: int) -> np.ndarray:
    """(N_SLOTS, 2) place slot centres (x, y) of ``robot`` (outside the shelf)."""
    bx, by = scene.robots[robot]
    s = outer_side(scene, robot)
    a = np.radians(SLOT_ANGLES)
    return np.stack([bx + s * SLOT_RADIUS * np.sin(a), by + SLOT_RADIUS * np.cos(a)], axis=1)

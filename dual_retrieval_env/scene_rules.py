"""The invariants of a scene, checked field by field (world layer, below :mod:`~dual_retrieval_env.scene`).

:meth:`Scene.__post_init__ <dual_retrieval_env.scene.Scene>` calls :func:`check_scene`,
so no malformed scene reaches a planner: every violation is a ``ValueError`` naming
the field (a robot inside the shelf, bases too close, an object outside the shelf or
overlapping another, an index out of range).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from dual_retrieval_env.checks import json_number as _number

__all__ = ["MIN_BASE_SEPARATION", "check_scene"]

#: Smallest distance between two robot bases (m): two Panda bases (link0 is about
#: 0.23 m across) and their arms at standby need this much room.
MIN_BASE_SEPARATION = 0.30


def check_scene(s: Any) -> None:  # noqa: C901 - one flat list of field checks
    """Check a :class:`~dual_retrieval_env.scene.Scene`'s invariants (its shelf already a
    ``Shelf``); raise ValueError naming the offending field."""
    for k in ("width", "depth", "height"):
        v = _number(getattr(s.shelf, k), f"shelf.{k}")
        if v <= 0:
            raise ValueError(f"shelf.{k} must be positive, got {v}")
    if len(s.robots) == 0:
        raise ValueError("robots must not be empty")
    for i, r in enumerate(s.robots):
        if len(r) != 2:
            raise ValueError(f"robots[{i}] must be an (x, y) pair")
        x, y = _number(r[0], f"robots[{i}].x"), _number(r[1], f"robots[{i}].y")
        if y >= 0 and abs(x) <= s.shelf.width / 2:
            raise ValueError(f"robots[{i}] stands inside the shelf (y={y} must be < 0)")
        for k in range(i):
            gap = math.dist(s.robots[k], r)
            if gap < MIN_BASE_SEPARATION:
                raise ValueError(
                    f"robots[{i}] stands {gap:.3f} m from robots[{k}]; bases need at least {MIN_BASE_SEPARATION} m"
                )
    if len(s.objects) == 0:
        raise ValueError("objects must not be empty")
    hw, depth = s.shelf.width / 2, s.shelf.depth
    for i, o in enumerate(s.objects):
        x, y = _number(o.x, f"objects[{i}].x"), _number(o.y, f"objects[{i}].y")
        r, h = _number(o.radius, f"objects[{i}].radius"), _number(o.height, f"objects[{i}].height")
        if r <= 0:
            raise ValueError(f"objects[{i}].radius must be positive, got {r}")
        if h <= 0:
            raise ValueError(f"objects[{i}].height must be positive, got {h}")
        if h > s.shelf.height:
            raise ValueError(f"objects[{i}].height {h} exceeds shelf.height {s.shelf.height}")
        for k in ("mass", "friction"):  # physics mode: a cylinder needs mass, and friction to be held
            if (v := getattr(o, k)) is not None and not _number(v, f"objects[{i}].{k}") > 0:
                raise ValueError(f"objects[{i}].{k} must be positive, got {v}")
        if x - r < -hw or x + r > hw or y - r < 0 or y + r > depth:
            raise ValueError(f"objects[{i}] at ({x}, {y}) with radius {r} lies outside the shelf")
    # Only present cylinders must not overlap (in physics a pushed one may stand on a vacated spot).
    pos = np.array([[o.x, o.y] for o in s.objects], dtype=float)
    rad = np.array([o.radius for o in s.objects], dtype=float)
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    gone = [i for i in s.removed if isinstance(i, (int, np.integer)) and 0 <= i < len(s.objects)]
    d[gone, :] = d[:, gone] = np.inf
    overlap = d < (rad[:, None] + rad[None]) - 1e-9
    np.fill_diagonal(overlap, False)
    if overlap.any():
        i, j = np.argwhere(overlap)[0]
        raise ValueError(f"objects[{i}] and objects[{j}] overlap")
    if isinstance(s.target, bool) or not isinstance(s.target, (int, np.integer)):
        raise ValueError(f"target must be an integer, got {s.target!r}")
    if not 0 <= s.target < len(s.objects):
        raise ValueError(f"target index {s.target} out of range [0, {len(s.objects)})")
    for i in s.removed:
        if not 0 <= i < len(s.objects):
            raise ValueError(f"removed index {i} out of range [0, {len(s.objects)})")
    for r, o in s.failed:
        if not 0 <= r < len(s.robots) or not 0 <= o < len(s.objects):
            raise ValueError(f"failed pair ({r}, {o}) out of range")

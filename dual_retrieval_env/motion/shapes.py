"""Convex shapes as numpy arrays: the obstacles and moving pieces of the separation certificates.

A :class:`Shapes` holds M shapes of one kind (boxes, cylinders or arm hulls) with their
arrays; :mod:`dual_retrieval_env.motion.separation` gathers the obstacles and poses the
moving pieces (arm hulls, carried cylinder) as :class:`Shapes`, and
:func:`~dual_retrieval_env.motion.separation_kernel.pack_obstacles` packs them for the
compiled kernel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Shapes"]


@dataclass(frozen=True)
class Shapes:
    """M convex shapes of one kind.

    Attributes:
        kind: "box", "cylinder" or "hull".
        centre: (..., M, 3) centres (boxes, cylinders) or bounding-sphere centres (hulls).
        rot: (..., M, 3, 3) rotations: a box's frame, a cylinder's (its axis is the third
            column), a hull's link frame.
        size: (M, 3) a box's half extents; (radius, half height, 0) of a cylinder;
            (bounding radius, 0, 0) of a hull.
        link: (M,) a hull's row in the hull model (0 for the others).
        free: (M,) whether the shape belongs to the body the carried object may touch.
        margin: pybullet's collision margin around each shape (m).
    """

    kind: str
    centre: np.ndarray
    rot: np.ndarray
    size: np.ndarray
    link: np.ndarray
    free: np.ndarray
    margin: float

    def __len__(self) -> int:
        return len(self.size)

    def half_extent(self) -> np.ndarray:
        """(M, 3) half extents of each shape's world AABB (about its centre)."""
        if self.kind == "box":
            return (np.abs(self.rot) @ self.size[:, :, None])[..., 0]
        if self.kind == "cylinder":
            a = np.abs(self.rot[:, :, 2])
            return self.size[:, :1] * np.sqrt(np.maximum(1.0 - a**2, 0.0)) + self.size[:, 1:2] * a
        return np.repeat(self.size[:, :1], 3, axis=1)

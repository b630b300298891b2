"""Convex shapes as numpy arrays: closest points, supports along axes, separating gaps.

The geometry of :mod:`dual_retrieval_env.motion.separation`, which bounds distances
between the moving set (arm hulls, carried cylinder) and the obstacles (boxes,
cylinders, other arms' hulls) from below. Every function is exact or errs on the
side of a smaller distance:

* closest points on boxes and solid cylinders are exact;
* a hull's support along an axis is bounded from above by its support table
  (:func:`~dual_retrieval_env.arm.hulls.support_bound`), so the interval it spans is
  never too narrow;
* :func:`gap` is the widest separation of two intervals over the axes tried, and the
  separation of two sets along a unit axis never exceeds their distance.

Shapes: a :class:`Shapes` holds M shapes of one kind with its arrays; a moving piece
is a :class:`Shapes` too, posed at every sample.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from dual_retrieval_env.arm.hulls import HullModel, support_bound

__all__ = ["Shapes", "gap", "unit"]

_UP = np.array([0.0, 0.0, 1.0])


def unit(v: np.ndarray) -> np.ndarray:
    """Rows of ``v`` normalised; zero rows become the vertical (any unit axis is a valid candidate)."""
    n = np.sqrt((v * v).sum(axis=-1, keepdims=True))
    return np.where(n > 1e-12, v / np.maximum(n, 1e-12), _UP)


def gap(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """(T,) the widest separation of two (lo, hi) supports (T, A) over the axes (negative: overlap)."""
    return np.maximum(b[0] - a[1], a[0] - b[1]).max(axis=1)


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

    def take(self, keep: np.ndarray) -> Shapes:
        """The shapes selected by the boolean mask or index array ``keep`` (unposed shapes only)."""
        return replace(
            self,
            centre=self.centre[keep],
            rot=self.rot[keep],
            size=self.size[keep],
            link=self.link[keep],
            free=self.free[keep],
        )

    def half_extent(self) -> np.ndarray:
        """(M, 3) half extents of each shape's world AABB (about its centre)."""
        if self.kind == "box":
            return (np.abs(self.rot) @ self.size[:, :, None])[..., 0]
        if self.kind == "cylinder":
            a = np.abs(self.rot[:, :, 2])
            return self.size[:, :1] * np.sqrt(np.maximum(1.0 - a**2, 0.0)) + self.size[:, 1:2] * a
        return np.repeat(self.size[:, :1], 3, axis=1)

    def reach(self) -> np.ndarray:
        """(M,) how far a shape reaches beyond its closest point to an outside point: a hull's bounding radius."""
        return self.size[:, 0] if self.kind == "hull" else np.zeros(len(self))

    def closest(self, p: np.ndarray) -> np.ndarray:
        """(..., M, 3) the point of shape i closest to ``p[..., i, :]`` (..., M, 3); a hull's centre."""
        if self.kind == "box":
            local = ((p - self.centre)[..., None, :] @ self.rot)[..., 0, :]
            return self.centre + (self.rot @ np.clip(local, -self.size, self.size)[..., None])[..., 0]
        if self.kind == "cylinder":
            axis = self.rot[:, :, 2]
            d = p - self.centre
            along = (d * axis).sum(axis=-1)
            radial = d - along[..., None] * axis
            rn = np.sqrt((radial * radial).sum(axis=-1, keepdims=True))
            radial = radial * np.minimum(1.0, self.size[:, :1] / np.maximum(rn, 1e-12))
            return self.centre + np.clip(along, -self.size[:, 1], self.size[:, 1])[..., None] * axis + radial
        return np.broadcast_to(self.centre, p.shape)

    def axes(self, model: HullModel, rot: np.ndarray, link: np.ndarray) -> np.ndarray:
        """(T, a, 3) candidate separating axes of T posed shapes (their rotations ``rot``, rows ``link``)."""
        if self.kind == "box":
            return np.swapaxes(rot, 1, 2)
        if self.kind == "cylinder":
            return rot[:, None, :, 2]
        return model.axes[link] @ np.swapaxes(rot, 1, 2)

    def support(
        self, model: HullModel, centre: np.ndarray, rot: np.ndarray, size: np.ndarray, link: np.ndarray, u: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) of T posed shapes along axes ``u`` (T, A, 3): intervals holding each shape's projection."""
        mid = (u @ centre[:, :, None])[..., 0]
        if self.kind == "box":
            half = (np.abs(u @ rot) @ size[:, :, None])[..., 0]
            return mid - half, mid + half
        if self.kind == "cylinder":
            along = np.abs((u @ rot[:, :, 2:])[..., 0])
            half = size[:, :1] * np.sqrt(np.maximum(1.0 - along**2, 0.0)) + size[:, 1:2] * along
            return mid - half, mid + half
        local = u @ rot
        return mid - support_bound(model.table, link, -local), mid + support_bound(model.table, link, local)

"""The pybullet calls of clearance certification, as methods of :class:`~dual_retrieval_env.sim.client.Sim`.

Sim layer. Why a separate set of calls: the contact query of the validity check
(``performCollisionDetection`` + ``getContactPoints``) gives no clearance. Bullet
reports a pair of compound colliders (URDF links, the box bodies, the cylinders)
only where the children's AABBs overlap (it widens them by the *closest-point*
threshold, which is 0 for ``performCollisionDetection``; raising the contact
breaking threshold widens only the broadphase), so a pair 1 mm apart may be missing
from the contacts, and their absence bounds nothing. ``getClosestPoints`` widens the
children's AABBs by its ``distance`` argument and reports every pair closer than
that: a true lower bound on the clearance, which
:mod:`dual_retrieval_env.motion.clearance` turns into certified samples.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np


class ClearanceCalls:
    """Distance queries of :class:`~dual_retrieval_env.sim.client.Sim` (a mixin over its client)."""

    _p: Any

    def _hot(self, name: str): ...  # provided by Sim

    def link_aabbs(self, body: int, links: Sequence[int]) -> np.ndarray:
        """(len(links), 2, 3) world AABBs (min, max) of ``body``'s ``links`` at their current pose."""
        aabb = self._hot("getAABB")
        return np.array([aabb(body, link) for link in links], dtype=float)

    def live_bodies(self) -> list[int]:  # (link parents: DynamicsCalls.link_parents)
        """Ids of every body in the world."""
        p = self._hot
        return [p("getBodyUniqueId")(i) for i in range(p("getNumBodies")())]

    def collision_links(self, body: int) -> list[int]:
        """Links of ``body`` (base -1 included) that have a collision shape."""
        data = self._hot("getCollisionShapeData")
        return [link for link in range(-1, self._hot("getNumJoints")(body)) if data(body, link)]

    def pair_distances(
        self, a: int, b: int, distance: float, link_a: int | None = None, link_b: int | None = None
    ) -> list[tuple[int, int, float]]:
        """``getClosestPoints``: (linkA, linkB, d) of the link pairs of ``a`` and ``b`` closer than ``distance``.

        ``link_a`` / ``link_b``: only that link of ``a`` / ``b`` (both given: one pair).
        """
        kw = {}
        if link_a is not None:
            kw["linkIndexA"] = link_a
        if link_b is not None:
            kw["linkIndexB"] = link_b
        return [(c[3], c[4], c[8]) for c in self._hot("getClosestPoints")(a, b, distance, **kw)]

    def collision_primitives(self, body: int) -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]:
        """World-frame collision shapes of ``body``: (kind, centre, rotation, dimensions).

        kind "box": dimensions are the half extents; "cylinder": (radius, half height),
        its axis the rotation's third column; "sphere": (radius,). A body with links, or
        any other shape (a mesh, a capsule), is given as the world AABB of each of its
        collision links, as a box: the AABB holds the shape, so every distance measured
        to it is a lower bound on the distance to the shape.
        """
        p = self._hot
        data = p("getCollisionShapeData")
        if p("getNumJoints")(body) == 0:
            pos, orn = p("getBasePositionAndOrientation")(body)
            out = []
            for shape in data(body, -1):
                kind, dims, local_pos, local_orn = shape[2], shape[3], shape[5], shape[6]
                if kind not in _PRIMITIVES:
                    break
                wpos, worn = p("multiplyTransforms")(pos, orn, local_pos, local_orn)
                rot = np.asarray(p("getMatrixFromQuaternion")(worn), dtype=float).reshape(3, 3)
                out.append((_PRIMITIVES[kind], np.asarray(wpos, dtype=float), rot, _dimensions(kind, dims)))
            else:
                return out
        aabbs = self.link_aabbs(body, self.collision_links(body))
        return [("box", (lo + hi) / 2, np.eye(3), (hi - lo) / 2) for lo, hi in aabbs]


#: pybullet geometry type -> kind, for the shapes given exactly.
_PRIMITIVES = {3: "box", 4: "cylinder", 2: "sphere"}  # GEOM_BOX, GEOM_CYLINDER, GEOM_SPHERE


def _dimensions(kind: int, dims: Sequence[float]) -> np.ndarray:
    """pybullet's dimensions of a primitive as the kind's (half extents; radius, half height; radius)."""
    if kind == 3:
        return np.asarray(dims[:3], dtype=float) / 2
    if kind == 4:
        return np.array([dims[1], dims[0] / 2])
    return np.array([dims[0]])

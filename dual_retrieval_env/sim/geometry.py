"""The collision geometry of bodies, as methods of :class:`~dual_retrieval_env.sim.client.Sim`.

Sim layer. What the separation certificates (:mod:`dual_retrieval_env.motion.separation`)
read of the world: which bodies exist, and each body's collision shapes as boxes,
cylinders and spheres in world coordinates (a link's AABB where the shape is not one
of those), so that they can bound distances in numpy without a pybullet query.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


class GeometryCalls:
    """Collision-geometry queries of :class:`~dual_retrieval_env.sim.client.Sim` (a mixin over its client)."""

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

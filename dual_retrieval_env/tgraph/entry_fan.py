"""The entry fan: corridors into each object along a fan of directions, and the arm at their ends.

Pure geometry (numpy, its loops compiled in :mod:`~dual_retrieval_env.tgraph.geometry_kernels`),
used by :mod:`dual_retrieval_env.tgraph`. The hand may come in
through the opening along any direction within ``max_approach`` of +y (VFH-like):
:func:`fan` sweeps each direction's corridor into each object once for all robots
(:func:`dual_retrieval_env.tgraph.corridor.arm_hits`), keeps the directions a robot's
capability map lets it come in along, and poses the robot's forearm at the grasp
(:func:`grasp_hits`), which no corridor band can follow (:mod:`dual_retrieval_env.arm.footprint`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from dual_retrieval_env.arm import capability, footprint
from dual_retrieval_env.tgraph import corridor
from dual_retrieval_env.tgraph.corridor import ArmGeometry
from dual_retrieval_env.world.scene import Scene

__all__ = ["Fan", "arm_inputs", "clear_entries", "directions", "fan", "grasp_hits"]


@dataclass(frozen=True)
class Fan:
    """Entry corridors into objects along a fan of directions (see :func:`fan`).

    Attributes:
        angles: (F,) directions (rad from +y).
        entries: (O, F, 2) entry points in front of the opening.
        back: (O, F) length of each corridor (m).
        by_robot: (R, O, F) which robots can come in along the direction (their
            capability maps); ``usable`` is whether any can.
        walls: (O, F) the corridor stays off the walls (False where not usable).
        hits: (O, F, N) objects the corridor touches.
        grasp_hits: (R, O, F, N) objects each robot's forearm and wrist touch while
            its hand holds the grasp at the end of the corridor (:func:`grasp_hits`;
            False where the robot cannot come in along the direction).
    """

    angles: np.ndarray
    entries: np.ndarray
    back: np.ndarray
    by_robot: np.ndarray
    walls: np.ndarray
    hits: np.ndarray
    grasp_hits: np.ndarray

    def robot_hits(self, robot: int) -> np.ndarray:
        """(O, F, N) what blocks robot ``robot`` along each corridor: the corridor's
        hits and its own arm's at the grasp."""
        return self.hits | self.grasp_hits[robot]

    def clear(self, robot: int, obj: int | slice = slice(None)) -> np.ndarray:
        """(O, F), or (F,) for one ``obj``: the strict rule's entries for ``robot``: it
        can come in along the direction, off the walls, and nothing present blocks it
        (:meth:`robot_hits`)."""
        blocked = (self.hits[obj] | self.grasp_hits[robot, obj]).any(axis=-1)
        return self.by_robot[robot, obj] & self.walls[obj] & ~blocked

    @property
    def usable(self) -> np.ndarray:
        """(O, F) some robot can come in along the direction."""
        return self.by_robot.any(axis=0)


@lru_cache(maxsize=32)
def directions(geometry: ArmGeometry) -> tuple[np.ndarray, np.ndarray]:
    """The fan's directions (F,) (rad from +y), and their (3, F) cosines, sines and degrees."""
    angles = np.deg2rad(np.arange(-geometry.max_approach, geometry.max_approach + 1e-9, geometry.fan_step))
    table = np.array([np.cos(angles), np.sin(angles), np.rad2deg(angles)])
    for a in (angles, table):
        a.flags.writeable = False  # shared through the cache
    return angles, table


def _arm(scene: Scene, robot: int) -> tuple:
    """:func:`arm_inputs` of a scene's robot."""
    return arm_inputs(capability.for_robot(scene, robot), float(scene.robots[robot][0]))


@lru_cache(maxsize=32)
def arm_inputs(cmap: capability.CapabilityMap, base_x: float) -> tuple:
    """What the compiled grasp test and lookups take of a robot: its map's axes and shape,
    its footprint store (rows, link bounds, the samples' float16 bits) and its base x."""
    samples = footprint.store(cmap)
    bits = tuple(a.view(np.uint16) for a in samples.points)
    return (*cmap.kernel_axes(), cmap.kernel_shape(), samples.row, samples.bounds, bits, base_x)


def _inputs(scene: Scene, geometry: ArmGeometry, objs: np.ndarray) -> tuple[tuple, tuple]:
    """What the compiled fan takes of a scene, around its per-call arguments: (the objects'
    grasp heights, the directions, the wrist limit (R, O, F)), then (the robots' arm inputs
    and approach grids, the objects, the float16 table, the bands, the reach constants)."""
    angles, table = directions(geometry)
    robots = range(scene.num_robots)
    allowed = np.ones((scene.num_robots, len(objs), len(angles)), dtype=bool)
    if geometry.max_yaw is not None:
        heading = np.stack([np.sin(angles), np.cos(angles)], axis=1)  # (F, 2)
        for r in robots:
            bearing = corridor.bearings(scene, r, objs)[:, None, :]
            allowed[r] = corridor.within_yaw(heading[None, :, :], bearing, geometry.max_yaw)
    return (corridor.grasp_heights(scene, geometry), table, allowed), (
        tuple(_arm(scene, r) for r in robots),
        tuple(capability.for_robot(scene, r).kernel_grid("approach") for r in robots),
        corridor.objects(scene),
        footprint.FLOAT16_VALUES,
        corridor.bands(scene, geometry),
        (geometry.entry_offset, geometry.finger_reach, capability.Z_TOLERANCE, capability.MAJORITY),
    )


def fan(scene: Scene, geometry: ArmGeometry, objs: np.ndarray) -> Fan:
    """Entry corridors of the fan of directions into each of ``objs``.

    The hand may enter the opening along any direction within ``max_approach`` of
    +y (VFH-like). The corridors depend only on the object and the direction, so
    they are tested once for all robots; only directions some robot can come in
    along (its capability map) are tested, and a robot's grasp is posed only where it
    can come in and the corridor stays off the walls. Compiled
    (:func:`~dual_retrieval_env.tgraph.geometry_kernels.fan`).
    """
    objs = np.ascontiguousarray(objs, dtype=np.int64)
    shape, robots = (len(objs), len(directions(geometry)[0])), scene.num_robots
    out = (
        np.empty((*shape, 2)),
        np.empty(shape),
        np.empty((robots, *shape), dtype=bool),
        np.empty(shape, dtype=bool),
        np.empty((*shape, scene.n_objects), dtype=bool),
        np.empty((robots, *shape, scene.n_objects), dtype=bool),
    )
    (grasp_z, table, allowed), rest = _inputs(scene, geometry, objs)
    corridor.geometry_kernels().fan(objs, grasp_z, table, allowed, *rest, out)
    return Fan(directions(geometry)[0], *out)


def clear_entries(scene: Scene, geometry: ArmGeometry, obj: int, skip: np.ndarray) -> np.ndarray:
    """(R,) bool: which robots (but the ``skip`` ones) reach ``obj`` and can come in along
    some entry of its fan clear of every present object, the forearm at the grasp
    included: what :meth:`Fan.clear` and :func:`~dual_retrieval_env.tgraph.corridor.in_reach`
    say, swept only as far as it takes (the sampler's trivial-draw test). Compiled
    (:func:`~dual_retrieval_env.tgraph.geometry_kernels.entry_clear`)."""
    out = np.zeros(scene.num_robots, dtype=bool)
    (grasp_z, table, allowed), rest = _inputs(scene, geometry, np.array([obj]))
    corridor.geometry_kernels().entry_clear(obj, grasp_z, table, allowed[:, 0], *rest, skip, out)
    return out


def grasp_hits(scene: Scene, robot: int, objs: np.ndarray, angles: np.ndarray, geometry: ArmGeometry) -> np.ndarray:
    """(K, N) bool: objects the robot's forearm and wrist touch when it grasps ``objs[k]`` along ``angles[k]``.

    The capability map's measured posture of the grasp's cell puts surface samples of
    the forearm, wrist and flange around the grasp point
    (:func:`~dual_retrieval_env.arm.footprint.arm_points`), and an object is touched when a
    sample lies inside its cylinder (grown by ``margin``). The object grasped is never
    its own obstacle. The map was measured without side walls, so a sample inside the
    shelf's depth and beyond a side wall (less ``margin``) touches the wall: that grasp
    gets every object as a hit, i.e. it cannot be cleared. Angles are rad from +y (as
    the fan's). A grasp whose cell has no posture touches nothing.

    Only the samples of a link whose bounding circle and lowest point can reach an
    object (or a wall) are posed and tested (the store's link bounds): the others
    provably lie outside, so the answer is that of testing every sample. Compiled
    (:func:`~dual_retrieval_env.tgraph.geometry_kernels.grasp_hits`).
    """
    o = np.ascontiguousarray(objs, dtype=np.int64)
    hit = np.zeros((len(o), scene.n_objects), dtype=bool)
    if not len(o):
        return hit
    corridor.geometry_kernels().grasp_hits(
        o,
        corridor.grasp_heights(scene, geometry)[o],
        np.ascontiguousarray(np.rad2deg(angles), dtype=float),
        _arm(scene, robot),
        corridor.objects(scene),
        footprint.FLOAT16_VALUES,
        geometry.margin,
        scene.shelf.width / 2 - geometry.margin,
        hit,
    )
    return hit

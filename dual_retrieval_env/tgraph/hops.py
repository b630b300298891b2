"""How a robot hops between spots: the hops its wrist can hold, and the grasps they end in.

Pure geometry (numpy). A robot travels the strict graph
(:mod:`dual_retrieval_env.tgraph.graph`) outward from its node as a directed graph,
using a hop only where its wrist can hold the hop's direction (:func:`hop_ok`, the
capability map at u, half-way and at v) and, into a present object, where its forearm
clears the other objects at the grasp (:func:`hop_grasp_clear`; the entry fan's grasps
are checked the same way, :func:`dual_retrieval_env.tgraph.entry_fan.grasp_hits`).
Both depend on the geometry alone and are computed once per geometry.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from dual_retrieval_env.arm import capability
from dual_retrieval_env.tgraph import corridor, entry_fan, sets
from dual_retrieval_env.tgraph.corridor import ArmGeometry
from dual_retrieval_env.tgraph.graph import wall_clear_pairs
from dual_retrieval_env.world.memo import scene_cache
from dual_retrieval_env.world.scene import Scene

__all__ = ["hop_grasp_clear", "hop_grasp_hits", "hop_ok", "hop_table"]


def hop_table(scene: Scene, robot: int, geometry: ArmGeometry) -> np.ndarray:
    """(N, N) bool: ``hop_table[u, v]`` is :func:`hop_ok` ``(u, v)`` (cached per geometry)."""
    return _base_hop_table(scene.base, robot, geometry)


def hop_grasp_clear(scene: Scene, robot: int, geometry: ArmGeometry) -> np.ndarray:
    """(N, N) bool: ``[u, v]`` the robot's forearm and wrist touch no present object
    when it grasps v after the hop u -> v (:func:`entry_fan.grasp_hits`), for every
    pair :func:`hop_ok` allows whose corridor stays off the walls (False elsewhere: no
    T-graph edge joins any other pair, so no other grasp is posed)."""
    hits = hop_grasp_hits(scene.base, robot, geometry)
    present = sets.pack(scene.present_mask)
    return _posed_hops(scene.base, robot, geometry) & ~(hits & present).any(axis=-1)


@scene_cache(maxsize=256)
def _posed_hops(base: Scene, robot: int, geometry: ArmGeometry) -> np.ndarray:
    """(N, N) bool: the hops whose grasps are posed: :func:`hop_ok` allows them and their
    corridor stays off the walls."""
    out = hop_table(base, robot, geometry) & wall_clear_pairs(base, geometry)
    out.flags.writeable = False  # shared through the cache
    return out


@scene_cache(maxsize=256)
def hop_grasp_hits(base: Scene, robot: int, geometry: ArmGeometry) -> np.ndarray:
    """(N, N, W) uint64: ``[u, v]`` the set of objects (:mod:`~dual_retrieval_env.tgraph.sets`)
    the grasp of v after hop u -> v touches (every object present; :func:`_posed_hops`
    only, empty elsewhere). As sets: 28 KiB per geometry and robot at N = 60 instead of
    216 KiB as bools, for 256 cached geometries."""
    u, v = np.nonzero(_posed_hops(base, robot, geometry))
    d = base.positions[v] - base.positions[u]
    out = np.zeros((base.n_objects, base.n_objects, sets.words(base.n_objects)), dtype=np.uint64)
    out[u, v] = sets.pack(entry_fan.grasp_hits(base, robot, v, np.arctan2(d[:, 0], d[:, 1]), geometry))
    out.flags.writeable = False  # shared through the cache
    return out


def hop_ok(scene: Scene, robot: int, geometry: ArmGeometry) -> Callable[[int, int], bool]:
    """``ok(u, v)``: the robot can move the hand straight from object u's spot to v's.

    A side grasp holds the hand's yaw along the direction of travel, so the hand
    must be able to hold that yaw at u, half-way and at v (the robot's capability
    map, at v's grasp height). Without this, a bent access path through a vacated
    spot could approach an object sideways or from behind, which the arm cannot do
    (it showed as grasp-pose collisions in motion planning).
    """
    table = hop_table(scene, robot, geometry)
    return lambda u, v: bool(table[u, v])


@scene_cache(maxsize=1024)
def _base_hop_table(base: Scene, robot: int, geometry: ArmGeometry) -> np.ndarray:
    """(N, N) bool: the hand can hold hop u -> v's yaw at u, half-way and at v
    (and, with ``max_yaw``, the hop stays that close to the bearing at both ends).

    Keyed by the scene's geometry (every object present), so all its states share it.
    Compiled (:func:`~dual_retrieval_env.tgraph.geometry_kernels.hop_table`).
    """
    pos = base.positions
    cmap = capability.for_robot(base, robot)
    ok = np.empty((len(pos), len(pos)), dtype=bool)
    arm, limits = (
        entry_fan.arm_inputs(cmap, float(base.robots[robot][0])),
        (capability.Z_TOLERANCE, capability.MAJORITY),
    )
    corridor.geometry_kernels().hop_table(
        pos, corridor.grasp_heights(base, geometry), arm, cmap.kernel_grid("pose"), limits, ok
    )
    if geometry.max_yaw is not None:
        d = pos[None, :, :] - pos[:, None, :]  # d[u, v] = pos[v] - pos[u]
        bearing = pos - np.array([base.robots[robot][0], base.robots[robot][1]], dtype=float)
        ok &= corridor.within_yaw(d, bearing[None, :, :], geometry.max_yaw)  # at v
        ok &= corridor.within_yaw(d, bearing[:, None, :], geometry.max_yaw)  # at u
    ok.flags.writeable = False  # shared through the cache
    return ok

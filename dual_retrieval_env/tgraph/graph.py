"""The T-graph itself: corridor sweeps, the strict and the blocked graph.

Pure geometry (numpy, networkx). Every candidate corridor of a scene is swept once
(:func:`sweeps`) and serves both graphs: the strict T-graph (:func:`build`, every
edge clear of all other present objects) and the blocked graph (every wall-clear edge
with the objects it sweeps through, its "blockers"), which the minimum-blocker
search of :mod:`dual_retrieval_env.tgraph.blockers` travels as arrays, without
building it. How a robot travels the strict graph (the hops its wrist can hold, its
view) is :mod:`dual_retrieval_env.tgraph.hops`.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import networkx as nx
import numpy as np

from dual_retrieval_env.tgraph import corridor, entry_fan
from dual_retrieval_env.tgraph.corridor import DEFAULT_GEOMETRY, ArmGeometry
from dual_retrieval_env.world.memo import scene_cache
from dual_retrieval_env.world.scene import Scene

__all__ = [
    "OBJECT_COST",
    "build",
    "entry_points",
    "pair_indices",
    "robot_node",
    "sweeps",
    "wall_clear_pairs",
    "yaw_devs",
]

#: Path cost of one present object; lengths (m) only break ties between equal counts.
OBJECT_COST = 1000.0


def robot_node(scene: Scene, robot: int) -> int:
    """Node id of a robot: robots come after the objects."""
    return scene.n_objects + robot


def entry_points(scene: Scene, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> np.ndarray:
    """(R, 2) entry points of the robots in front of the opening."""
    return np.array([[x, -geometry.entry_offset] for x, _ in scene.robots], dtype=float)


@dataclass(frozen=True)
class Sweeps:
    """Every candidate corridor of a scene, swept once for both graphs."""

    i: np.ndarray  # (E,) object-object pairs i < j
    j: np.ndarray
    length: np.ndarray  # (E,)
    hits: np.ndarray  # (E, N)
    walls: np.ndarray  # (E,)
    fan: entry_fan.Fan  # entry corridors into every object


def geometry_of(scene: Scene) -> Scene:
    """The scene with every object present and no failed pair: what all its states share."""
    return scene.base


def _pair_sweep(scene: Scene, geometry: ArmGeometry) -> tuple[np.ndarray, ...]:
    """(i, j, length, hits, walls) of every object-object corridor of ``scene`` (uncached)."""
    i, j = pair_indices(scene.n_objects)
    pos, r = scene.positions, scene.radii
    gz = corridor.grasp_heights(scene, geometry)
    p, q = pos[i], pos[j]
    reach = np.full(len(i), geometry.finger_reach)
    hits, walls = corridor.arm_hits(
        scene, geometry, p, q, (i, j), np.maximum(r[i], r[j]), np.minimum(gz[i], gz[j]), reach, reach
    )
    return i, j, np.linalg.norm(q - p, axis=1), hits, walls


@functools.lru_cache(maxsize=128)
def pair_indices(n: int) -> tuple[np.ndarray, np.ndarray]:
    """``np.triu_indices(n, k=1)``, read-only: every pair i < j of n objects (built once per n)."""
    i, j = np.triu_indices(n, k=1)
    i.flags.writeable = j.flags.writeable = False
    return i, j


@scene_cache(maxsize=256)
def _object_pairs(base: Scene, geometry: ArmGeometry) -> tuple[np.ndarray, ...]:
    """:func:`_pair_sweep` of a geometry (every object present), cached."""
    return _pair_sweep(base, geometry)


@scene_cache(maxsize=256)
def _entry_fan(base: Scene, geometry: ArmGeometry) -> entry_fan.Fan:
    """The entry fan into every object, every object present."""
    return entry_fan.fan(base, geometry, np.arange(base.n_objects))


@scene_cache(maxsize=512)
def sweeps(scene: Scene, geometry: ArmGeometry) -> Sweeps:
    """The object-object corridors and the entry fan of ``scene`` (cached).

    Swept once per geometry (every object present) and shared by all its states: a
    corridor's hit on an object depends on that object alone, and an absent object
    never hits, so a state's hits are the geometry's with the absent objects' columns
    cleared (walls, lengths and the fan's directions do not depend on the state).
    ``tests/reference_tgraph.py`` sweeps the state itself; the tests check they agree.
    """
    base = geometry_of(scene)
    i, j, length, hits, walls = _object_pairs(base, geometry)
    fan = _entry_fan(base, geometry)
    if base is not scene:
        present = scene.present_mask
        hits = hits & present
        fan = dataclasses.replace(fan, hits=fan.hits & present, grasp_hits=fan.grasp_hits & present)
    return Sweeps(i, j, length, hits, walls, fan)


def _robot_edges(scene: Scene, swept: Sweeps) -> list[tuple]:
    """The strict T-graph's robot-object edges: (object, robot node, length, entry point).

    The hand may enter the opening along any direction of the fan (VFH-like); a
    robot may use a direction its capability map approaches along. An edge keeps the
    direction clear of every present object closest to that bearing.
    """
    fan, objs = swept.fan, np.arange(scene.n_objects)
    out = []
    for r in range(scene.num_robots):
        dev = corridor.yaw_dev(scene, r, fan.angles, objs)
        ok = fan.by_robot[r] & fan.walls & (fan.robot_hits(r).sum(axis=-1) == 0)
        best = np.where(ok, dev, np.inf).argmin(axis=1)
        for o in np.flatnonzero(ok.any(axis=1)).tolist():
            k = int(best[o])
            out.append((o, robot_node(scene, r), float(fan.back[o, k]), fan.entries[o, k]))
    return out


@scene_cache(maxsize=512)
def _strict_graph(scene: Scene, geometry: ArmGeometry) -> nx.Graph:
    """The strict T-graph: every edge clear of all other present objects."""
    swept = sweeps(scene, geometry)
    present = scene.present_mask
    cost = np.concatenate([present.astype(float), np.zeros(scene.num_robots)])
    graph = nx.Graph()
    for k in range(scene.n_objects):
        graph.add_node(k, kind="object", present=bool(present[k]))
    for r in range(scene.num_robots):
        graph.add_node(robot_node(scene, r), kind="robot", robot=r)
    ok = np.flatnonzero(swept.walls & ~swept.hits.any(axis=1))
    # Splitting each node's cost over its two incident edges makes an undirected
    # path's weight = OBJECT_COST * (inner present objects + 1/2 target) + length.
    a, b, lengths = swept.i[ok], swept.j[ok], swept.length[ok]
    weights = OBJECT_COST * 0.5 * (cost[a] + cost[b]) + lengths
    edges = [
        (int(u), int(v), {"length": float(length), "weight": float(weight)})
        for u, v, length, weight in zip(a, b, lengths, weights)
    ]
    for u, v, length, entry in _robot_edges(scene, swept):
        edges.append((u, v, {"length": length, "weight": OBJECT_COST * 0.5 * cost[u] + length, "entry": entry}))
    graph.add_edges_from(edges)
    return graph


def build(scene: Scene, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> nx.Graph:
    """Build the T-graph of a scene (cached per scene and geometry).

    Returns:
        An undirected graph: object nodes ``0..N-1`` (attribute ``present``), robot
        nodes ``N + r`` (attribute ``robot``); edges carry ``length`` (m) and
        ``weight`` (the ORP cost of a strict path); robot edges also ``entry`` (the
        chosen entry point outside the opening). Every edge is clear of all other
        present objects.
        Do not mutate it: it is shared through the cache.
    """
    return _strict_graph(scene, geometry)


@scene_cache(maxsize=256)
def yaw_devs(base: Scene, robot: int, geometry: ArmGeometry) -> np.ndarray:
    """(N, F) :func:`corridor.yaw_dev` of every object and fan direction (as :func:`_robot_edges`)."""
    return corridor.yaw_dev(base, robot, _entry_fan(base, geometry).angles, np.arange(base.n_objects))


@scene_cache(maxsize=256)
def wall_clear_pairs(base: Scene, geometry: ArmGeometry) -> np.ndarray:
    """(N, N) bool, symmetric: the object pairs whose corridor stays off the walls (the
    only pairs a T-graph edge may join, in any state of the geometry)."""
    swept = sweeps(base, geometry)
    out = np.zeros((base.n_objects,) * 2, dtype=bool)
    out[swept.i[swept.walls], swept.j[swept.walls]] = True
    out |= out.T
    out.flags.writeable = False
    return out

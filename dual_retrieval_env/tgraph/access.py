"""Access queries: what a robot can pick now, and along which approach paths.

Robot r can pick object o (access) when a path from r's node in its view of the
T-graph (:func:`dual_retrieval_env.tgraph.hops.robot_view`) reaches o whose inner
nodes are all vacated spots, and (r, o) has not failed in motion planning. The
motion layer approaches along such a path's last segment (:func:`access_path`), or
along any other clear one (:func:`approach_paths`).
"""

from __future__ import annotations

import networkx as nx
import numpy as np

from dual_retrieval_env.tgraph import entry_fan
from dual_retrieval_env.tgraph.corridor import DEFAULT_GEOMETRY, ArmGeometry, in_reach
from dual_retrieval_env.tgraph.dijkstra import shortest_path
from dual_retrieval_env.tgraph.graph import robot_node, strict_adjacency, strict_entry, strict_robot_edges, sweeps
from dual_retrieval_env.tgraph.hops import hop_grasp_clear, hop_table, robot_view
from dual_retrieval_env.world.memo import scene_cache
from dual_retrieval_env.world.scene import Scene

__all__ = ["access_path", "accessible", "approach_paths", "approach_points", "entry_access"]


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    """Angle (rad) between two 2-D vectors."""
    cos = float(a @ b) / max(float(np.linalg.norm(a) * np.linalg.norm(b)), 1e-12)
    return float(np.arccos(np.clip(cos, -1.0, 1.0)))


def _vacated_component(scene: Scene, robot: int, geometry: ArmGeometry) -> tuple[nx.DiGraph, set[int]]:
    """The robot's view and the nodes it reaches through vacated spots only."""
    view = robot_view(scene, robot, geometry)
    src = robot_node(scene, robot)
    free = nx.subgraph_view(view, filter_node=lambda k: k == src or k in scene.removed)
    return view, nx.descendants(free, src) | {src}


def accessible(scene: Scene, robot: int, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> set[int]:
    """Present objects the robot can pick now.

    An object is accessible when a path from the robot's node reaches it whose inner
    nodes are all vacated waypoints, it is within reach, and (robot, object) has not
    failed in motion planning.

    The same set as travelling :func:`~dual_retrieval_env.tgraph.hops.robot_view`
    (``tests/reference_tgraph.py`` does, and the tests compare), computed on the strict
    T-graph's edge arrays: no graph is built, and with nothing vacated only the
    robot's own edges are needed (the sampler's trivial-draw test).
    """
    return set(np.flatnonzero(_reach(scene, robot, geometry)[0]).tolist())


def entry_access(scene: Scene, obj: int, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> np.ndarray:
    """(R,) bool: which robots can pick ``obj`` straight from their node, along a clear
    entry of the fan (no vacated spot on the way).

    A subset of :func:`accessible`, and the same with nothing vacated, computed from
    the fan into ``obj`` alone (no corridor of another object is swept): the sampler
    rejects trivial draws with it before sweeping the whole scene.
    """
    out = np.zeros(scene.num_robots, dtype=bool)
    if obj not in scene.present:
        return out
    # Its hits are the present objects'; only clear corridors need the forearm posed.
    fan = entry_fan.fan(scene, geometry, np.array([obj]), clear_only=True)
    for r in range(scene.num_robots):
        if (r, obj) not in scene.failed and in_reach(scene, r, geometry)[obj]:
            out[r] = bool(fan.clear(r, 0).any())
    return out


@scene_cache(maxsize=4096)
def _reach(scene: Scene, robot: int, geometry: ArmGeometry) -> tuple[np.ndarray, ...]:
    """(accessible, vacated spots reached through vacated spots only, the robot node's
    successors, the object-object hops or None), the robot's view as arrays."""
    present = scene.present_mask
    # The robot's view keeps its own node, the objects it can reach, and vacated spots.
    keep = in_reach(scene, robot, geometry) | ~present
    failed = np.zeros(scene.n_objects, dtype=bool)
    failed[[o for r, o in scene.failed if r == robot]] = True
    first = strict_robot_edges(scene, geometry)[robot] & keep & ~failed
    succ, reached, hops = first, np.zeros(scene.n_objects, dtype=bool), None
    if scene.removed:
        vacated = ~present
        hops = strict_adjacency(scene, geometry) & hop_table(scene, robot, geometry) & keep[:, None] & keep[None, :]
        # Walks go through vacated spots only; a hop into a present object ends in its grasp.
        hops &= ~present[None, :] | hop_grasp_clear(scene, robot, geometry)
        reached = frontier = first & vacated
        while frontier.any():
            frontier = hops[frontier].any(axis=0) & vacated & ~reached
            reached = reached | frontier
        succ = first | hops[reached].any(axis=0)
    out = (succ & present & ~failed, reached, first, hops)
    for a in out:
        if a is not None:
            a.flags.writeable = False  # shared through the cache
    return out


def _path_through(view: nx.DiGraph, scene: Scene, hops: list[int], *tail: np.ndarray) -> np.ndarray:
    """The polyline of node path ``hops`` (from the robot's node): its entry point,
    the spots it passes, then ``tail``."""
    entry = view.edges[hops[0], hops[1]]["entry"]
    return np.vstack([entry, scene.positions[hops[1:]], *tail])


def access_path(scene: Scene, robot: int, obj: int, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> np.ndarray | None:
    """Waypoints (K, 2) from the robot's entry point to ``obj`` through vacated spots.

    The shortest such path; the motion layer approaches along its last segment.
    None when ``obj`` is not accessible to ``robot``. Cached (the time model and the
    tgraph executor's conflict payload both ask for it): the array is read-only.
    """
    return _access_path(scene, robot, obj, geometry)


@scene_cache(maxsize=4096)
def _access_path(scene: Scene, robot: int, obj: int, geometry: ArmGeometry) -> np.ndarray | None:
    succ, vacated, first, hops = _reach(scene, robot, geometry)
    if not succ[obj]:
        return None
    hops_path = [robot_node(scene, robot), obj] if not vacated.any() else _shortest(scene, robot, obj, geometry)
    fan = sweeps(scene, geometry).fan
    entry = fan.entries[hops_path[1], strict_entry(scene, robot, hops_path[1], geometry)]
    path = np.vstack([entry, scene.positions[hops_path[1:]]])
    path.flags.writeable = False  # shared through the cache
    return path


def _shortest(scene: Scene, robot: int, obj: int, geometry: ArmGeometry) -> list[int]:
    """The node path of :func:`access_path`: networkx's Dijkstra by ``length`` over the
    robot's view restricted to the reached vacated spots and ``obj``, step for step.

    The view lists every node's successors by ascending index (it is built from the
    strict graph's edges in index order), so ties break as they did there.
    """
    _, vacated, first, hops = _reach(scene, robot, geometry)
    allowed = vacated.copy()
    allowed[obj] = True
    src = robot_node(scene, robot)
    swept, fan = sweeps(scene, geometry), sweeps(scene, geometry).fan
    pair_length = np.zeros((scene.n_objects, scene.n_objects))
    pair_length[swept.i, swept.j] = pair_length[swept.j, swept.i] = swept.length

    def neighbours(v: int):
        if v == src:
            nbrs = np.flatnonzero(first & allowed).tolist()
            return ((u, float(fan.back[u, strict_entry(scene, robot, u, geometry)])) for u in nbrs)
        return ((u, float(pair_length[v, u])) for u in np.flatnonzero(hops[v] & allowed).tolist())

    return shortest_path(src, obj, neighbours)


def approach_paths(scene: Scene, robot: int, obj: int, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> list[np.ndarray]:
    """Every clear approach into ``obj``, best first (empty if not accessible).

    Each is a (K, 2) polyline from an entry point in front of the opening to the
    object, through vacated spots only: the shortest access path, the other clear
    entry directions straight from the robot's node, and the paths through the other
    vacated spots the object can be approached from. They are ordered by how far the
    last hop turns the wrist from the base-to-object bearing (the arm copes worst with
    approaches far off it). The motion layer tries them in order, so a grasp that
    fails along one clear corridor can succeed along another.
    """
    path = access_path(scene, robot, obj, geometry)
    if path is None:
        return []
    view, reached = _vacated_component(scene, robot, geometry)
    src, target = robot_node(scene, robot), scene.positions[obj]
    candidates = [path]
    if view.has_edge(src, obj):  # every clear entry of the fan, not only the chosen one
        fan = sweeps(scene, geometry).fan  # swept once per scene for the T-graph
        ok = fan.clear(robot, obj)
        candidates += [np.vstack([e, target]) for e in fan.entries[obj][ok]]
    sub = view.subgraph(reached)
    for u in sorted(view.predecessors(obj)):
        if u != src and u in reached:
            candidates.append(_path_through(view, scene, nx.dijkstra_path(sub, src, u, weight="length"), target))
    paths: list[np.ndarray] = []
    for c in candidates:
        if not any(len(c) == len(p) and np.allclose(c, p) for p in paths):
            paths.append(np.asarray(c, dtype=float))
    base = np.asarray(scene.robots[robot], dtype=float)
    return sorted(paths, key=lambda p: _angle(target - p[-2], target - base))


def approach_points(scene: Scene, robot: int, obj: int, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> list[np.ndarray]:
    """The point each of :func:`approach_paths` comes into ``obj`` from, best first."""
    points: list[np.ndarray] = []
    for p in approach_paths(scene, robot, obj, geometry):
        if not any(np.allclose(p[-2], q) for q in points):
            points.append(p[-2])
    return points

"""The T-graph's state queries with networkx: the reference the compiled core is tested against.

Everything a state query answers, computed the way the package did before its core
worked on object sets (:mod:`dual_retrieval_env.tgraph.sets`): graphs built per
state and travelled with ``networkx``. Only the geometry (the sweeps, the entry fan,
the hop tables and grasps) comes from the package.

* :func:`sweeps`: every corridor of a state swept on the state itself with the numpy
  geometry of ``reference_geometry``, not derived from its geometry's compiled sweep
  (:func:`dual_retrieval_env.tgraph.graph.sweeps`);
* :func:`robot_view`: the strict T-graph as a robot travels it, a ``networkx.DiGraph``;
* :func:`accessible`, :func:`access_path`, :func:`approach_paths`: access by
  travelling the view (the approaches ranked as the package ranks them);
* :func:`blocked_graph` and :func:`blocker_order`: the minimum-blocker search as
  ``networkx.dijkstra_path`` over a built graph, with the edge rules as a weight
  function;
* :func:`strict_plan`, :func:`relocation_plan`, :func:`plans`: the replay and the
  strict fallback on top of them.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache

import networkx as nx
import numpy as np
import reference_geometry

from dual_retrieval_env.tgraph import corridor, graph
from dual_retrieval_env.tgraph.access import rank_approaches
from dual_retrieval_env.tgraph.corridor import DEFAULT_GEOMETRY, ArmGeometry, in_reach
from dual_retrieval_env.tgraph.hops import hop_grasp_clear, hop_ok
from dual_retrieval_env.world.scene import Scene

#: Cache sizes: the reference is slow, and the equivalence checks ask it many states.
_CACHE = 1 << 14


def sweeps(scene: Scene, geometry: ArmGeometry) -> graph.Sweeps:
    """:func:`~dual_retrieval_env.tgraph.graph.sweeps` computed from scratch on the state itself
    with the numpy geometry (``reference_geometry``), not cached."""
    fan = reference_geometry.fan(scene, geometry, np.arange(scene.n_objects))
    i, j = np.triu_indices(scene.n_objects, k=1)
    pos, r = scene.positions, scene.radii
    gz = geometry.grasp_height(scene.heights)
    p, q = pos[i], pos[j]
    reach = np.full(len(i), geometry.finger_reach)
    hits, walls = reference_geometry.arm_hits(
        scene, geometry, p, q, (i, j), np.maximum(r[i], r[j]), np.minimum(gz[i], gz[j]), reach, reach
    )
    return graph.Sweeps(i, j, np.linalg.norm(q - p, axis=1), hits, walls, fan)


@lru_cache(maxsize=_CACHE)
def robot_view(scene: Scene, robot: int, geometry: ArmGeometry) -> nx.DiGraph:
    """The T-graph as robot ``robot`` travels it: directed, outward from its node.

    Only its own robot node and the objects it can pick; a hop u -> v only where
    the wrist can hold the hop's direction (``hop_ok``) and, into a present object,
    where the forearm clears the grasp (``hop_grasp_clear``); no edge to an object
    whose motion failed for this robot.
    """
    g = graph.build(scene, geometry)
    reach = in_reach(scene, robot, geometry)
    src, n = graph.robot_node(scene, robot), scene.n_objects
    keep = [k for k in range(n) if reach[k] or k not in scene.present]
    failed = {o for r, o in scene.failed if r == robot}
    hop = hop_ok(scene, robot, geometry)
    held = hop_grasp_clear(scene, robot, geometry)
    present = scene.present_mask
    view = nx.DiGraph()
    view.add_nodes_from([src] + keep)
    for o in g.neighbors(src):
        if o in view and o not in failed:
            view.add_edge(src, o, **g.edges[src, o])
    sub = g.subgraph(keep)
    for a, b, data in sub.edges(data=True):
        if hop(a, b) and (held[a, b] or not present[b]):
            view.add_edge(a, b, **data)
        if hop(b, a) and (held[b, a] or not present[a]):
            view.add_edge(b, a, **data)
    return view


def vacated_component(scene: Scene, robot: int, geometry: ArmGeometry) -> tuple[nx.DiGraph, set[int]]:
    """The robot's view and the nodes it reaches through vacated spots only."""
    view = robot_view(scene, robot, geometry)
    src = graph.robot_node(scene, robot)
    free = nx.subgraph_view(view, filter_node=lambda k: k == src or k in scene.removed)
    return view, nx.descendants(free, src) | {src}


@lru_cache(maxsize=_CACHE)
def _accessible(scene: Scene, robot: int, geometry: ArmGeometry) -> frozenset[int]:
    view, reached = vacated_component(scene, robot, geometry)
    present = scene.present
    out = {k for u in reached for k in view.successors(u) if k in present}
    return frozenset(k for k in out if (robot, k) not in scene.failed)


def accessible(scene: Scene, robot: int, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> set[int]:
    """Present objects the robot can pick now, by travelling its view."""
    return set(_accessible(scene, robot, geometry))


def path_through(view: nx.DiGraph, scene: Scene, hops: list[int], *tail: np.ndarray) -> np.ndarray:
    """The polyline of node path ``hops``: its entry point, the spots it passes, then ``tail``."""
    entry = view.edges[hops[0], hops[1]]["entry"]
    return np.vstack([entry, scene.positions[hops[1:]], *tail])


def access_path(scene: Scene, robot: int, obj: int, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> np.ndarray | None:
    """The shortest path through vacated spots into ``obj`` (None if not accessible)."""
    if obj not in accessible(scene, robot, geometry):
        return None
    view, reached = vacated_component(scene, robot, geometry)
    hops = nx.dijkstra_path(view.subgraph(reached | {obj}), graph.robot_node(scene, robot), obj, weight="length")
    return path_through(view, scene, hops)


def approach_paths(scene: Scene, robot: int, obj: int, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> list[np.ndarray]:
    """Every clear approach into ``obj``, best first (empty if not accessible)."""
    path = access_path(scene, robot, obj, geometry)
    if path is None:
        return []
    view, reached = vacated_component(scene, robot, geometry)
    src, target = graph.robot_node(scene, robot), scene.positions[obj]
    candidates = [path]
    if view.has_edge(src, obj):
        fan = graph.sweeps(scene, geometry).fan
        ok = fan.clear(robot, obj)
        candidates += [np.vstack([e, target]) for e in fan.entries[obj][ok]]
    sub = view.subgraph(reached)
    for u in sorted(view.predecessors(obj)):
        if u != src and u in reached:
            candidates.append(path_through(view, scene, nx.dijkstra_path(sub, src, u, weight="length"), target))
    return rank_approaches(candidates, target, np.asarray(scene.robots[robot], dtype=float))


@lru_cache(maxsize=256)
def blocked_graph(scene: Scene, geometry: ArmGeometry) -> nx.Graph:
    """Every wall-clear edge with its ``blockers``; robot edges with every entry ``options``.

    One graph per geometry (every object present). An object-object edge carries its
    ``length`` and ``blockers``; a robot edge every usable entry direction as an
    option ``(blockers, entry, length, yaw deviation, fan index)``, fewest blockers
    first, then closest to the bearing.
    """
    base = graph.geometry_of(scene)
    swept = graph.sweeps(base, geometry)
    net = nx.Graph()
    net.add_nodes_from(range(base.n_objects + base.num_robots))  # objects, then robots
    ok = np.flatnonzero(swept.walls)
    for u, v, length, hits in zip(
        swept.i[ok].tolist(), swept.j[ok].tolist(), swept.length[ok].tolist(), swept.hits[ok]
    ):
        net.add_edge(u, v, length=length, blockers=tuple(np.flatnonzero(hits).tolist()))
    fan, objs = swept.fan, np.arange(base.n_objects)
    for r in range(base.num_robots):
        hits = fan.robot_hits(r)
        dev = corridor.yaw_dev(base, r, fan.angles, objs)
        usable = fan.by_robot[r] & fan.walls
        key = np.where(usable, hits.sum(axis=-1) * 10.0 + dev, np.inf)  # dev < pi, so counts come first
        for o in np.flatnonzero(usable.any(axis=1)).tolist():
            options = tuple(
                (
                    tuple(np.flatnonzero(hits[o, k]).tolist()),
                    fan.entries[o, k],
                    float(fan.back[o, k]),
                    float(dev[o, k]),
                    k,
                )
                for k in np.argsort(key[o], kind="stable").tolist()
                if usable[o, k]
            )
            net.add_edge(o, graph.robot_node(base, r), options=options)
    return net


class Search:
    """The edge rules of one minimum-blocker search, robot ``robot`` to ``goal``, as a
    networkx weight function over :func:`blocked_graph`; ``gone`` objects count as relocated."""

    def __init__(self, scene: Scene, robot: int, geometry: ArmGeometry, goal: int, gone: frozenset[int]) -> None:
        self.scene, self.goal, self.robot = scene, goal, robot
        self.n, self.src = scene.n_objects, graph.robot_node(scene, robot)
        present = scene.present_mask.copy()
        present[sorted(gone)] = False
        self.present = present
        self.cost = present.astype(float)
        self.own = present & in_reach(scene, robot, geometry)
        self.removable = present & np.any([in_reach(scene, r, geometry) for r in range(scene.num_robots)], axis=0)
        if scene.failed:
            for k in range(self.n):
                if all((r, k) in scene.failed for r in range(scene.num_robots)):
                    self.removable[k] = self.own[k] = False
        self.failed = {o for r, o in scene.failed if r == robot}
        self.in_state = scene.present_mask
        self.net, self.hop_ok = blocked_graph(scene, geometry), hop_ok(scene, robot, geometry)
        self._entries: dict[int, tuple[list[int], np.ndarray, float] | None] = {}

    def clearable(self, blockers: tuple[int, ...]) -> list[int] | None:
        """The blockers still present, or None if the corridor cannot be cleared."""
        left = [k for k in blockers if self.present[k]]
        if not all(self.removable[k] for k in left):
            return None
        if self.goal in left or self.scene.target in left:
            return None
        return left

    def entry_option(self, obj: int) -> tuple[list[int], np.ndarray, float] | None:
        """The graph's ``min`` over the robot edge's options, by (blockers left, yaw
        deviation, the state's blockers, fan index); memoised per object."""
        if obj not in self._entries:
            present, state = self.present, self.in_state

            def key(t: tuple) -> tuple:
                return (sum(present[k] for k in t[0]), t[3], sum(state[k] for k in t[0]), t[4])

            found, entry, length, _, _ = min(self.net.edges[self.src, obj]["options"], key=key)
            left = self.clearable(found)
            self._entries[obj] = None if left is None else (left, entry, length)
        return self._entries[obj]

    def weight(self, u: int, v: int, data: dict) -> float | None:
        """The hop u -> v's cost, or None where the search may not go."""
        n, src = self.n, self.src
        if u < n and v < n and not self.hop_ok(u, v):
            return None
        ends = (u, v)
        if any(k >= n and k != src for k in ends):  # another robot's node
            return None
        if any(k < n and self.present[k] and not self.own[k] for k in ends):
            return None
        if src in ends:
            obj = v if u == src else u
            option = None if obj in self.failed else self.entry_option(obj)
            if option is None:
                return None
            left, _, length = option
            return length + graph.OBJECT_COST * (0.5 * self.cost[obj] + len(left))
        left = self.clearable(data["blockers"])
        if left is None:
            return None
        return data["length"] + graph.OBJECT_COST * (0.5 * (self.cost[u] + self.cost[v]) + len(left))

    def order(self, path: list[int], blockers: Callable[[int, int], tuple[int, ...]]) -> list[int]:
        """The objects ``path`` touches, in the order met, its own present nodes included."""
        positions = self.scene.positions
        order: list[int] = []
        for a, b in zip(path, path[1:]):
            if a == self.src:
                left, start, _ = self.entry_option(b)
            else:
                left, start = self.clearable(blockers(a, b)), positions[a]
            end = positions[b]
            along = sorted(left, key=lambda k: float((positions[k] - start) @ (end - start)))
            for k in along + ([b] if self.present[b] else []):
                if k not in order:
                    order.append(k)
        return order


@lru_cache(maxsize=_CACHE)
def _blocker_order(scene: Scene, robot: int, geometry: ArmGeometry, goal: int, gone: frozenset[int]) -> tuple[int, ...]:
    search = Search(scene, robot, geometry, goal, gone)
    try:
        path = nx.dijkstra_path(search.net, search.src, goal, weight=search.weight)
    except nx.NetworkXNoPath:
        return ()
    return tuple(search.order(path, lambda a, b: search.net.edges[a, b]["blockers"]))


def blocker_order(
    scene: Scene, robot: int, geometry: ArmGeometry, goal: int | None = None, gone: frozenset[int] = frozenset()
) -> list[int]:
    """Objects a minimum-blocker path to ``goal`` (default: the target) touches, in the
    order met, ``goal`` last ([] if there is no such path)."""
    return list(_blocker_order(scene, robot, geometry, scene.target if goal is None else goal, frozenset(gone)))


def strict_plan(scene: Scene, robot: int, geometry: ArmGeometry) -> list[int]:
    """The path through the fewest present objects with every hop clear ([] if none)."""
    view = robot_view(scene, robot, geometry)
    if scene.target not in view:
        return []
    try:
        path = nx.dijkstra_path(view, graph.robot_node(scene, robot), scene.target, weight="weight")
    except nx.NetworkXNoPath:
        return []
    present = scene.present
    return [k for k in path[1:] if k in present]


def replay(scene: Scene, robot: int, order: list[int], geometry: ArmGeometry) -> list[int] | None:
    """Replay ``order`` by accessibility; the executable plan, or None if it gets stuck."""
    plan, remaining, state = [], list(order), scene
    limit = 2 * len(order) + 2
    while state.target_present:
        if len(plan) >= limit:
            return None
        acc = set().union(*(accessible(state, r, geometry) for r in range(state.num_robots)))
        nxt = next((k for k in remaining if k in acc), None)
        if nxt is None:
            retried = state.clear_failed()
            best: tuple[int, int, list[int]] | None = None
            for a in sorted(acc):
                o = blocker_order(retried, robot, geometry, gone=frozenset({a}))
                if o and (best is None or len(o) < best[0]):
                    best = (len(o), a, o)
                    if len(o) == 1:
                        break
            if best is None:
                return None
            _, nxt, remaining = best
            remaining = list(remaining)
        else:
            remaining.remove(nxt)
        plan.append(nxt)
        state = state.after_relocation(nxt)
    return plan


@lru_cache(maxsize=_CACHE)
def _relocation_plan(scene: Scene, robot: int, geometry: ArmGeometry) -> tuple[int, ...]:
    if not scene.target_present:
        return ()
    order = blocker_order(scene, robot, geometry)
    plan = replay(scene, robot, order, geometry) if order else None
    return tuple(strict_plan(scene, robot, geometry) if plan is None else plan)


def relocation_plan(scene: Scene, robot: int, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> list[int]:
    """The robot's relocation plan O_R: the minimum-blocker path replayed, else the strict path."""
    return list(_relocation_plan(scene, robot, geometry))


def plans(scene: Scene, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> list[list[int]]:
    """Every robot's relocation plan, robot 0 first."""
    return [relocation_plan(scene, r, geometry) for r in range(scene.num_robots)]


def clear_caches() -> None:
    """Forget the reference's own caches."""
    for fn in (robot_view, _accessible, blocked_graph, _blocker_order, _relocation_plan):
        fn.cache_clear()

"""The T-graph computations the fast paths replaced: the references they are tested against.

* :func:`sweeps`: every corridor of a state swept on the state itself, not derived
  from its geometry's sweep (:func:`dual_retrieval_env.tgraph.graph.sweeps`);
* :func:`accessible`: access by travelling the robot's view with networkx
  (:func:`dual_retrieval_env.tgraph.access.accessible` works on edge arrays);
* :func:`blocked_graph` and :func:`blocker_order`: the minimum-blocker search as
  ``networkx.dijkstra_path`` over a built graph, with the edge rules as a weight
  function (:func:`dual_retrieval_env.tgraph.blockers.blocker_order` walks the same
  graph as arrays).
"""

from __future__ import annotations

import networkx as nx
import numpy as np

from dual_retrieval_env.tgraph import access, blockers, corridor, entry_fan, graph
from dual_retrieval_env.tgraph.corridor import DEFAULT_GEOMETRY, ArmGeometry
from dual_retrieval_env.tgraph.hops import hop_ok
from dual_retrieval_env.world.memo import scene_cache
from dual_retrieval_env.world.scene import Scene


def sweeps(scene: Scene, geometry: ArmGeometry) -> graph.Sweeps:
    """:func:`~dual_retrieval_env.tgraph.graph.sweeps` computed from scratch on the state itself (not cached)."""
    fan = entry_fan.fan(scene, geometry, np.arange(scene.n_objects))
    return graph.Sweeps(*graph._pair_sweep(scene, geometry), fan)


def accessible(scene: Scene, robot: int, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> set[int]:
    """:func:`~dual_retrieval_env.tgraph.access.accessible` by travelling the robot's view (networkx)."""
    view, reached = access._vacated_component(scene, robot, geometry)
    present = scene.present
    out = {k for u in reached for k in view.successors(u) if k in present}
    return {k for k in out if (robot, k) not in scene.failed}


def blocked_graph(scene: Scene, geometry: ArmGeometry) -> nx.Graph:
    """Every wall-clear edge with its ``blockers``; robot edges with every entry ``options`` (cached).

    One graph per geometry (every object present). An object-object edge carries its
    ``length`` and ``blockers``; a robot edge every usable entry direction as an
    option ``(blockers, entry, length, yaw deviation, fan index)``, fewest blockers
    first, then closest to the bearing.
    """
    return _blocked_graph(graph.geometry_of(scene), geometry)


@scene_cache(maxsize=256)
def _blocked_graph(base: Scene, geometry: ArmGeometry) -> nx.Graph:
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


class _Search(blockers._BlockerSearch):
    """The search's edge rules as a networkx weight function over :func:`blocked_graph`."""

    def __init__(
        self, scene: Scene, robot: int, geometry: ArmGeometry, goal: int, gone: frozenset[int], net: nx.Graph
    ) -> None:
        super().__init__(scene, robot, geometry, goal, gone)
        self.net, self.hop_ok = net, hop_ok(scene, robot, geometry)
        self._entries: dict[int, tuple[list[int], np.ndarray, float] | None] = {}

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
        # networkx calls weight(current, neighbour): the hop is travelled u -> v.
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


def blocker_order(
    scene: Scene, robot: int, geometry: ArmGeometry, goal: int | None = None, gone: frozenset[int] = frozenset()
) -> list[int]:
    """:func:`~dual_retrieval_env.tgraph.blockers.blocker_order` through ``networkx.dijkstra_path``."""
    goal = scene.target if goal is None else goal
    net = blocked_graph(scene, geometry)
    search = _Search(scene, robot, geometry, goal, gone, net)
    try:
        path = nx.dijkstra_path(net, search.src, goal, weight=search.weight)
    except nx.NetworkXNoPath:
        return []
    return search.order(path, lambda a, b: net.edges[a, b]["blockers"])

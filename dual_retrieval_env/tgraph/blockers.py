"""Relocation plans: the minimum-blocker search, its replay, and the strict fallback.

A robot's relocation plan O_R is the path from its node to the target whose corridors
touch the fewest present objects (:class:`_BlockerSearch` over the blocked graph of
:mod:`dual_retrieval_env.tgraph.graph`), replayed against the access rule so that the
team can execute it (:func:`_replay`); when the replay gets stuck, the strict path
(every hop clear, :func:`strict_plan`) is the plan. The package docs explain why.
"""

from __future__ import annotations

import networkx as nx
import numpy as np

from dual_retrieval_env.corridor import DEFAULT_GEOMETRY, ArmGeometry, in_reach
from dual_retrieval_env.memo import scene_cache
from dual_retrieval_env.scene import Scene
from dual_retrieval_env.tgraph.access import accessible
from dual_retrieval_env.tgraph.graph import OBJECT_COST, blocked_graph, hop_ok, robot_node, robot_view

__all__ = ["blocker_order", "plans", "relocation_plan", "strict_plan"]


def strict_plan(scene: Scene, robot: int, geometry: ArmGeometry) -> list[int]:
    """The path through the fewest present objects with every hop clear ([] if none)."""
    view = robot_view(scene, robot, geometry)
    if scene.target not in view:
        return []
    try:
        path = nx.dijkstra_path(view, robot_node(scene, robot), scene.target, weight="weight")
    except nx.NetworkXNoPath:
        return []
    present = scene.present
    return [k for k in path[1:] if k in present]


class _BlockerSearch:
    """The edge rules of one minimum-blocker search: robot ``robot`` to ``goal``.

    ``gone`` objects count as relocated (see :func:`blocker_order`).
    """

    def __init__(self, scene: Scene, robot: int, geometry: ArmGeometry, goal: int, gone: frozenset[int]) -> None:
        self.scene, self.goal = scene, goal
        self.n, self.src = scene.n_objects, robot_node(scene, robot)
        present = scene.present_mask.copy()
        present[sorted(gone)] = False
        self.present = present
        self.cost = present.astype(float)  # numpy bools would add as logical or
        # The path's own nodes are the robot's to pick; any robot may clear a blocker.
        self.own = present & in_reach(scene, robot, geometry)
        self.removable = present & np.any([in_reach(scene, r, geometry) for r in range(scene.num_robots)], axis=0)
        # An object whose motion failed for every robot stays put until failures are
        # retried, so the path must go around it rather than through it.
        for k in range(self.n):
            if all((r, k) in scene.failed for r in range(scene.num_robots)):
                self.removable[k] = self.own[k] = False
        self.failed = {o for r, o in scene.failed if r == robot}
        self.hop_ok = hop_ok(scene, robot, geometry)
        self.in_state = scene.present_mask  # present in the scene itself (``gone`` still in)
        self._entries: dict[int, tuple[list[int], np.ndarray, float] | None] = {}

    def clearable(self, blockers: tuple[int, ...]) -> list[int] | None:
        """The blockers still present, or None if the corridor cannot be cleared."""
        left = [k for k in blockers if self.present[k]]
        if not all(self.removable[k] for k in left):
            return None  # nobody can clear this corridor
        if self.goal in left or self.scene.target in left:
            return None  # the goal comes last, and the target leaves the shelf last
        return left

    def entry_option(self, obj: int, data: dict) -> tuple[list[int], np.ndarray, float] | None:
        """The robot edge's entry with the fewest blockers left, then the closest to
        the bearing: (blockers left, entry, length), or None if it cannot be cleared
        (as the edge of the scene without ``gone`` would be). Memoised per object.

        The graph is the geometry's (:func:`blocked_graph`), whose options are listed
        by the blockers of every object; a graph of this state would list them by the
        state's blockers, then by fan index, and ``min`` keeps the first of equals, so
        ties go by the state's blocker count, then the fan index, as they did there.
        """
        if obj not in self._entries:
            present, state = self.present, self.in_state

            def key(t: tuple) -> tuple:
                return (sum(present[k] for k in t[0]), t[3], sum(state[k] for k in t[0]), t[4])

            blockers, entry, length, _, _ = min(data["options"], key=key)
            left = self.clearable(blockers)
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
            option = None if obj in self.failed else self.entry_option(obj, data)
            if option is None:
                return None
            left, _, length = option
            return length + OBJECT_COST * (0.5 * self.cost[obj] + len(left))
        left = self.clearable(data["blockers"])
        if left is None:
            return None
        return data["length"] + OBJECT_COST * (0.5 * (self.cost[u] + self.cost[v]) + len(left))

    def order(self, graph: nx.Graph, path: list[int]) -> list[int]:
        """The objects ``path`` touches, in the order met, its own present nodes included."""
        positions = self.scene.positions
        order: list[int] = []
        for a, b in zip(path, path[1:]):
            data = graph.edges[a, b]
            if a == self.src:
                left, start, _ = self.entry_option(b, data)
            else:
                left, start = self.clearable(data["blockers"]), positions[a]
            end = positions[b]
            # Along the hop from a to b, nearest a first.
            along = sorted(left, key=lambda k: float((positions[k] - start) @ (end - start)))
            for k in along + ([b] if self.present[b] else []):
                if k not in order:
                    order.append(k)
        return order


def blocker_order(
    scene: Scene, robot: int, geometry: ArmGeometry, goal: int | None = None, gone: frozenset[int] = frozenset()
) -> list[int]:
    """Objects a minimum-blocker path to ``goal`` (default: the target) touches, in the
    order met, ``goal`` last ([] if there is no such path).

    ``gone`` objects are treated as relocated without building the graph of that
    scene: removing an object only zeroes its node cost and drops it from the
    blocker sets (edges and their walls do not change), and every entry direction
    of a robot edge is kept, so the answer is the same as for the scene without them.
    """
    goal = scene.target if goal is None else goal
    graph = blocked_graph(scene, geometry)
    search = _BlockerSearch(scene, robot, geometry, goal, gone)
    try:
        path = nx.dijkstra_path(graph, search.src, goal, weight=search.weight)
    except nx.NetworkXNoPath:
        return []
    return search.order(graph, path)


def _replay(scene: Scene, robot: int, order: list[int], geometry: ArmGeometry) -> list[int] | None:
    """Replay ``order`` by accessibility; the executable plan, or None if it gets stuck.

    At every turn the team takes the first remaining object some robot can pick.
    When none can be picked (a blocker beside the path needs its own corridor, which
    may meet objects the path's corridors did not), it looks one step ahead: it takes
    the accessible object after whose removal the minimum-blocker path to the target
    is shortest (ties to the lowest index), and follows that path. A plan longer than
    twice the first estimate plus two counts as stuck.
    """
    plan, remaining, state = [], list(order), scene
    limit = 2 * len(order) + 2
    while state.target_present:
        if len(plan) >= limit:
            return None
        acc = set().union(*(accessible(state, r, geometry) for r in range(state.num_robots)))
        nxt = next((k for k in remaining if k in acc), None)
        if nxt is None:
            # Scored on the state after the relocation, failed pairs retried as the env does.
            retried = state.clear_failed()
            options = [
                (len(o), a, o)
                for a in sorted(acc)
                if (o := blocker_order(retried, robot, geometry, gone=frozenset({a})))
            ]
            if not options:
                return None
            _, nxt, remaining = min(options, key=lambda t: t[:2])
            remaining = list(remaining)
        else:
            remaining.remove(nxt)
        plan.append(nxt)
        state = state.after_relocation(nxt)  # the env's rule: failed pairs are retried
    return plan


def relocation_plan(scene: Scene, robot: int, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> list[int]:
    """The robot's relocation plan O_R: present objects to relocate, target last.

    The minimum-blocker path's objects replayed by accessibility, else the strict
    T-graph path (package docs). Every object of the plan is accessible to some robot
    once the earlier ones are gone.

    Returns:
        Object indices in relocation order, ending with the target; ``[]`` when the
        target is already out or the robot has no executable plan.
    """
    return list(_relocation_plan_cached(scene, robot, geometry))


@scene_cache(maxsize=2048)
def _relocation_plan_cached(scene: Scene, robot: int, geometry: ArmGeometry) -> tuple[int, ...]:
    # The env, the sampler and every policy ask for the same states' plans.
    if not scene.target_present:
        return ()
    order = blocker_order(scene, robot, geometry)
    plan = _replay(scene, robot, order, geometry) if order else None
    return tuple(strict_plan(scene, robot, geometry) if plan is None else plan)


def plans(scene: Scene, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> list[list[int]]:
    """Every robot's relocation plan, robot 0 first."""
    return [relocation_plan(scene, r, geometry) for r in range(scene.num_robots)]

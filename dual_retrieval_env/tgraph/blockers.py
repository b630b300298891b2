"""Relocation plans: the minimum-blocker search, its replay, and the strict fallback.

A robot's relocation plan O_R is the path from its node to the target whose corridors
touch the fewest present objects (:class:`_BlockerSearch` over the blocked graph of
:mod:`dual_retrieval_env.tgraph.graph`), replayed against the access rule so that the
team can execute it (:func:`_replay`); when the replay gets stuck, the strict path
(every hop clear, :func:`strict_plan`) is the plan. The package docs explain why.
"""

from __future__ import annotations

from collections.abc import Callable

import networkx as nx
import numpy as np

from dual_retrieval_env.tgraph.access import accessible
from dual_retrieval_env.tgraph.corridor import DEFAULT_GEOMETRY, ArmGeometry, in_reach
from dual_retrieval_env.tgraph.dijkstra import shortest_path
from dual_retrieval_env.tgraph.graph import OBJECT_COST, geometry_of, robot_node, sweeps, yaw_devs
from dual_retrieval_env.tgraph.hops import hop_table, robot_view
from dual_retrieval_env.world.memo import scene_cache
from dual_retrieval_env.world.scene import Scene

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
        self.scene, self.goal, self.robot, self.geometry = scene, goal, robot, geometry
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
        if scene.failed:  # (most states have none)
            for k in range(self.n):
                if all((r, k) in scene.failed for r in range(scene.num_robots)):
                    self.removable[k] = self.own[k] = False
        self.failed = {o for r, o in scene.failed if r == robot}
        self.hop_table = hop_table(scene, robot, geometry)
        self.stuck = present & ~self.own  # present objects the robot may not pass through
        self.in_state = scene.present_mask  # present in the scene itself (``gone`` still in)
        self._choices: list[tuple[list[int], np.ndarray, float] | None] | None = None  # entry_option's, memoised

    def clearable(self, blockers: tuple[int, ...]) -> list[int] | None:
        """The blockers still present, or None if the corridor cannot be cleared."""
        left = [k for k in blockers if self.present[k]]
        if not all(self.removable[k] for k in left):
            return None  # nobody can clear this corridor
        if self.goal in left or self.scene.target in left:
            return None  # the goal comes last, and the target leaves the shelf last
        return left

    def entry_option(self, obj: int) -> tuple[list[int], np.ndarray, float] | None:
        """The robot edge's entry with the fewest blockers left, then the closest to
        the bearing: (blockers left, entry, length), or None if it cannot be cleared
        (as the edge of the scene without ``gone`` would be).

        The lexicographic minimum over the usable directions of (blockers left, yaw
        deviation, the state's blockers, fan index): the order in which a graph of
        this state would list the entries, so ties go as they would there. Computed
        for every object at once, one key at a time over the whole (objects,
        directions) array, once per search.
        """
        return self._entry_choices()[obj]

    def _entry_choices(self) -> list[tuple[list[int], np.ndarray, float] | None]:
        """:meth:`entry_option` of every object (computed once per search)."""
        if self._choices is not None:
            return self._choices
        base = geometry_of(self.scene)
        fan = sweeps(base, self.geometry).fan
        ok = fan.by_robot[self.robot] & fan.walls
        hits = fan.robot_hits(self.robot)
        best = ok.copy()
        for key in (
            (hits & self.present).sum(axis=-1),
            yaw_devs(base, self.robot, self.geometry),
            (hits & self.in_state).sum(axis=-1),
        ):
            masked = np.where(best, key, np.inf)
            best &= masked == masked.min(axis=1, keepdims=True)
        k = best.argmax(axis=1)  # the first of the remaining ties: the lowest fan index
        objs = np.arange(self.n)
        left = hits[objs, k] & self.present
        bad = (left & ~self.removable).any(axis=1) | left[:, self.goal] | left[:, self.scene.target]
        usable = (~bad & ok.any(axis=1)).tolist()
        blockers: list[list[int]] = [[] for _ in range(self.n)]
        for o, b in zip(*(a.tolist() for a in np.nonzero(left))):  # row by row, ascending: flatnonzero's order
            blockers[o].append(b)
        entries, back = fan.entries[objs, k], fan.back[objs, k].tolist()
        self._choices = [(blockers[o], entries[o], back[o]) if usable[o] else None for o in range(self.n)]
        return self._choices

    def shortest(self, adjacency: tuple) -> list[int] | None:
        """The cheapest path from the robot's node to the goal, or None.

        A hop costs its length plus ``OBJECT_COST`` per object: half of each present
        end's, one per blocker left (:meth:`clearable`); the search takes no hop to or
        from another robot's node or a present object the robot may not pass
        (``stuck``), none whose corridor cannot be cleared, no robot edge into an object
        whose motion failed for this robot, and no object-object hop whose direction
        the wrist cannot hold (``hop_table``). ``networkx``'s Dijkstra step
        for step (the same heap entries, the same adjacency order, a node's
        predecessor replaced only by a strictly shorter path; the tests compare it with
        ``networkx.dijkstra_path`` over the graph), with the object-object weights of
        every pair computed at once.
        """
        succ, a, b, length, hits, _ = adjacency
        src, goal = self.src, self.goal
        left = hits & self.present
        bad = (left & ~self.removable).any(axis=1) | left[:, goal] | left[:, self.scene.target]
        bad |= self.stuck[a] | self.stuck[b]
        # The same float operations as one hop's cost at a time, element by element.
        weights = (length + OBJECT_COST * (0.5 * (self.cost[a] + self.cost[b]) + left.sum(axis=1))).tolist()
        bad_l, hop = bad.tolist(), self.hop_table.tolist()
        entry = self._robot_hops()

        def neighbours(v: int):
            for u, e in succ[v]:
                if e >= 0:  # an object-object hop
                    if bad_l[e] or not hop[v][u]:
                        continue
                    cost = weights[e]
                elif v == src:  # a robot edge: out of its own node only, into u
                    if (cost := entry[u]) is None:
                        continue
                elif u != src or (cost := entry[v]) is None:  # back into its node, or another robot's
                    continue
                yield u, cost

        return shortest_path(src, goal, neighbours)

    def _robot_hops(self) -> list[float | None]:
        """Per object, the cost of the hop between it and the robot's node (None where
        the search may not take it), as Python floats."""
        choices = self._entry_choices()
        stuck = self.stuck.tolist()
        out: list[float | None] = []
        for obj, option in enumerate(choices):
            if option is None or stuck[obj] or obj in self.failed:
                out.append(None)
            else:
                out.append(option[2] + OBJECT_COST * (0.5 * float(self.cost[obj]) + len(option[0])))
        return out

    def order(self, path: list[int], blockers: Callable[[int, int], tuple[int, ...]]) -> list[int]:
        """The objects ``path`` touches, in the order met, its own present nodes included.

        ``blockers(a, b)``: what the corridor of the object-object hop a-b sweeps
        through, every object present.
        """
        positions = self.scene.positions
        order: list[int] = []
        for a, b in zip(path, path[1:]):
            if a == self.src:
                left, start, _ = self.entry_option(b)
            else:
                left, start = self.clearable(blockers(a, b)), positions[a]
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
    return list(_blocker_order(scene, robot, geometry, scene.target if goal is None else goal, gone))


@scene_cache(maxsize=4096)
def _blocker_order(scene: Scene, robot: int, geometry: ArmGeometry, goal: int, gone: frozenset[int]) -> tuple[int, ...]:
    # Replays of different states meet the same stuck states and ask the same lookahead.
    search = _BlockerSearch(scene, robot, geometry, goal, gone)
    adjacency = _adjacency(geometry_of(scene), geometry)
    path = search.shortest(adjacency)
    if path is None:
        return ()
    _, _, _, _, hits, row = adjacency
    return tuple(search.order(path, lambda a, b: tuple(np.flatnonzero(hits[row[a, b]]).tolist())))


@scene_cache(maxsize=256)
def _adjacency(base: Scene, geometry: ArmGeometry) -> tuple:
    """The blocked graph as the search walks it, without building it.

    One graph per geometry, shared by all its states (every object present): its
    edges and their walls do not depend on the state, and a state's blockers are the
    ones still present, so the search filters them by presence. Per node,
    ``(neighbour, pair row)`` (row -1 for a robot edge) in the order a networkx graph
    of it lists its adjacency (``tests/reference_tgraph.py`` builds one), so ties
    break as in networkx's Dijkstra: the wall-clear object pairs in index order, then
    each robot's edges in object order, so every node lists its object neighbours by
    ascending index, then the robot nodes. Also, per wall-clear pair row, its ends,
    length and blockers (every object present), and the (N, N) row of each pair.
    """
    swept = sweeps(base, geometry)
    ok = np.flatnonzero(swept.walls)
    a, b = swept.i[ok], swept.j[ok]
    n = base.n_objects
    succ: list[list[tuple[int, int]]] = [[] for _ in range(n + base.num_robots)]
    row = np.full((n, n), -1)
    for e, (u, v) in enumerate(zip(a.tolist(), b.tolist())):
        succ[u].append((v, e))
        succ[v].append((u, e))
        row[u, v] = row[v, u] = e
    fan = swept.fan
    for r in range(base.num_robots):
        for o in np.flatnonzero((fan.by_robot[r] & fan.walls).any(axis=1)).tolist():
            succ[o].append((n + r, -1))
            succ[n + r].append((o, -1))
    return succ, a, b, swept.length[ok], swept.hits[ok], row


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
            best: tuple[int, int, list[int]] | None = None  # (length, object, path): the lowest index of the shortest
            for a in sorted(acc):
                o = blocker_order(retried, robot, geometry, gone=frozenset({a}))
                if o and (best is None or len(o) < best[0]):
                    best = (len(o), a, o)
                    if len(o) == 1:
                        break  # the target alone: no later object can do better, and ties go to the lower index
            if best is None:
                return None
            _, nxt, remaining = best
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

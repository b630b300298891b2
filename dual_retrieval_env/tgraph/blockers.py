"""Relocation plans: the minimum-blocker search, its replay, and the strict fallback.

A robot's relocation plan O_R is the path from its node to the target whose corridors
touch the fewest present objects (:func:`search_order` over the blocked graph: every
wall-clear corridor with the objects it sweeps through), replayed against the access
rule so that the team can execute it (:func:`_replay`); when the replay gets stuck,
the strict path (every hop clear, :func:`strict_plan`) is the plan. The package docs
explain why.

Everything runs on object sets (:mod:`~dual_retrieval_env.tgraph.tables`): a search's
graph is one kernel call (:func:`~dual_retrieval_env.tgraph.kernels.search_costs`), its
path another, and the replay steps from state to state as sets, never building a
scene, asking :func:`~dual_retrieval_env.tgraph.access.state_access` for each. Answers
are memoised per geometry: replays of different states meet the same stuck states
and ask the same lookahead. ``tests/reference_tgraph.py`` runs the same rules over
networkx graphs, and the tests compare the two on random states.
"""

from __future__ import annotations

from dual_retrieval_env.tgraph import sets, tables
from dual_retrieval_env.tgraph.access import state_access, strict_entries
from dual_retrieval_env.tgraph.corridor import DEFAULT_GEOMETRY, ArmGeometry
from dual_retrieval_env.tgraph.graph import OBJECT_COST
from dual_retrieval_env.tgraph.tables import State, Tables
from dual_retrieval_env.world.scene import Scene

__all__ = ["blocker_order", "plans", "relocation_plan", "search_order", "strict_plan"]


def search_order(t: Tables, robot: int, state: State, goal: int, gone: int = 0) -> tuple[int, ...]:
    """Objects a minimum-blocker path from the robot's node to ``goal`` touches, in the
    order met, ``goal`` last (``()`` if there is no such path); memoised.

    The path's cost counts its present nodes and the present objects its corridors
    sweep through (``OBJECT_COST`` each), then its length. ``gone`` objects count as
    relocated: removing an object only zeroes its node cost and drops it from the
    blocker sets (edges and their walls do not change), and every entry direction of
    a robot edge is kept, so the answer is the same as for the state without them.

    The search takes no hop through a present object the robot may not pass (out of
    its reach, or failed for every robot), none whose corridor meets an object nobody
    can clear, the goal or the target, no robot edge into an object whose motion failed
    for this robot, and no object-object hop whose direction the wrist cannot hold. A
    robot edge takes the entry direction with the fewest blockers left, then the
    closest to the bearing, then the fewest of the state's blockers, then the first.
    Blockers are listed along each hop, nearest its start first.
    """
    everyone = state.everyone_failed
    key = (robot, state.present, state.failed[robot], everyone, goal, gone)
    memo = t.memo("search")
    out = memo.get(key)
    if out is None:
        out = memo[key] = _search(t, robot, state, everyone, goal, gone)
    return out


def _search(t: Tables, robot: int, state: State, everyone: int, goal: int, gone: int) -> tuple[int, ...]:
    rt, k = t.robots[robot], tables.state_kernels()
    present = state.present & ~gone
    own, removable = present & rt.reach & ~everyone, present & t.reach_any & ~everyone
    words = t.words
    costs, entries = k.search_costs(
        t.n,
        t.num_robots,
        robot,
        goal,
        t.target,
        words(present),
        words(state.present),
        words(removable),
        words(present & ~own),
        words(state.failed[robot]),
        rt.usable,
        rt.hits,
        rt.dev,
        t.back,
        t.pair_a,
        t.pair_b,
        t.pair_blk,
        t.pair_len,
        rt.hop,
        OBJECT_COST,
    )
    src = t.n + robot
    path = k.shortest(costs, src, goal).tolist()
    positions, order = t.positions, []
    for a, b in zip(path, path[1:]):
        if a == src:
            e = int(entries[b])
            left, start = t.entry_blockers(robot, b, e) & present, t.entries[b, e]
        else:
            left, start = t.pair_blockers(a, b) & present, positions[a]
        end = positions[b]
        # Along the hop from a to b, nearest a first.
        along = sorted(sets.members(left), key=lambda m: float((positions[m] - start) @ (end - start)))
        for m in along + ([b] if present >> b & 1 else []):
            if m not in order:
                order.append(m)
    return tuple(order)


def blocker_order(
    scene: Scene, robot: int, geometry: ArmGeometry, goal: int | None = None, gone: frozenset[int] = frozenset()
) -> list[int]:
    """:func:`search_order` of a scene: to ``goal`` (default: the target), ``gone`` objects relocated."""
    t = tables.of(scene, geometry)
    goal = scene.target if goal is None else goal
    return list(search_order(t, robot, t.state(scene), goal, sets.from_indices(gone)))


def _strict(t: Tables, robot: int, state: State) -> list[int]:
    """The path through the fewest present objects with every hop clear ([] if none)."""
    rt = t.robots[robot]
    if state.present >> t.target & 1 and not rt.reach >> t.target & 1:
        return []  # the target is not in the robot's view
    a = state_access(t, robot, state.present, state.failed[robot])
    k = tables.state_kernels()
    costs = k.view_costs(
        t.n,
        t.num_robots,
        robot,
        t.words(state.present),
        rt.reach_words,
        t.words(a.first),
        strict_entries(t, robot, state.present),
        t.back,
        t.pair_row,
        t.pair_blk,
        t.pair_len,
        rt.hop,
        rt.grasp,
        OBJECT_COST,
    )
    path = k.shortest(costs, t.n + robot, t.target).tolist()
    return [m for m in path[1:] if state.present >> m & 1]


def strict_plan(scene: Scene, robot: int, geometry: ArmGeometry) -> list[int]:
    """The path through the fewest present objects with every hop clear ([] if none).

    The shortest path of the robot's view of the strict T-graph by ORP weight
    (``OBJECT_COST`` per present node, half at each end of a hop, then length).
    """
    t = tables.of(scene, geometry)
    return _strict(t, robot, t.state(scene))


def _accessible_to_team(t: Tables, state: State) -> int:
    """The objects some robot can pick in ``state``."""
    out = 0
    for r in range(t.num_robots):
        out |= state_access(t, r, state.present, state.failed[r]).accessible
    return out


def _replay(t: Tables, robot: int, state: State, order: tuple[int, ...]) -> list[int] | None:
    """Replay ``order`` by accessibility; the executable plan, or None if it gets stuck.

    At every turn the team takes the first remaining object some robot can pick.
    When none can be picked (a blocker beside the path needs its own corridor, which
    may meet objects the path's corridors did not), it looks one step ahead: it takes
    the accessible object after whose removal the minimum-blocker path to the target
    is shortest (ties to the lowest index), and follows that path. A plan longer than
    twice the first estimate plus two counts as stuck. After every relocation the
    failed pairs are retried (the env's rule, ``Scene.after_relocation``).
    """
    plan, remaining = [], list(order)
    limit = 2 * len(order) + 2
    retried = (0,) * t.num_robots
    while state.present >> t.target & 1:
        if len(plan) >= limit:
            return None
        acc = _accessible_to_team(t, state)
        nxt = next((m for m in remaining if acc >> m & 1), None)
        if nxt is None:
            # Scored on the state after the relocation, failed pairs retried as the env does.
            fresh = State(state.present, retried)
            # (length, object, path): the lowest index of the shortest
            best: tuple[int, int, tuple[int, ...]] | None = None
            for a in sets.members(acc):
                o = search_order(t, robot, fresh, t.target, 1 << a)
                if o and (best is None or len(o) < best[0]):
                    best = (len(o), a, o)
                    if len(o) == 1:
                        break  # the target alone: no later object can do better, and ties go to the lower index
            if best is None:
                return None
            _, nxt, path = best
            remaining = list(path)
        else:
            remaining.remove(nxt)
        plan.append(nxt)
        state = State(state.present & ~(1 << nxt), retried)
    return plan


def _plan(t: Tables, robot: int, state: State) -> tuple[int, ...]:
    """The relocation plan of a state (memoised)."""
    memo, key = t.memo("plan"), (robot, state)
    out = memo.get(key)
    if out is None:
        if not state.present >> t.target & 1:
            out = ()
        else:
            order = search_order(t, robot, state, t.target)
            plan = _replay(t, robot, state, order) if order else None
            out = tuple(_strict(t, robot, state) if plan is None else plan)
        memo[key] = out
    return out


def relocation_plan(scene: Scene, robot: int, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> list[int]:
    """The robot's relocation plan O_R: present objects to relocate, target last.

    The minimum-blocker path's objects replayed by accessibility, else the strict
    T-graph path (package docs). Every object of the plan is accessible to some robot
    once the earlier ones are gone.

    Returns:
        Object indices in relocation order, ending with the target; ``[]`` when the
        target is already out or the robot has no executable plan.
    """
    t = tables.of(scene, geometry)
    return list(_plan(t, robot, t.state(scene)))


def plans(scene: Scene, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> list[list[int]]:
    """Every robot's relocation plan, robot 0 first."""
    t = tables.of(scene, geometry)
    state = t.state(scene)
    return [list(_plan(t, r, state)) for r in range(t.num_robots)]

"""Relocation plans: the minimum-blocker search, its replay, and the strict fallback.

A robot's relocation plan O_R is the path from its node to the target whose corridors
touch the fewest present objects (:func:`search_order` over the blocked graph: every
wall-clear corridor with the objects it sweeps through), replayed against the access
rule so that the team can execute it (:func:`relocation_plan`); when the replay gets
stuck, the strict path (every hop clear, :func:`strict_plan`) is the plan. The package
docs explain why.

Everything runs on object sets (:mod:`~dual_retrieval_env.tgraph.tables`), in one call
of a compiled loop per plan (:mod:`~dual_retrieval_env.tgraph.state_kernels`): the
search graph's costs, its Dijkstra, the order blockers are met in, and the replay from
state to state as sets, with access in each. Plans are memoised per geometry and
state. ``tests/reference_tgraph.py`` runs the same rules over networkx graphs, and the
tests compare the two on random states.
"""

from __future__ import annotations

import numpy as np

from dual_retrieval_env.tgraph import access, sets, tables
from dual_retrieval_env.tgraph.corridor import DEFAULT_GEOMETRY, ArmGeometry
from dual_retrieval_env.tgraph.graph import OBJECT_COST
from dual_retrieval_env.tgraph.tables import State, Tables
from dual_retrieval_env.world.scene import Scene

__all__ = ["blocker_order", "plans", "plans_and_access", "relocation_plan", "search_order", "strict_plan"]


def _state_words(t: Tables, state: State) -> tuple[np.ndarray, np.ndarray]:
    """A state as the plan kernels take it: its present objects (W,), each robot's failed
    ones (R, W) (memoised: every robot's plan of a state asks)."""
    memo = t.memo("words")
    out = memo.get(state)
    if out is None:
        out = memo[state] = (t.words(state.present), sets.stack_words(state.failed, t.w))
    return out


def _geometry(t: Tables) -> tuple:
    """The tables as the plan kernels take them, after the state."""
    return (*t.compiled, t.positions, t.target, OBJECT_COST)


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
    Blockers are listed along each hop, nearest its start first. Compiled
    (:func:`~dual_retrieval_env.tgraph.state_kernels.blocker_order`).
    """
    key = (robot, state, goal, gone)
    memo = t.memo("search")
    out = memo.get(key)
    if out is None:
        present, failed = _state_words(t, state)
        order = tables.state_kernels().blocker_order(robot, present, failed, goal, t.words(gone), *_geometry(t))
        out = memo[key] = tuple(order.tolist())
    return out


def blocker_order(
    scene: Scene, robot: int, geometry: ArmGeometry, goal: int | None = None, gone: frozenset[int] = frozenset()
) -> list[int]:
    """:func:`search_order` of a scene: to ``goal`` (default: the target), ``gone`` objects relocated."""
    t, state = tables.view(scene, geometry)
    goal = scene.target if goal is None else goal
    return list(search_order(t, robot, state, goal, sets.from_indices(gone)))


def strict_plan(scene: Scene, robot: int, geometry: ArmGeometry) -> list[int]:
    """The path through the fewest present objects with every hop clear ([] if none).

    The shortest path of the robot's view of the strict T-graph by ORP weight
    (``OBJECT_COST`` per present node, half at each end of a hop, then length).
    Compiled (:func:`~dual_retrieval_env.tgraph.state_kernels.strict_plan`).
    """
    t, state = tables.view(scene, geometry)
    return tables.state_kernels().strict_plan(robot, *_state_words(t, state), *_geometry(t)).tolist()


def _plan(t: Tables, robot: int, state: State) -> tuple[int, ...]:
    """The relocation plan of a state (memoised)."""
    memo, key = t.memo("plan"), (robot, state)
    out = memo.get(key)
    if out is None:
        plan = tables.state_kernels().relocation_plan(robot, *_state_words(t, state), *_geometry(t))
        out = memo[key] = tuple(plan.tolist())
    return out


def relocation_plan(scene: Scene, robot: int, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> list[int]:
    """The robot's relocation plan O_R: present objects to relocate, target last.

    The minimum-blocker path's objects (:func:`search_order`) replayed by
    accessibility, else the strict T-graph path (:func:`strict_plan`; package docs).
    At every turn of the replay the team takes the first remaining object some robot
    can pick. When none can be picked (a blocker beside the path needs its own
    corridor, which may meet objects the path's corridors did not), it looks one step
    ahead: it takes the accessible object after whose removal the minimum-blocker path
    to the target is shortest (ties to the lowest index), and follows that path. A
    plan longer than twice the first estimate plus two counts as stuck. After every
    relocation the failed pairs are retried (the env's rule, ``Scene.after_relocation``).
    Every object of the plan is accessible to some robot once the earlier ones are gone.

    Returns:
        Object indices in relocation order, ending with the target; ``[]`` when the
        target is already out or the robot has no executable plan.
    """
    t, state = tables.view(scene, geometry)
    return list(_plan(t, robot, state))


def plans(scene: Scene, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> list[list[int]]:
    """Every robot's relocation plan, robot 0 first."""
    t, state = tables.view(scene, geometry)
    return [list(_plan(t, r, state)) for r in range(t.num_robots)]


def plans_and_access(scene: Scene, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> tuple[list[list[int]], list[set[int]]]:
    """:func:`plans` and every robot's :func:`~dual_retrieval_env.tgraph.access.accessible`,
    robot 0 first: what the env asks after every step.

    A state whose answers are not memoised yet gets them all from one compiled call
    (:func:`~dual_retrieval_env.tgraph.state_kernels.state_answers`, the same kernels),
    memoised where :func:`plans` and ``accessible`` keep theirs, so later queries of the
    state (a policy's, the time model's access paths) find them.
    """
    t, state = tables.view(scene, geometry)
    memo = t.memo("answers")
    out = memo.get(state)
    if out is None:
        out = memo[state] = _answers(t, state)
    plans_, accessible = out
    return [list(p) for p in plans_], [set(a) for a in accessible]


def _answers(t: Tables, state: State) -> tuple[tuple[tuple[int, ...], ...], tuple[tuple[int, ...], ...]]:
    """Every robot's plan and accessible objects in ``state``, from the memos if all are there."""
    robots = range(t.num_robots)
    known, answered = t.memo("plan"), t.memo("access")
    keys = [(r, state.present, state.failed[r]) for r in robots]
    # (A policy may have asked for them all already; the env's random or greedy play has not.)
    if all((r, state) in known for r in robots) and all(k in answered for k in keys):
        plans_, found = [known[r, state] for r in robots], [answered[k] for k in keys]
    else:
        present, failed = _state_words(t, state)
        lists, words = tables.state_kernels().state_answers(present, failed, *_geometry(t))
        plans_, found = [], []
        for r in robots:
            plans_.append(tuple(lists[r, 1 : 1 + lists[r, 0]].tolist()))
            known[r, state] = plans_[-1]
            found.append(access.remember_access(t, r, state.present, state.failed[r], words[r]))
    return tuple(plans_), tuple(tuple(sets.members(a.accessible)) for a in found)

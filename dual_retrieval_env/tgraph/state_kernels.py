"""The T-graph's state queries as compiled loops (numba): access, the search graphs' costs, Dijkstra.

Sets come in as (W,) uint64 words (:mod:`~dual_retrieval_env.tgraph.sets`) and the
geometry as the arrays of :class:`~dual_retrieval_env.tgraph.tables.Tables`; each
kernel answers one state query in a few microseconds. Every rule is the one its
caller documents (:mod:`~dual_retrieval_env.tgraph.access`,
:mod:`~dual_retrieval_env.tgraph.blockers`); the float operations are the same, in
the same order, as in ``tests/reference_tgraph.py``, so the answers are identical
(the tests compare them on random states).

A search graph is a dense (V, V) cost matrix over the N object nodes and the R robot
nodes (``inf``: no edge). :func:`shortest` travels it as ``networkx.dijkstra_path``
travels a graph whose nodes list their neighbours by ascending index, step for step:
the fringe is ordered by (distance, push order), and a node's predecessor is replaced
only by a strictly shorter path, so ties break exactly as there.

This module imports numba; :func:`dual_retrieval_env.tgraph.tables.state_kernels`
imports it on the first query, so that importing the package stays light. The compiled code is cached
on disk (``__pycache__``) after the first run.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["access", "access_costs", "search_costs", "shortest", "state_answers", "view_costs"]

jit = numba.njit(cache=True)
#: Small functions are inlined into their callers (numba IR), so set operations pay no calls.
inline = numba.njit(cache=True, inline="always")

_ZERO = np.uint64(0)
_ONE = np.uint64(1)
_M1 = np.uint64(0x5555555555555555)
_M2 = np.uint64(0x3333333333333333)
_M4 = np.uint64(0x0F0F0F0F0F0F0F0F)
_H01 = np.uint64(0x0101010101010101)
_S1, _S2, _S4, _S56 = np.uint64(1), np.uint64(2), np.uint64(4), np.uint64(56)
_ALL = np.uint64(0xFFFFFFFFFFFFFFFF)


@inline
def _popcount(x):
    x = x - ((x >> _S1) & _M1)
    x = (x & _M2) + ((x >> _S2) & _M2)
    x = (x + (x >> _S4)) & _M4
    return np.int64((x * _H01) >> _S56)


@inline
def _has(s, k):
    return (s[k >> 6] >> np.uint64(k & 63)) & _ONE != _ZERO


@inline
def _add(s, k):
    s[k >> 6] |= _ONE << np.uint64(k & 63)


@inline
def _disjoint(a, b):
    i = 0
    while i < a.shape[0] and a[i] & b[i] == _ZERO:
        i += 1
    return i == a.shape[0]


@inline
def _common(a, b):
    """How many objects sets a and b share."""
    c = 0
    for i in range(a.shape[0]):
        c += _popcount(a[i] & b[i])
    return c


@inline
def _empty(s):
    i = 0
    while i < s.shape[0] and s[i] == _ZERO:
        i += 1
    return i == s.shape[0]


@inline
def _full(n, w):
    out = np.zeros(w, np.uint64)
    for k in range(n):
        _add(out, k)
    return out


@inline
def _first_edges(n, present, keep, failed, usable, hits):
    """Objects in ``keep`` and not ``failed`` with some usable entry clear of ``present``."""
    out = np.zeros(present.shape[0], np.uint64)
    for o in range(n):
        if not _has(keep, o) or _has(failed, o):
            continue
        for k in range(usable.shape[1]):
            if usable[o, k] and _disjoint(hits[o, k], present):
                _add(out, o)
                break
    return out


@inline
def _hop_row(u, n, present, keep, pair_row, pair_blk, hop, grasp, out):
    """The hops out of vacated spot u: a clear corridor, a wrist that holds the hop, and a
    clear forearm at the grasp of a present object."""
    for v in range(n):
        e = pair_row[u, v]
        if e < 0 or not hop[u, v] or not _has(keep, v):
            continue
        if not _disjoint(pair_blk[e], present):
            continue
        if _has(present, v) and not _disjoint(grasp[u, v], present):
            continue
        _add(out, v)


@jit
def _walk(n, present, keep, vacant, first, pair_row, pair_blk, hop, grasp, reached, rows):
    """Reach vacated spots through vacated spots from ``first``, filling ``reached`` and
    the hop ``rows`` of every spot reached."""
    w = present.shape[0]
    frontier = np.empty(w, np.uint64)
    for i in range(w):
        frontier[i] = first[i] & vacant[i]
        reached[i] = frontier[i]
    while not _empty(frontier):
        new = np.zeros(w, np.uint64)
        for u in range(n):
            if _has(frontier, u):
                _hop_row(u, n, present, keep, pair_row, pair_blk, hop, grasp, rows[u])
                for i in range(w):
                    new[i] |= rows[u, i]
        for i in range(w):
            frontier[i] = new[i] & vacant[i] & ~reached[i]
            reached[i] |= frontier[i]


@jit
def access(n, present, failed, reach, usable, hits, pair_row, pair_blk, hop, grasp):
    """One robot's access in one state (:func:`dual_retrieval_env.tgraph.access.accessible`).

    Args:
        n: Objects.
        present, failed: (W,) the state's present objects; the robot's failed ones.
        reach: (W,) the objects within the robot's reach.
        usable, hits: (N, F) the robot's usable entry directions; (N, F, W) what
            blocks each (every object present).
        pair_row, pair_blk: (N, N) the row of each wall-clear pair (-1: none); (E, W)
            each row's blockers (every object present).
        hop, grasp: (N, N) the wrist holds hop u -> v; (N, N, W) what the forearm
            touches grasping v after it.

    Returns:
        ``(accessible, reached, first, rows)``: (W,) each; rows (N, W) the hops out of
        each reached vacated spot (zero for the others).
    """
    w = present.shape[0]
    full = _full(n, w)
    vacant = np.empty(w, np.uint64)
    keep = np.empty(w, np.uint64)
    for i in range(w):
        vacant[i] = ~present[i] & full[i]
        keep[i] = reach[i] | vacant[i]
    first = _first_edges(n, present, keep, failed, usable, hits)
    reached = np.zeros(w, np.uint64)
    rows = np.zeros((n, w), np.uint64)
    succ = first.copy()
    if not _empty(vacant):
        _walk(n, present, keep, vacant, first, pair_row, pair_blk, hop, grasp, reached, rows)
        for u in range(n):
            if _has(reached, u):
                for i in range(w):
                    succ[i] |= rows[u, i]
    acc = np.empty(w, np.uint64)
    for i in range(w):
        acc[i] = succ[i] & present[i] & ~failed[i]
    return acc, reached, first, rows


@jit
def strict_entries(n, present, usable, hits, dev):
    """(N,) per object the entry the strict T-graph's robot edge takes: the direction
    closest to the bearing (first on ties) among those clear of ``present``; -1 if none."""
    out = np.full(n, -1, np.int64)
    for o in range(n):
        best = np.inf
        for k in range(usable.shape[1]):
            if usable[o, k] and _disjoint(hits[o, k], present) and dev[o, k] < best:
                best = dev[o, k]
                out[o] = k
    return out


@inline
def _entry_choice(o, present, in_state, usable, hits, dev):
    """The entry direction into ``o`` of a robot edge: the lexicographic minimum over its
    usable directions of (blockers left, yaw deviation, the state's blockers, index);
    and its blockers left (-1, 0 if none is usable)."""
    best_k, best_left, best_dev, best_state = -1, 0, 0.0, 0
    for k in range(usable.shape[1]):
        if not usable[o, k]:
            continue
        c1, d, c3 = _common(hits[o, k], present), dev[o, k], _common(hits[o, k], in_state)
        if best_k >= 0 and (c1, d, c3) >= (best_left, best_dev, best_state):
            continue
        best_k, best_left, best_dev, best_state = k, c1, d, c3
    return best_k, best_left


@inline
def _clearable(blockers, present, fixed, goal, target, left):
    """Fill ``left`` with the blockers still present; whether the corridor can be cleared
    (a ``fixed`` object, nobody's to remove, the goal or the target left makes it not)."""
    for i in range(left.shape[0]):
        left[i] = blockers[i] & present[i]
    return _disjoint(left, fixed) and not _has(left, goal) and not _has(left, target)


@jit
def search_costs(
    n,
    num_robots,
    robot,
    goal,
    target,
    present,
    in_state,
    removable,
    stuck,
    failed,
    usable,
    hits,
    dev,
    back,
    pair_a,
    pair_b,
    pair_blk,
    pair_len,
    hop,
    object_cost,
):
    """The minimum-blocker search's graph (:func:`dual_retrieval_env.tgraph.blockers.search_order`).

    Returns:
        ``(costs, entries)``: costs (V, V); entries (N,) the entry direction of each
        object's robot edge (-1 where the search may not take it).
    """
    src = n + robot
    costs = np.full((n + num_robots, n + num_robots), np.inf)
    entries = np.full(n, -1, np.int64)
    left = np.empty(present.shape[0], np.uint64)
    fixed = ~removable  # once here, not per corridor: a numpy expression allocates
    for o in range(n):
        k, count = _entry_choice(o, present, in_state, usable, hits, dev)
        if k < 0 or _has(stuck, o) or _has(failed, o):
            continue
        if _clearable(hits[o, k], present, fixed, goal, target, left):
            entries[o] = k
            cost = 1.0 if _has(present, o) else 0.0
            costs[src, o] = back[o, k] + object_cost * (0.5 * cost + count)
    for e in range(pair_a.shape[0]):
        a, b = pair_a[e], pair_b[e]
        if _has(stuck, a) or _has(stuck, b) or not _clearable(pair_blk[e], present, fixed, goal, target, left):
            continue
        cost_a = 1.0 if _has(present, a) else 0.0
        cost_b = 1.0 if _has(present, b) else 0.0
        weight = pair_len[e] + object_cost * (0.5 * (cost_a + cost_b) + _common(left, left))
        if hop[a, b]:
            costs[a, b] = weight
        if hop[b, a]:
            costs[b, a] = weight
    return costs, entries


@jit
def access_costs(n, num_robots, robot, allowed, first, rows, entries, back, pair_row, pair_len):
    """The robot's view through ``allowed`` vacated spots, by length (access paths)."""
    v_count = n + num_robots
    src = n + robot
    costs = np.full((v_count, v_count), np.inf)
    for u in range(n):
        if _has(first, u) and _has(allowed, u):
            costs[src, u] = back[u, entries[u]]
    for v in range(n):
        if not _has(allowed, v):
            continue
        for u in range(n):
            if _has(allowed, u) and _has(rows[v], u):
                costs[v, u] = pair_len[pair_row[v, u]]
    return costs


@jit
def view_costs(
    n, num_robots, robot, present, reach, first, entries, back, pair_row, pair_blk, pair_len, hop, grasp, object_cost
):
    """The robot's view of the strict T-graph by ORP weight (the strict plan)."""
    v_count = n + num_robots
    src = n + robot
    w = present.shape[0]
    full = _full(n, w)
    keep = np.empty(w, np.uint64)
    for i in range(w):
        keep[i] = reach[i] | (~present[i] & full[i])
    costs = np.full((v_count, v_count), np.inf)
    for o in range(n):
        if _has(first, o):
            cost = 1.0 if _has(present, o) else 0.0
            costs[src, o] = object_cost * 0.5 * cost + back[o, entries[o]]
    for a in range(n):
        if not _has(keep, a):
            continue
        for b in range(n):
            e = pair_row[a, b]
            if e < 0 or not _has(keep, b) or not hop[a, b] or not _disjoint(pair_blk[e], present):
                continue
            if _has(present, b) and not _disjoint(grasp[a, b], present):
                continue
            cost_a = 1.0 if _has(present, a) else 0.0
            cost_b = 1.0 if _has(present, b) else 0.0
            costs[a, b] = object_cost * 0.5 * (cost_a + cost_b) + pair_len[e]
    return costs


@jit
def _closest(seen, order, settled):
    """The unsettled node first in the fringe: least distance, then earliest push (-1: none)."""
    v = -1
    for u in range(seen.shape[0]):
        if order[u] < 0 or settled[u]:
            continue
        if v < 0 or seen[u] < seen[v] or (seen[u] == seen[v] and order[u] < order[v]):
            v = u
    return v


@jit
def shortest(costs, src, goal):
    """The node path from ``src`` to ``goal`` over a cost matrix ((0,) if none; module docs)."""
    v_count = costs.shape[0]
    seen = np.full(v_count, np.inf)
    order = np.full(v_count, -1, np.int64)  # push order of each node's best entry; -1: not seen
    settled = np.zeros(v_count, np.bool_)
    pred = np.full(v_count, -1, np.int64)
    seen[src] = 0.0
    order[src] = 0
    pushes = 1
    v = src
    while v >= 0 and v != goal:
        settled[v] = True
        for u in range(v_count):
            c = costs[v, u]
            if c == np.inf or settled[u]:
                continue
            du = seen[v] + c
            if order[u] < 0 or du < seen[u]:
                seen[u], order[u], pred[u] = du, pushes, v
                pushes += 1
        v = _closest(seen, order, settled)
    if v < 0:
        return np.zeros(0, np.int64)
    length, k = 1, goal
    while k != src:
        k = pred[k]
        length += 1
    path = np.empty(length, np.int64)
    k = goal
    for i in range(length - 1, -1, -1):
        path[i] = k
        k = pred[k]
    return path


# -- relocation plans: the minimum-blocker order, its replay, the strict fallback --------


@jit
def _members(s, n):
    """The objects of set ``s``, ascending."""
    out = np.empty(n, np.int64)
    count = 0
    for k in range(n):
        if _has(s, k):
            out[count] = k
            count += 1
    return out[:count]


@jit
def _along(members, positions, sx, sy, ex, ey):
    """``members`` sorted by how far along the hop from (sx, sy) to (ex, ey) they lie,
    nearest its start first; ties keep their order (a stable sort, as Python's)."""
    key = np.empty(members.shape[0])
    for i in range(members.shape[0]):
        m = members[i]
        key[i] = (positions[m, 0] - sx) * (ex - sx) + (positions[m, 1] - sy) * (ey - sy)
    out = members.copy()
    for i in range(1, out.shape[0]):  # insertion sort: stable
        m, km, j = out[i], key[i], i - 1
        while j >= 0 and key[j] > km:
            out[j + 1], key[j + 1] = out[j], key[j]
            j -= 1
        out[j + 1], key[j + 1] = m, km
    return out


@jit
def _search_order(robot, state, failed, everyone, goal, gone, arms, pairs, fan, positions, target, object_cost):
    """The objects a minimum-blocker path from the robot's node to ``goal`` touches, in the
    order met, ``goal`` last (empty if none): :func:`dual_retrieval_env.tgraph.blockers.search_order`.

    ``state``: the state's present objects; ``failed``: the robot's failed ones;
    ``everyone``: the objects failed for every robot; ``gone``: objects counted as
    relocated. ``arms``, ``pairs``, ``fan``: :attr:`dual_retrieval_env.tgraph.tables.Tables.compiled`.
    """
    reach, reach_any, usable, hits, dev, hop, _ = arms
    pair_a, pair_b, pair_row, pair_blk, pair_len = pairs
    entry_points, back = fan
    n, w, num_robots = positions.shape[0], state.shape[0], reach.shape[0]
    present = np.empty(w, np.uint64)
    removable = np.empty(w, np.uint64)
    stuck = np.empty(w, np.uint64)
    for i in range(w):
        present[i] = state[i] & ~gone[i]
        removable[i] = present[i] & reach_any[i] & ~everyone[i]
        stuck[i] = present[i] & ~(reach[robot, i] & ~everyone[i])
    sets = (present, state, removable, stuck, failed)
    robot_fan = (usable[robot], hits[robot], dev[robot], back)
    costs, entries = search_costs(
        n,
        num_robots,
        robot,
        goal,
        target,
        *sets,
        *robot_fan,
        pair_a,
        pair_b,
        pair_blk,
        pair_len,
        hop[robot],
        object_cost,
    )
    src = n + robot
    path = shortest(costs, src, goal)
    order = np.empty(n, np.int64)
    seen = np.zeros(w, np.uint64)
    left = np.empty(w, np.uint64)
    count = 0
    for h in range(path.shape[0] - 1):
        a, b = path[h], path[h + 1]
        if a == src:
            e = entries[b]
            for i in range(w):
                left[i] = hits[robot, b, e, i] & present[i]
            sx, sy = entry_points[b, e, 0], entry_points[b, e, 1]
        else:
            row = pair_row[a, b]
            for i in range(w):
                left[i] = pair_blk[row, i] & present[i]
            sx, sy = positions[a, 0], positions[a, 1]
        met = _along(_members(left, n), positions, sx, sy, positions[b, 0], positions[b, 1])
        for i in range(met.shape[0] + 1):
            m = met[i] if i < met.shape[0] else b
            if (i < met.shape[0] or _has(present, b)) and not _has(seen, m):
                _add(seen, m)
                order[count] = m
                count += 1
    return order[:count]


@jit
def blocker_order(robot, state, failed, goal, gone, arms, pairs, fan, positions, target, object_cost):
    """:func:`_search_order` of a state whose robots' failed objects are ``failed`` (R, W)."""
    return _search_order(
        robot, state, failed[robot], _everyone(failed), goal, gone, arms, pairs, fan, positions, target, object_cost
    )


@jit
def _everyone(failed):
    """The objects failed for every robot (the rows' intersection)."""
    out = failed[0].copy()
    for r in range(1, failed.shape[0]):
        for i in range(out.shape[0]):
            out[i] &= failed[r, i]
    return out


@jit
def _team_access(present, failed, arms, pairs, n):
    """The objects some robot can pick in the state."""
    reach, _, usable, hits, _, hop, grasp = arms
    _, _, pair_row, pair_blk, _ = pairs
    w = present.shape[0]
    out = np.zeros(w, np.uint64)
    for r in range(reach.shape[0]):
        acc, _, _, _ = access(n, present, failed[r], reach[r], usable[r], hits[r], pair_row, pair_blk, hop[r], grasp[r])
        for i in range(w):
            out[i] |= acc[i]
    return out


@inline
def _picks_directly(o, present, failed, arms):
    """Whether some robot can pick present object ``o`` along an entry direction of its fan
    (a first edge of :func:`access`): then ``o`` is in the team's access."""
    reach, _, usable, hits, _, _, _ = arms
    if not _has(present, o):
        return False
    for r in range(reach.shape[0]):
        if not _has(reach[r], o) or _has(failed[r], o):
            continue
        for k in range(usable.shape[2]):
            if usable[r, o, k] and _disjoint(hits[r, o, k], present):
                return True
    return False


@inline
def _first_accessible(remaining, left, present, failed, arms, pairs, n):
    """The index of the first of ``remaining[:left]`` some robot can pick (-1: none) and the
    team's access, which the lookahead needs when none can be picked (when the first one
    is picked along its entry fan, the access is not computed: ``present`` stands in)."""
    if left and _picks_directly(remaining[0], present, failed, arms):
        return 0, present  # the first in order is accessible: no need to know who else is
    acc = _team_access(present, failed, arms, pairs, n)
    for i in range(left):
        if _has(acc, remaining[i]):
            return i, acc
    return -1, acc


@jit
def _replay(robot, state, failed, order, arms, pairs, fan, positions, target, object_cost):
    """Replay ``order`` by accessibility (:func:`dual_retrieval_env.tgraph.blockers.relocation_plan`'s
    rule); ``(plan, True)``, or ``(partial plan, False)`` if it gets stuck."""
    n, w = positions.shape[0], state.shape[0]
    present, failed = state.copy(), failed.copy()
    remaining, left = order.copy(), order.shape[0]
    plan = np.empty(n, np.int64)
    count, limit = 0, 2 * order.shape[0] + 2
    none, gone = np.zeros(w, np.uint64), np.zeros(w, np.uint64)
    while _has(present, target):
        if count >= limit:
            return plan[:count], False
        pick, acc = _first_accessible(remaining, left, present, failed, arms, pairs, n)
        if pick >= 0:
            nxt = remaining[pick]
            for i in range(pick, left - 1):
                remaining[i] = remaining[i + 1]
            left -= 1
        else:
            # One step ahead, failed pairs retried: the accessible object after whose removal
            # the path to the target is shortest (the lowest index of the shortest).
            nxt, best = -1, np.zeros(0, np.int64)
            for a in range(n):
                if not _has(acc, a):
                    continue
                gone[:] = 0
                _add(gone, a)
                geometry = (arms, pairs, fan, positions, target, object_cost)
                o = _search_order(robot, present, none, none, target, gone, *geometry)
                if o.shape[0] and (nxt < 0 or o.shape[0] < best.shape[0]):
                    nxt, best = a, o
                    if o.shape[0] == 1:
                        break  # the target alone: no later object can do better
            if nxt < 0:
                return plan[:count], False
            remaining, left = best.copy(), best.shape[0]
        plan[count] = nxt
        count += 1
        present[nxt >> 6] &= ~(_ONE << np.uint64(nxt & 63))
        failed[:, :] = 0  # the env's rule: failed pairs are retried after a relocation
    return plan[:count], True


@jit
def strict_plan(robot, state, failed, arms, pairs, fan, positions, target, object_cost):
    """The strict T-graph's path through the fewest present objects, every hop clear
    (empty if none): :func:`dual_retrieval_env.tgraph.blockers.strict_plan`."""
    reach, _, usable, hits, dev, hop, grasp = arms
    _, _, pair_row, pair_blk, pair_len = pairs
    _, back = fan
    n, num_robots = positions.shape[0], reach.shape[0]
    if _has(state, target) and not _has(reach[robot], target):
        return np.zeros(0, np.int64)  # the target is not in the robot's view
    hops = (hop[robot], grasp[robot])
    _, _, first, _ = access(
        n, state, failed[robot], reach[robot], usable[robot], hits[robot], pair_row, pair_blk, *hops
    )
    entries = strict_entries(n, state, usable[robot], hits[robot], dev[robot])
    costs = view_costs(
        n,
        num_robots,
        robot,
        state,
        reach[robot],
        first,
        entries,
        back,
        pair_row,
        pair_blk,
        pair_len,
        *hops,
        object_cost,
    )
    path = shortest(costs, n + robot, target)
    out = np.empty(n, np.int64)
    count = 0
    for h in range(1, path.shape[0]):
        if _has(state, path[h]):
            out[count] = path[h]
            count += 1
    return out[:count]


@jit
def relocation_plan(robot, state, failed, arms, pairs, fan, positions, target, object_cost):
    """The robot's relocation plan in a state (``failed``: (R, W) each robot's failed
    objects): the minimum-blocker order replayed, else the strict path
    (:func:`dual_retrieval_env.tgraph.blockers.relocation_plan`)."""
    if not _has(state, target):
        return np.zeros(0, np.int64)
    everyone, gone = _everyone(failed), np.zeros(state.shape[0], np.uint64)
    geometry = (arms, pairs, fan, positions, target, object_cost)
    order = _search_order(robot, state, failed[robot], everyone, target, gone, *geometry)
    if order.shape[0]:
        plan, done = _replay(robot, state, failed, order, *geometry)
        if done:
            return plan
    return strict_plan(robot, state, failed, *geometry)


@jit
def state_answers(state, failed, arms, pairs, fan, positions, target, object_cost):
    """Every robot's relocation plan (:func:`relocation_plan`) and access (:func:`access`)
    in one state, in one call: what the env asks after every step.

    Returns:
        ``(plans, sets)``: plans (R, N + 1) int64, each robot's plan length then its plan;
        sets (R, 3 + N, W) uint64, each robot's :func:`access` (accessible, reached,
        first, then the N rows).
    """
    reach, _, usable, hits, _, hop, grasp = arms
    _, _, pair_row, pair_blk, _ = pairs
    n, w, num_robots = positions.shape[0], state.shape[0], reach.shape[0]
    plans = np.zeros((num_robots, n + 1), np.int64)
    out = np.empty((num_robots, 3 + n, w), np.uint64)
    for r in range(num_robots):
        plan = relocation_plan(r, state, failed, arms, pairs, fan, positions, target, object_cost)
        plans[r, 0] = plan.shape[0]
        plans[r, 1 : 1 + plan.shape[0]] = plan
        acc, reached, first, rows = access(
            n, state, failed[r], reach[r], usable[r], hits[r], pair_row, pair_blk, hop[r], grasp[r]
        )
        out[r, 0], out[r, 1], out[r, 2], out[r, 3:] = acc, reached, first, rows
    return plans, out


@jit
def access_polyline(n, num_robots, robot, present, first, rows, allowed, goal, tail, robot_fan, pairs, points):
    """The polyline of the shortest path by length from the robot's node to ``goal``
    through ``allowed`` spots of its view (:func:`dual_retrieval_env.tgraph.access.access_path`):
    the entry point of its robot edge (the strict T-graph's, :func:`strict_entries`), the
    spots it passes, then ``tail`` (T, 2).

    ``robot_fan``: the robot's (usable, hits, dev) and the fan's (back, entry points);
    ``pairs``: (pair_row, pair_len); ``points``: the objects' positions.
    """
    usable, hits, dev, back, entry_points = robot_fan
    pair_row, pair_len = pairs
    entries = strict_entries(n, present, usable, hits, dev)
    costs = access_costs(n, num_robots, robot, allowed, first, rows, entries, back, pair_row, pair_len)
    hops = shortest(costs, n + robot, goal)
    out = np.empty((hops.shape[0] + tail.shape[0], 2))
    first_spot = hops[1]
    out[0, 0], out[0, 1] = (
        entry_points[first_spot, entries[first_spot], 0],
        entry_points[first_spot, entries[first_spot], 1],
    )
    for i in range(1, hops.shape[0]):
        out[i, 0], out[i, 1] = points[hops[i], 0], points[hops[i], 1]
    for i in range(tail.shape[0]):
        out[hops.shape[0] + i, 0], out[hops.shape[0] + i, 1] = tail[i, 0], tail[i, 1]
    return out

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

__all__ = ["access", "access_costs", "search_costs", "shortest", "view_costs"]

jit = numba.njit(cache=True)
#: Small helpers are inlined into their callers (numba IR), so set operations pay no calls.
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
def _clearable(blockers, present, removable, goal, target, left):
    """Fill ``left`` with the blockers still present; whether the corridor can be cleared
    (nobody's blocker, the goal or the target left makes it not)."""
    for i in range(left.shape[0]):
        left[i] = blockers[i] & present[i]
    return _disjoint(left, ~removable) and not _has(left, goal) and not _has(left, target)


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
    for o in range(n):
        k, count = _entry_choice(o, present, in_state, usable, hits, dev)
        if k < 0 or _has(stuck, o) or _has(failed, o):
            continue
        if _clearable(hits[o, k], present, removable, goal, target, left):
            entries[o] = k
            cost = 1.0 if _has(present, o) else 0.0
            costs[src, o] = back[o, k] + object_cost * (0.5 * cost + count)
    for e in range(pair_a.shape[0]):
        a, b = pair_a[e], pair_b[e]
        if _has(stuck, a) or _has(stuck, b) or not _clearable(pair_blk[e], present, removable, goal, target, left):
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


@inline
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

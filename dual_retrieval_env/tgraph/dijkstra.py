"""One shortest-path search for the T-graph's two array-based queries (pure).

``access.access_path`` (through vacated spots, by length) and the minimum-blocker
search in ``blockers`` (by blocker-weighted length) both need networkx's
``dijkstra_path`` answer without building a networkx graph per state. This is that
algorithm step for step: the same heap entries ``(distance, counter, node)``, the
neighbours in the order given, and a node's predecessor replaced only by a strictly
shorter path, so ties break exactly as networkx breaks them.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from heapq import heappop, heappush
from itertools import count


def shortest_path(src: int, goal: int, neighbours: Callable[[int], Iterable[tuple[int, float]]]) -> list[int] | None:
    """The node path from ``src`` to ``goal``, or None when ``goal`` is not reached.

    Args:
        src: Start node.
        goal: End node; the search stops when it is settled.
        neighbours: ``neighbours(v)`` yields ``(u, cost)`` for every usable hop out of
            ``v``, in adjacency order (costs > 0).
    """
    dist: dict[int, float] = {}
    seen: dict[int, float] = {src: 0}
    pred: dict[int, int] = {}
    counter = count()
    fringe: list = [(0, next(counter), src)]
    while fringe:
        d, _, v = heappop(fringe)
        if v in dist:
            continue
        dist[v] = d
        if v == goal:
            break
        for u, cost in neighbours(v):
            du = d + cost
            if u not in dist and (u not in seen or du < seen[u]):  # settled nodes stay (costs > 0)
                seen[u] = du
                heappush(fringe, (du, next(counter), u))
                pred[u] = v
    if goal not in dist:
        return None
    path = [goal]
    while path[-1] != src:
        path.append(pred[path[-1]])
    return path[::-1]

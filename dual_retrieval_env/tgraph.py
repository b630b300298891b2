"""Traversability graph (T-graph) and object rearrangement planning (ORP).

Pure geometry: numpy and networkx, no simulator. The T-graph (Nam et al.) has one
node per object, relocated objects included (their spots become free waypoints),
plus one node per robot at its entry point in front of the opening. An edge (i, j)
means the end-effector, carrying an object, can move along the segment i-j without
touching any other present object or the shelf walls (the corridor surrogate of
:mod:`dual_retrieval_env.corridor`). Robot r can pick object o (access) when a path
from r's node reaches o whose inner nodes are all vacated spots, o is within r's
reach, (r, o) has not failed in motion planning, and the arm can hold every hop's
direction: a side grasp keeps the hand's yaw along the direction of travel, and the
robot's measured capability map (:mod:`dual_retrieval_env.capability`) says where it
can hold which yaw (:func:`_hop_ok`). So a robot travels
its view of the graph outward, as a directed graph.

Relocation plans (minimum constraint removal)
---------------------------------------------
A robot's relocation plan O_R is the path from its node to the target whose
corridors touch the fewest present objects: the objects at its inner nodes *and*
the objects its corridors sweep through (their "blockers"), ties to the shortest
Euclidean length. Counting only inner nodes (every edge clear of everything else)
is far too strict for the Panda's 0.21 m hand: a target in dense clutter then has
either one blocker or no path at all, so most dense draws were rejected and the
plans that were left held 2.4 objects at N = 20 where the paper's hold 4.0.
Counting blockers is the minimum-constraint-removal view of the same graph (each
blocker is counted once per edge it blocks, an upper bound on the exact MCR count,
which is NP-hard). Blockers are taken in the order the path meets them, nearest
the robot first.

A plan must also be executable by the team: each object must be accessible to some
robot once the earlier ones are gone (the allocation decides which robot takes it;
any robot within reach may clear a blocker). The blocker order is replayed against
:func:`accessible`, taking at every turn the first remaining object some robot can
pick (a later one may become accessible sooner, and the target may become accessible
before every blocker is gone); when none can be picked, a one-step lookahead chooses
(see :func:`_replay`). When the replay gets stuck, the plan falls back to the strict
path (every hop clear), which its own robot can execute by construction; with
neither, the robot has no plan.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import networkx as nx
import numpy as np

from dual_retrieval_env import capability, corridor
from dual_retrieval_env.corridor import DEFAULT_GEOMETRY, ArmGeometry, in_reach
from dual_retrieval_env.scene import Scene

__all__ = [
    "ArmGeometry", "DEFAULT_GEOMETRY", "OBJECT_COST", "access_path", "accessible", "approach_paths", "approach_points",
    "build", "clear_caches", "entry_points", "in_reach", "plans", "relocation_plan", "robot_node",
]

#: Path cost of one present object; lengths (m) only break ties between equal counts.
OBJECT_COST = 1000.0


def robot_node(scene: Scene, robot: int) -> int:
    """Node id of a robot: robots come after the objects."""
    return scene.n_objects + robot


def entry_points(scene: Scene, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> np.ndarray:
    """(R, 2) entry points of the robots in front of the opening."""
    return np.array([[x, -geometry.entry_offset] for x, _ in scene.robots], dtype=float)


@dataclass(frozen=True)
class _Sweeps:
    """Every candidate corridor of a scene, swept once for both graphs."""

    i: np.ndarray  # (E,) object-object pairs i < j
    j: np.ndarray
    length: np.ndarray  # (E,)
    hits: np.ndarray  # (E, N)
    walls: np.ndarray  # (E,)
    fan: corridor.Fan  # entry corridors into every object


@lru_cache(maxsize=512)
def _sweeps(scene: Scene, g: ArmGeometry) -> _Sweeps:
    i, j = np.triu_indices(scene.n_objects, k=1)
    pos, r = scene.positions, scene.radii
    gz = g.grasp_height(scene.heights)
    p, q = pos[i], pos[j]
    reach = np.full(len(i), g.finger_reach)
    hits, walls = corridor.arm_hits(
        scene, g, p, q, (i, j), np.maximum(r[i], r[j]), np.minimum(gz[i], gz[j]), reach, reach
    )
    fan = corridor.fan(scene, g, np.arange(scene.n_objects))
    return _Sweeps(i, j, np.linalg.norm(q - p, axis=1), hits, walls, fan)


def _robot_edges(scene: Scene, g: ArmGeometry, sw: _Sweeps, blocked: bool):
    """Robot-object edges: (object, robot node, length, entry point, options).

    The hand may enter the opening along any direction of the fan (VFH-like); a
    robot may use a direction its capability map approaches along.
    Strict edges keep the clear direction closest to that bearing (options empty).
    Blocked edges keep every usable direction as an option ``(blockers, entry,
    length, yaw deviation)``, fewest blockers first, then closest; the edge's own
    entry and length are the first option's.
    """
    f, objs = sw.fan, np.arange(scene.n_objects)
    count = f.hits.sum(axis=-1)
    out = []
    for r in range(scene.num_robots):
        dev = corridor.yaw_dev(scene, r, f.angles, objs)
        ok = f.by_robot[r] & f.walls
        if not blocked:
            ok &= count == 0
        key = np.where(ok, count * 10.0 + dev, np.inf)  # dev < pi, so counts come first
        hit = np.flatnonzero(ok.any(axis=1))
        best = key.argmin(axis=1)
        for o in hit.tolist():
            k = int(best[o])
            options = _options(f, dev, ok, key, o) if blocked else ()
            out.append((o, robot_node(scene, r), float(f.back[o, k]), f.entries[o, k], options))
    return out


def _options(f: corridor.Fan, dev: np.ndarray, ok: np.ndarray, key: np.ndarray, o: int) -> tuple:
    """Every usable entry into object ``o``, best first: (blockers, entry, length, dev)."""
    ks = [k for k in np.argsort(key[o], kind="stable").tolist() if ok[o, k]]
    return tuple(
        (tuple(np.flatnonzero(f.hits[o, k]).tolist()), f.entries[o, k], float(f.back[o, k]), float(dev[o, k]))
        for k in ks
    )


@lru_cache(maxsize=512)
def _build_cached(scene: Scene, geometry: ArmGeometry) -> nx.Graph:
    return _graph(scene, geometry, blocked=False)


@lru_cache(maxsize=256)
def _blocked_graph(scene: Scene, geometry: ArmGeometry) -> nx.Graph:
    return _graph(scene, geometry, blocked=True)


def _graph(scene: Scene, g: ArmGeometry, blocked: bool) -> nx.Graph:
    """The strict T-graph, or (``blocked``) every wall-clear edge with its blockers."""
    sw = _sweeps(scene, g)
    present = scene.present_mask
    cost = np.concatenate([present.astype(float), np.zeros(scene.num_robots)])
    graph = nx.Graph()
    for k in range(scene.n_objects):
        graph.add_node(k, kind="object", present=bool(present[k]))
    for r in range(scene.num_robots):
        graph.add_node(robot_node(scene, r), kind="robot", robot=r)
    ok = np.flatnonzero(sw.walls if blocked else sw.walls & ~sw.hits.any(axis=1))
    # Splitting each node's cost over its two incident edges makes an undirected
    # path's weight = OBJECT_COST * (inner present objects + 1/2 target) + length.
    a, b, ln = sw.i[ok], sw.j[ok], sw.length[ok]
    w = OBJECT_COST * 0.5 * (cost[a] + cost[b]) + ln
    blockers = _rows_to_tuples(sw.hits[ok]) if blocked else [()] * len(ok)
    edges = [
        (int(u), int(v), {"length": float(le), "weight": float(we), **({"blockers": bl} if blocked else {})})
        for u, v, le, we, bl in zip(a, b, ln, w, blockers)
    ]
    for u, v, le, entry, options in _robot_edges(scene, g, sw, blocked):
        attrs = {"length": le, "weight": OBJECT_COST * 0.5 * cost[u] + le, "entry": entry}
        if blocked:
            attrs["blockers"], attrs["options"] = options[0][0], options
        edges.append((u, v, attrs))
    graph.add_edges_from(edges)
    return graph


def _rows_to_tuples(mask: np.ndarray) -> list[tuple[int, ...]]:
    """The column indices of the True entries of each row, as tuples."""
    rows, cols = np.nonzero(mask)
    out: list[list[int]] = [[] for _ in range(len(mask))]
    for r, c in zip(rows.tolist(), cols.tolist()):
        out[r].append(c)
    return [tuple(x) for x in out]


def build(scene: Scene, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> nx.Graph:
    """Build the T-graph of a scene (cached per scene and geometry).

    Returns:
        An undirected graph: object nodes ``0..N-1`` (attribute ``present``), robot
        nodes ``N + r`` (attribute ``robot``); edges carry ``length`` (m) and
        ``weight`` (the ORP cost of a strict path); robot edges also ``entry`` (the
        chosen entry point outside the opening). Every edge is clear of all other
        present objects.
        Do not mutate it: it is shared through the cache.
    """
    return _build_cached(scene, geometry)


def clear_caches() -> None:
    """Forget every cached sweep and graph (benchmarks time cold builds)."""
    for cached in (_sweeps, _build_cached, _blocked_graph, _robot_view, _hop_table, _relocation_plan_cached,
                   corridor._in_reach):
        cached.cache_clear()


@lru_cache(maxsize=512)
def _robot_view(scene: Scene, robot: int, geometry: ArmGeometry) -> nx.DiGraph:
    """The T-graph as robot ``robot`` travels it (cached): directed, outward from its node.

    Only its own robot node and the objects it can pick; a hop u -> v only where
    the wrist can hold the hop's direction (:func:`_hop_ok`); no edge to an object
    whose motion failed for this robot (the paper invalidates that robot-object edge).
    """
    graph = build(scene, geometry)
    reach = in_reach(scene, robot, geometry)
    src, n = robot_node(scene, robot), scene.n_objects
    # Present objects out of reach cannot be picked, so they cannot be on its path.
    keep = [k for k in range(n) if reach[k] or k not in scene.present]
    failed = {o for r, o in scene.failed if r == robot}
    hop_ok = _hop_ok(scene, robot, geometry)
    view = nx.DiGraph()
    view.add_nodes_from([src] + keep)
    for o in graph.neighbors(src):
        if o in view and o not in failed:
            view.add_edge(src, o, **graph.edges[src, o])
    sub = graph.subgraph(keep)
    for a, b, d in sub.edges(data=True):
        if hop_ok(a, b):
            view.add_edge(a, b, **d)
        if hop_ok(b, a):
            view.add_edge(b, a, **d)
    return view


def _hop_ok(scene: Scene, robot: int, geometry: ArmGeometry):
    """``ok(u, v)``: the robot can move the hand straight from object u's spot to v's.

    A side grasp holds the hand's yaw along the direction of travel, so the hand
    must be able to hold that yaw at u, half-way and at v (the robot's capability
    map, at v's grasp height). Without this, a bent access path through a vacated
    spot could approach an object sideways or from behind, which the arm cannot do
    (it showed as grasp-pose collisions in motion planning).
    """
    table = _hop_table(
        scene.positions.tobytes(), geometry.grasp_height(scene.heights).tobytes(),
        capability.layout_key(scene, robot), geometry.max_yaw,
    )
    return lambda u, v: bool(table[u, v])


@lru_cache(maxsize=256)
def _hop_table(
    positions: bytes, grasp_z: bytes, layout: capability.LayoutKey, max_yaw: float | None
) -> np.ndarray:
    """(N, N) bool: the hand can hold hop u -> v's yaw at u, half-way and at v
    (and, with ``max_yaw``, the hop stays that close to the bearing at both ends).

    Keyed by the positions, not the scene, so every state of an episode shares it.
    """
    pos = np.frombuffer(positions).reshape(-1, 2)
    gz = np.frombuffer(grasp_z)
    cmap = capability.for_layout(layout)
    base = (layout.base_x, layout.mount.base_y)
    d = pos[None, :, :] - pos[:, None, :]  # d[u, v] = pos[v] - pos[u]
    yaw = np.rad2deg(np.arctan2(d[..., 0], d[..., 1]))
    z = np.broadcast_to(gz[None, :], yaw.shape)
    ok = np.ones(yaw.shape, dtype=bool)
    for s in (0.0, 0.5, 1.0):
        pt = pos[:, None, :] + s * d
        ok &= cmap.can_pose(pt[..., 0] - base[0], pt[..., 1], z, yaw)
    if max_yaw is not None:
        bearing = pos - np.asarray(base, dtype=float)
        d_norm, b_norm = np.linalg.norm(d, axis=-1), np.linalg.norm(bearing, axis=-1)
        cos_lim = np.cos(np.deg2rad(max_yaw))
        ok &= np.einsum("uvk,vk->uv", d, bearing) >= cos_lim * np.maximum(d_norm * b_norm[None, :], 1e-12)
        ok &= np.einsum("uvk,uk->uv", d, bearing) >= cos_lim * np.maximum(d_norm * b_norm[:, None], 1e-12)
    return ok


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    """Angle (rad) between two 2-D vectors."""
    cos = float(a @ b) / max(float(np.linalg.norm(a) * np.linalg.norm(b)), 1e-12)
    return float(np.arccos(np.clip(cos, -1.0, 1.0)))


def _strict_plan(scene: Scene, robot: int, geometry: ArmGeometry) -> list[int]:
    """The path through the fewest present objects with every hop clear ([] if none)."""
    view = _robot_view(scene, robot, geometry)
    if scene.target not in view:
        return []
    try:
        path = nx.dijkstra_path(view, robot_node(scene, robot), scene.target, weight="weight")
    except nx.NetworkXNoPath:
        return []
    present = scene.present
    return [k for k in path[1:] if k in present]


def _blocker_order(  # noqa: C901 - the search's edge rules are one closure set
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
    graph = _blocked_graph(scene, geometry)
    n, src = scene.n_objects, robot_node(scene, robot)
    present = scene.present_mask.copy()
    present[sorted(gone)] = False
    cost = present.astype(float)  # numpy bools would add as logical or
    # The path's own nodes are the robot's to pick; any robot may clear a blocker.
    own = present & in_reach(scene, robot, geometry)
    removable = present & np.any([in_reach(scene, r, geometry) for r in range(scene.num_robots)], axis=0)
    # An object whose motion failed for every robot stays put until failures are
    # retried, so the path must go around it rather than through it.
    for k in range(n):
        if all((r, k) in scene.failed for r in range(scene.num_robots)):
            removable[k] = own[k] = False
    failed = {o for r, o in scene.failed if r == robot}
    hop_ok = _hop_ok(scene, robot, geometry)

    def clearable(blockers: tuple[int, ...]) -> list[int] | None:
        """The blockers still present, or None if the corridor cannot be cleared."""
        left = [k for k in blockers if present[k]]
        if not all(removable[k] for k in left):
            return None  # nobody can clear this corridor
        if goal in left or scene.target in left:
            return None  # the goal comes last, and the target leaves the shelf last
        return left

    def entry_option(o: int, d: dict):
        """The robot edge's entry with the fewest blockers left, then the closest to
        the bearing: (blockers left, entry, length), or None if it cannot be cleared
        (as the edge of the scene without ``gone`` would be)."""
        blockers, entry, length, _ = min(d["options"], key=lambda t: (sum(present[k] for k in t[0]), t[3]))
        left = clearable(blockers)
        return None if left is None else (left, entry, length)

    def weight(u: int, v: int, d: dict) -> float | None:
        # networkx calls weight(current, neighbour): the hop is travelled u -> v.
        if u < n and v < n and not hop_ok(u, v):
            return None
        ends = (u, v)
        if any(k >= n and k != src for k in ends):  # another robot's node
            return None
        if any(k < n and present[k] and not own[k] for k in ends):
            return None
        if src in ends:
            o = v if u == src else u
            option = None if o in failed else entry_option(o, d)
            if option is None:
                return None
            left, _, length = option
            return length + OBJECT_COST * (0.5 * cost[o] + len(left))
        left = clearable(d["blockers"])
        if left is None:
            return None
        return d["length"] + OBJECT_COST * (0.5 * (cost[u] + cost[v]) + len(left))

    try:
        path = nx.dijkstra_path(graph, src, goal, weight=weight)
    except nx.NetworkXNoPath:
        return []
    order: list[int] = []
    for a, b in zip(path, path[1:]):
        d = graph.edges[a, b]
        if a == src:
            left, start, _ = entry_option(b, d)
        else:
            left, start = clearable(d["blockers"]), scene.positions[a]
        end = scene.positions[b]
        # Along the hop from a to b, nearest a first.
        along = sorted(left, key=lambda k: float((scene.positions[k] - start) @ (end - start)))
        for k in along + ([b] if present[b] else []):
            if k not in order:
                order.append(k)
    return order


def _replay(scene: Scene, robot: int, order: list[int], geometry: ArmGeometry) -> list[int] | None:
    """Replay ``order`` by accessibility; the executable plan, or None if it gets stuck.

    At every turn the team takes the first remaining object some robot can pick.
    When none can be picked (a blocker beside the path needs its own corridor, which
    may meet objects the path's corridors did not), it looks one step ahead: it takes
    the accessible object after whose removal the minimum-blocker path to the target
    is shortest (ties to the lowest index), and follows that path. A plan longer than
    twice the first estimate plus two counts as stuck.
    """
    plan, remaining, s = [], list(order), scene
    limit = 2 * len(order) + 2
    while s.target_present:
        if len(plan) >= limit:
            return None
        acc = set().union(*(accessible(s, r, geometry) for r in range(s.num_robots)))
        nxt = next((k for k in remaining if k in acc), None)
        if nxt is None:
            # Scored on the state after the relocation, failed pairs retried as the env does.
            retried = s.clear_failed()
            options = [(len(o), a, o) for a in sorted(acc)
                       if (o := _blocker_order(retried, robot, geometry, gone=frozenset({a})))]
            if not options:
                return None
            _, nxt, remaining = min(options, key=lambda t: t[:2])
            remaining = list(remaining)
        else:
            remaining.remove(nxt)
        plan.append(nxt)
        s = s.after_relocation(nxt)  # the env's rule: failed pairs are retried
    return plan


def relocation_plan(scene: Scene, robot: int, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> list[int]:
    """The robot's relocation plan O_R: present objects to relocate, target last.

    The minimum-blocker path's objects replayed by accessibility, else the strict
    T-graph path (module docs). Every object of the plan is accessible to some robot
    once the earlier ones are gone.

    Returns:
        Object indices in relocation order, ending with the target; ``[]`` when the
        target is already out or the robot has no executable plan.
    """
    return list(_relocation_plan_cached(scene, robot, geometry))


@lru_cache(maxsize=2048)
def _relocation_plan_cached(scene: Scene, robot: int, geometry: ArmGeometry) -> tuple[int, ...]:
    # The env, the sampler and every policy ask for the same states' plans.
    if not scene.target_present:
        return ()
    order = _blocker_order(scene, robot, geometry)
    plan = _replay(scene, robot, order, geometry) if order else None
    return tuple(_strict_plan(scene, robot, geometry) if plan is None else plan)


def plans(scene: Scene, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> list[list[int]]:
    """Every robot's relocation plan, robot 0 first."""
    return [relocation_plan(scene, r, geometry) for r in range(scene.num_robots)]


def _vacated_component(scene: Scene, robot: int, geometry: ArmGeometry) -> tuple[nx.DiGraph, set[int]]:
    """The robot's view and the nodes it reaches through vacated spots only."""
    view = _robot_view(scene, robot, geometry)
    src = robot_node(scene, robot)
    free = nx.subgraph_view(view, filter_node=lambda k: k == src or k in scene.removed)
    return view, nx.descendants(free, src) | {src}


def accessible(scene: Scene, robot: int, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> set[int]:
    """Present objects the robot can pick now.

    An object is accessible when a path from the robot's node reaches it whose inner
    nodes are all vacated waypoints, it is within reach, and (robot, object) has not
    failed in motion planning.
    """
    view, reached = _vacated_component(scene, robot, geometry)
    present = scene.present
    out = {k for u in reached for k in view.successors(u) if k in present}
    return {k for k in out if (robot, k) not in scene.failed}


def access_path(
    scene: Scene, robot: int, obj: int, geometry: ArmGeometry = DEFAULT_GEOMETRY
) -> np.ndarray | None:
    """Waypoints (K, 2) from the robot's entry point to ``obj`` through vacated spots.

    The shortest such path; the motion layer approaches along its last segment.
    None when ``obj`` is not accessible to ``robot``.
    """
    if obj not in accessible(scene, robot, geometry):
        return None
    view, reached = _vacated_component(scene, robot, geometry)
    sub = view.subgraph(reached | {obj})
    path = nx.dijkstra_path(sub, robot_node(scene, robot), obj, weight="length")
    entry = view.edges[path[0], path[1]]["entry"]
    return np.vstack([entry, scene.positions[path[1:]]])


def approach_paths(
    scene: Scene, robot: int, obj: int, geometry: ArmGeometry = DEFAULT_GEOMETRY
) -> list[np.ndarray]:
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
        f = _sweeps(scene, geometry).fan  # swept once per scene for the T-graph
        ok = f.clear[obj] & f.by_robot[robot, obj]
        candidates += [np.vstack([e, target]) for e in f.entries[obj][ok]]
    sub = view.subgraph(reached)
    for u in sorted(view.predecessors(obj)):
        if u != src and u in reached:
            hops = nx.dijkstra_path(sub, src, u, weight="length")
            entry = view.edges[hops[0], hops[1]]["entry"]
            candidates.append(np.vstack([entry, scene.positions[hops[1:]], target]))
    paths: list[np.ndarray] = []
    for c in candidates:
        if not any(len(c) == len(p) and np.allclose(c, p) for p in paths):
            paths.append(np.asarray(c, dtype=float))
    base = np.asarray(scene.robots[robot], dtype=float)
    return sorted(paths, key=lambda p: _angle(target - p[-2], target - base))


def approach_points(
    scene: Scene, robot: int, obj: int, geometry: ArmGeometry = DEFAULT_GEOMETRY
) -> list[np.ndarray]:
    """The point each of :func:`approach_paths` comes into ``obj`` from, best first."""
    points: list[np.ndarray] = []
    for p in approach_paths(scene, robot, obj, geometry):
        if not any(np.allclose(p[-2], q) for q in points):
            points.append(p[-2])
    return points

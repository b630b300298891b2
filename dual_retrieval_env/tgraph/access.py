"""Access queries: what a robot can pick now, and along which approach paths.

Robot r can pick object o (access) when a path from r's node in its view of the
T-graph reaches o whose inner nodes are all vacated spots, and (r, o) has not failed
in motion planning. Its view is the strict T-graph travelled outward: out of its own
node along the entries of the fan its arm can take and nothing present blocks
(:mod:`~dual_retrieval_env.tgraph.entry_fan`), then hop by hop along corridors clear
of every present object whose direction the wrist can hold, each hop into a present
object ending in a grasp the forearm clears (:mod:`~dual_retrieval_env.tgraph.hops`);
only through objects within its reach. The motion layer approaches along such a
path's last segment (:func:`access_path`), or along any other clear one
(:func:`approach_paths`).

Each state's answer is computed once per robot, on object sets
(:func:`state_access`, the kernel :func:`~dual_retrieval_env.tgraph.kernels.access`);
``tests/reference_tgraph.py`` builds the view with networkx and travels it, and the
tests compare the two on random states.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dual_retrieval_env.tgraph import entry_fan, sets, tables
from dual_retrieval_env.tgraph.corridor import DEFAULT_GEOMETRY, ArmGeometry
from dual_retrieval_env.tgraph.tables import Tables
from dual_retrieval_env.world.scene import Scene

__all__ = [
    "Access",
    "access_path",
    "accessible",
    "approach_paths",
    "approach_points",
    "entry_access",
    "rank_approaches",
    "remember_access",
    "state_access",
]


@dataclass(frozen=True)
class Access:
    """One robot's access in one state.

    Attributes:
        accessible: The objects it can pick.
        reached: The vacated spots it reaches through vacated spots only.
        first: Its node's successors in its view (objects and vacated spots).
        rows: (N, W) the hops out of each ``reached`` spot, as sets (zero elsewhere).
    """

    accessible: int
    reached: int
    first: int
    rows: np.ndarray


def state_access(t: Tables, robot: int, present: int, failed: int) -> Access:
    """The robot's :class:`Access` with ``present`` objects and its ``failed`` ones (memoised)."""
    memo = t.memo("access")
    key = (robot, present, failed)
    out = memo.get(key)
    if out is None:
        rt, state = t.robots[robot], (t.words(present), t.words(failed))
        acc, reached, first, rows = tables.state_kernels().access(
            t.n, *state, rt.reach_words, rt.usable, rt.hits, t.pair_row, t.pair_blk, rt.hop, rt.grasp
        )
        out = memo[key] = Access(sets.from_words(acc), sets.from_words(reached), sets.from_words(first), rows)
    return out


def remember_access(t: Tables, robot: int, present: int, failed: int, words: np.ndarray) -> Access:
    """Memoise one robot's access in one state, computed elsewhere, as :func:`state_access`
    answers it: ``words`` (3 + N, W) are the compiled access's accessible, reached and first
    sets, then its rows (:func:`~dual_retrieval_env.tgraph.state_kernels.state_answers`)."""
    if words.shape[1] == 1:  # each set is its one word
        acc, reached, first = words[:3, 0].tolist()
    else:
        acc, reached, first = (sets.from_words(x) for x in words[:3])
    out = t.memo("access")[robot, present, failed] = Access(acc, reached, first, words[3:])
    return out


def accessible(scene: Scene, robot: int, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> set[int]:
    """Present objects the robot can pick now.

    An object is accessible when a path from the robot's node reaches it whose inner
    nodes are all vacated waypoints, it is within reach, and (robot, object) has not
    failed in motion planning.
    """
    t, s = tables.view(scene, geometry)
    return set(sets.members(state_access(t, robot, s.present, s.failed[robot]).accessible))


def entry_access(scene: Scene, obj: int, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> np.ndarray:
    """(R,) bool: which robots can pick ``obj`` straight from their node, along a clear
    entry of the fan (no vacated spot on the way).

    A subset of :func:`accessible`, and the same with nothing vacated, computed from
    the fan into ``obj`` alone, and only as far as it takes (no corridor of another
    object is swept): the sampler rejects trivial draws with it before sweeping the
    whole scene.
    """
    if obj in scene.removed:
        return np.zeros(scene.num_robots, dtype=bool)
    skip = np.array([(r, obj) in scene.failed for r in range(scene.num_robots)])
    return entry_fan.clear_entries(scene, geometry, obj, skip)


def _polyline(t: Tables, robot: int, present: int, a: Access, allowed: int, goal: int, *tail: np.ndarray) -> np.ndarray:
    """The shortest path by length from the robot's node to ``goal`` through ``allowed``
    spots of its view (as ``networkx.dijkstra_path`` over the view restricted to them),
    as a polyline: the entry point of its robot edge, the spots it passes, then ``tail``."""
    rt = t.robots[robot]
    return tables.state_kernels().access_polyline(
        t.n,
        t.num_robots,
        robot,
        t.words(present),
        t.words(a.first),
        a.rows,
        t.words(allowed),
        goal,
        np.array(tail, dtype=float).reshape(len(tail), 2),
        (rt.usable, rt.hits, rt.dev, t.back, t.entries),
        (t.pair_row, t.pair_len),
        t.positions,
    )


def access_path(scene: Scene, robot: int, obj: int, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> np.ndarray | None:
    """Waypoints (K, 2) from the robot's entry point to ``obj`` through vacated spots.

    The shortest such path; the motion layer approaches along its last segment.
    None when ``obj`` is not accessible to ``robot``. Memoised (the time model and the
    geometric executor's conflict payload both ask for it): the array is read-only.
    """
    t, s = tables.view(scene, geometry)
    memo, key = t.memo("access_path"), (robot, s.present, s.failed[robot], obj)
    if key in memo:
        return memo[key]
    a = state_access(t, robot, s.present, s.failed[robot])
    path = None
    if a.accessible >> obj & 1:
        path = _polyline(t, robot, s.present, a, a.reached | 1 << obj, obj)
        path.flags.writeable = False  # shared through the memo
    memo[key] = path
    return path


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    """Angle (rad) between two 2-D vectors."""
    cos = float(a @ b) / max(float(np.linalg.norm(a) * np.linalg.norm(b)), 1e-12)
    return float(np.arccos(np.clip(cos, -1.0, 1.0)))


def approach_paths(scene: Scene, robot: int, obj: int, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> list[np.ndarray]:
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
    t, s = tables.view(scene, geometry)
    a = state_access(t, robot, s.present, s.failed[robot])
    target = t.positions[obj]
    candidates = [path]
    if a.first >> obj & 1:  # every clear entry of the fan, not only the chosen one
        rt = t.robots[robot]
        ok = rt.usable[obj] & ~(rt.hits[obj] & t.words(s.present)).any(axis=-1)
        candidates += [np.vstack([e, target]) for e in t.entries[obj][ok]]
    for u in sets.members(a.reached):  # the vacated spots reached that hop into obj
        if sets.from_words(a.rows[u]) >> obj & 1:
            candidates.append(_polyline(t, robot, s.present, a, a.reached, u, target))
    return rank_approaches(candidates, target, np.asarray(scene.robots[robot], dtype=float))


def rank_approaches(candidates: list[np.ndarray], target: np.ndarray, base: np.ndarray) -> list[np.ndarray]:
    """The distinct approach polylines into ``target``, ordered by how far their last hop
    turns the wrist from the base-to-object bearing (first seen first on ties)."""
    paths: list[np.ndarray] = []
    for c in candidates:
        if not any(len(c) == len(p) and np.allclose(c, p) for p in paths):
            paths.append(np.asarray(c, dtype=float))
    return sorted(paths, key=lambda p: _angle(target - p[-2], target - base))


def approach_points(scene: Scene, robot: int, obj: int, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> list[np.ndarray]:
    """The point each of :func:`approach_paths` comes into ``obj`` from, best first."""
    points: list[np.ndarray] = []
    for p in approach_paths(scene, robot, obj, geometry):
        if not any(np.allclose(p[-2], q) for q in points):
            points.append(p[-2])
    return points

"""The T-graph of one geometry as tables over object sets, and its states as sets.

Pure numpy (the kernels it hands its arrays to are numba). Everything about a
scene's corridors that does not depend on which objects are present -- which pairs
stay off the walls, what each pair's corridor and each entry direction sweeps
through, the hops each wrist can hold, what each forearm touches at a grasp -- is
computed once per geometry (:func:`view`, from :mod:`~dual_retrieval_env.tgraph.graph`,
:mod:`~dual_retrieval_env.tgraph.entry_fan` and :mod:`~dual_retrieval_env.tgraph.hops`)
and kept as sets (:mod:`~dual_retrieval_env.tgraph.sets`): a corridor is usable in a
state when its set of blockers misses the state's present objects. A state is then
just two sets, the present objects and each robot's failed ones (:class:`State`),
and the answers of the queries on it are memoised here, keyed by those sets
(:meth:`Tables.memo`): every state of an episode, of a plan's replay and of a
policy's search tree shares one :class:`Tables`.

A geometry's tables can also be stored and handed back: :func:`tables_arrays` gives
them as fixed-shape arrays (:func:`array_shapes`), and :func:`provide` hands such
arrays in, so that the geometry's next view assembles them instead of sweeping (a
scene bank built with ``--tables`` does this for every scene it gives).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache
from types import ModuleType
from typing import NamedTuple

import numpy as np

from dual_retrieval_env.tgraph import entry_fan, graph, hops, sets
from dual_retrieval_env.tgraph.corridor import ArmGeometry, in_reach
from dual_retrieval_env.world.memo import scene_cache
from dual_retrieval_env.world.scene import Scene

__all__ = [
    "ARRAYS",
    "PROVIDED_LIMIT",
    "RobotTables",
    "State",
    "Tables",
    "array_shapes",
    "forget",
    "provide",
    "state_kernels",
    "tables_arrays",
    "view",
]

#: Answers memoised per query kind and geometry before the memo starts afresh.
MEMO_LIMIT = 8192


@cache
def state_kernels() -> ModuleType:
    """The compiled state queries (:mod:`~dual_retrieval_env.tgraph.state_kernels`), imported on
    first use: numba takes about 0.5 s to load, and importing the package stays light."""
    from dual_retrieval_env.tgraph import state_kernels as compiled

    return compiled


@dataclass(frozen=True, eq=False)
class RobotTables:
    """One robot's side of the tables.

    Attributes:
        reach: The objects within its reach (:func:`~dual_retrieval_env.tgraph.corridor.in_reach`).
        reach_words: ``reach`` as (W,) words.
        usable: (N, F) the entry directions it can come in along, off the walls.
        hits: (N, F, W) what blocks it along each: the corridor's objects and its own
            forearm's at the grasp (every object present).
        dev: (N, F) each direction's angle from its base-to-object bearing.
        hop: (N, N) its wrist holds the hop u -> v (:func:`~dual_retrieval_env.tgraph.hops.hop_table`).
        grasp: (N, N, W) what its forearm touches grasping v after the hop u -> v
            (:func:`~dual_retrieval_env.tgraph.hops.hop_grasp_clear`; empty where no edge may join u, v).
    """

    reach: int
    reach_words: np.ndarray
    usable: np.ndarray
    hits: np.ndarray
    dev: np.ndarray
    hop: np.ndarray
    grasp: np.ndarray


class State(NamedTuple):
    """A state of a geometry as sets: the present objects and each robot's failed ones.

    A tuple (not a dataclass): every memo of the state's answers is keyed by it, and a
    tuple of ints hashes in C and is no work for the garbage collector.
    """

    present: int
    failed: tuple[int, ...]


@dataclass(frozen=True, eq=False)
class Tables:
    """The T-graph of one geometry (every object present) over object sets.

    Attributes:
        n, num_robots, target: Objects, robots, the target's index.
        w: Words per set (:func:`~dual_retrieval_env.tgraph.sets.words`).
        positions: (N, 2) object centres.
        pair_len: (E,) the lengths of the wall-clear object pairs a < b, in index order.
        pair_blk: (E, W) what each pair's corridor sweeps through (every object present).
        pair_row: (N, N) each pair's row (-1: no edge may join them).
        entries, back: (N, F, 2) each entry direction's point in front of the
            opening; (N, F) its corridor's length.
        robots: Each robot's :class:`RobotTables`.
        compiled: ``(arms, pairs, fan)`` as the plan kernels take them
            (:func:`~dual_retrieval_env.tgraph.state_kernels.relocation_plan`): the robots'
            tables stacked, robot first (reach, the objects some robot reaches, usable,
            hits, dev, hop, grasp), the pairs' (a, b, row, blockers, length) and the
            fan's (entries, back).
    """

    n: int
    num_robots: int
    target: int
    w: int
    positions: np.ndarray
    pair_len: np.ndarray
    pair_blk: np.ndarray
    pair_row: np.ndarray
    entries: np.ndarray
    back: np.ndarray
    robots: tuple[RobotTables, ...]
    compiled: tuple = field(repr=False)
    _memo: dict = field(default_factory=dict, repr=False)

    def words(self, mask: int) -> np.ndarray:
        """A set as the kernels take it (memoised: a state's sets recur in every query of the
        state, and the kernels never write their inputs)."""
        memo = self.memo("set_words")
        out = memo.get(mask)
        if out is None:
            out = memo[mask] = sets.to_words(mask, self.w)
        return out

    def memo(self, kind: str) -> dict:
        """The memoised answers of one query kind (afresh every ``MEMO_LIMIT`` entries)."""
        d = self._memo.get(kind)
        if d is None or len(d) >= MEMO_LIMIT:
            d = self._memo[kind] = {}
        return d


#: The last :func:`view`: scene, geometry, tables, state. The env, the time model and a
#: policy view one state several times in a row; this answers them without hashing it.
_LAST_VIEW: list = [None] * 4


def view(scene: Scene, geometry: ArmGeometry) -> tuple[Tables, State]:
    """A scene as the core sees it: its geometry's tables (cached per geometry: every state
    shares them) and its state (cached per scene)."""
    last = _LAST_VIEW
    if scene is last[0] and geometry is last[1]:
        return last[2], last[3]
    t, state = _tables(scene.base, geometry), _state(scene)
    last[:] = scene, geometry, t, state
    return t, state


@scene_cache(maxsize=4096)
def _state(scene: Scene) -> State:
    # Cached per scene (not holding its tables, which have their own cache).
    failed = [0] * scene.num_robots
    for r, o in scene.failed:
        failed[r] |= 1 << o
    return State(((1 << scene.n_objects) - 1) ^ sets.from_indices(scene.removed), tuple(failed))


#: The arrays of :func:`tables_arrays`, each of one shape for every geometry of N
#: objects and R robots (:func:`array_shapes`).
ARRAYS = ("walls", "pair_blk", "pair_len", "reach", "usable", "hits", "dev", "hop", "grasp", "entries", "back")
#: Tables handed in ready-made (:func:`provide`), taken by their geometry's next build.
_PROVIDED: dict[tuple[Scene, ArmGeometry], dict[str, np.ndarray]] = {}
#: Provided tables kept at most (a reset provides one and views it at once).
PROVIDED_LIMIT = 8


def array_shapes(n: int, num_robots: int, geometry: ArmGeometry) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """The shape and dtype of each of :data:`ARRAYS` for ``n`` objects and ``num_robots`` robots.

    P = n (n - 1) / 2 object pairs (``np.triu_indices(n, 1)`` order), W words per set,
    F entry directions of ``geometry``'s fan.
    """
    p, w, f, r = n * (n - 1) // 2, sets.words(n), len(entry_fan.directions(geometry)[0]), num_robots
    u8, b, f8 = np.dtype(np.uint64), np.dtype(bool), np.dtype(np.float64)
    return {
        "walls": ((p,), b),
        "pair_blk": ((p, w), u8),
        "pair_len": ((p,), f8),
        "reach": ((r, w), u8),
        "usable": ((r, n, f), b),
        "hits": ((r, n, f, w), u8),
        "dev": ((r, n, f), f8),
        "hop": ((r, n, n), b),
        "grasp": ((r, n, n, w), u8),
        "entries": ((n, f, 2), f8),
        "back": ((n, f), f8),
    }


def tables_arrays(t: Tables) -> dict[str, np.ndarray]:
    """A geometry's tables as the fixed-shape arrays of :func:`array_shapes` (a scene bank
    stores them; :func:`provide` takes them back). Pairs off the walls get empty rows."""
    (reach, _, usable, hits, dev, hop, grasp), (a, b, _, blk, length), (entries, back) = t.compiled
    p, n = t.n * (t.n - 1) // 2, t.n
    k = a * n - a * (a + 1) // 2 + (b - a - 1)  # each pair's position in np.triu_indices order
    walls, pair_blk, pair_len = np.zeros(p, dtype=bool), np.zeros((p, t.w), dtype=np.uint64), np.zeros(p)
    walls[k], pair_blk[k], pair_len[k] = True, blk, length
    out = {"walls": walls, "pair_blk": pair_blk, "pair_len": pair_len, "reach": reach, "usable": usable}
    return {**out, "hits": hits, "dev": dev, "hop": hop, "grasp": grasp, "entries": entries, "back": back}


def provide(base: Scene, geometry: ArmGeometry, arrays: dict[str, np.ndarray]) -> None:
    """Hand in the tables of ``base``'s geometry, computed elsewhere (:func:`tables_arrays`).

    Its next view then assembles them instead of sweeping the geometry (unless it is
    cached already). A scene bank provides the tables it stored for a scene it gives.
    The arrays must be those :func:`tables_arrays` gave for this very geometry: they are
    trusted, not checked.
    """
    while len(_PROVIDED) >= PROVIDED_LIMIT:
        del _PROVIDED[next(iter(_PROVIDED))]
    _PROVIDED[base, geometry] = arrays


def forget() -> None:
    """Drop what this module holds besides its scene caches: the tables handed in by
    :func:`provide` that no view has taken yet, and the last view."""
    _PROVIDED.clear()
    _LAST_VIEW[:] = [None] * 4


@scene_cache(maxsize=256)
def _tables(base: Scene, geometry: ArmGeometry) -> Tables:
    given = _PROVIDED.pop((base, geometry), None)
    if given is not None:
        return _from_arrays(base, given)
    swept = graph.sweeps(base, geometry)
    fan, robots = swept.fan, range(base.num_robots)
    ok = np.flatnonzero(swept.walls)
    w = sets.words(base.n_objects)
    return _assemble(
        base,
        swept.i[ok],
        swept.j[ok],
        sets.pack(swept.hits[ok]),
        swept.length[ok],
        # Every robot's tables stacked (robot first), as the plan kernels take them.
        np.array([sets.to_words(sets.from_bools(in_reach(base, r, geometry)), w) for r in robots]),
        np.array([fan.by_robot[r] & fan.walls for r in robots]),
        sets.pack(np.array([fan.robot_hits(r) for r in robots])),
        np.array([graph.yaw_devs(base, r, geometry) for r in robots]),
        np.array([hops.hop_table(base, r, geometry) for r in robots]),
        np.array([hops.hop_grasp_hits(base, r, geometry) for r in robots]),
        fan.entries,
        fan.back,
    )


def _from_arrays(base: Scene, a: dict[str, np.ndarray]) -> Tables:
    """The tables of :func:`tables_arrays`' arrays."""
    i, j = graph.pair_indices(base.n_objects)
    ok = np.flatnonzero(a["walls"])
    rest = (a[name] for name in ARRAYS[3:])
    return _assemble(base, i[ok], j[ok], a["pair_blk"][ok], a["pair_len"][ok], *rest)


def _assemble(
    base: Scene,
    pair_a: np.ndarray,
    pair_b: np.ndarray,
    pair_blk: np.ndarray,
    pair_len: np.ndarray,
    reach: np.ndarray,
    usable: np.ndarray,
    hits: np.ndarray,
    dev: np.ndarray,
    hop: np.ndarray,
    grasp: np.ndarray,
    entries: np.ndarray,
    back: np.ndarray,
) -> Tables:
    """The :class:`Tables` of a geometry's wall-clear pairs (a < b, index order) and its stacked robot tables."""
    n, w = base.n_objects, sets.words(base.n_objects)
    pair_a, pair_b = (np.ascontiguousarray(x, dtype=np.int64) for x in (pair_a, pair_b))
    pair_row = np.full((n, n), -1, dtype=np.int64)
    pair_row[pair_a, pair_b] = pair_row[pair_b, pair_a] = np.arange(len(pair_a))
    pairs = (pair_a, pair_b, pair_row, np.ascontiguousarray(pair_blk), np.ascontiguousarray(pair_len))
    stack = tuple(np.ascontiguousarray(x) for x in (reach, usable, hits, dev, hop, grasp))
    reach_sets = [sets.from_words(words) for words in stack[0]]
    reach_any = 0
    for mask in reach_sets:
        reach_any |= mask
    back = np.ascontiguousarray(back)
    return Tables(
        n=n,
        num_robots=base.num_robots,
        target=base.target,
        w=w,
        positions=base.positions,
        pair_len=pairs[4],
        pair_blk=pairs[3],
        pair_row=pair_row,
        entries=entries,
        back=back,
        robots=tuple(RobotTables(reach_sets[r], *(x[r] for x in stack)) for r in range(base.num_robots)),
        compiled=((stack[0], sets.to_words(reach_any, w), *stack[1:]), pairs, (entries, back)),
    )

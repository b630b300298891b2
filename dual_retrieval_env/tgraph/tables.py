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
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache
from types import ModuleType

import numpy as np

from dual_retrieval_env.tgraph import graph, hops, sets
from dual_retrieval_env.tgraph.corridor import ArmGeometry, in_reach
from dual_retrieval_env.world.memo import scene_cache
from dual_retrieval_env.world.scene import Scene

__all__ = ["RobotTables", "State", "Tables", "state_kernels", "view"]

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


@dataclass(frozen=True)
class State:
    """A state of a geometry as sets: the present objects and each robot's failed ones."""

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
        """A set as the kernels take it."""
        return sets.to_words(mask, self.w)

    def memo(self, kind: str) -> dict:
        """The memoised answers of one query kind (afresh every ``MEMO_LIMIT`` entries)."""
        d = self._memo.get(kind)
        if d is None or len(d) >= MEMO_LIMIT:
            d = self._memo[kind] = {}
        return d


def view(scene: Scene, geometry: ArmGeometry) -> tuple[Tables, State]:
    """A scene as the core sees it: its geometry's tables (cached per geometry: every state
    shares them) and its state (cached per scene)."""
    return _tables(scene.base, geometry), _state(scene)


@scene_cache(maxsize=4096)
def _state(scene: Scene) -> State:
    # Cached per scene (not holding its tables, which have their own cache).
    failed = [0] * scene.num_robots
    for r, o in scene.failed:
        failed[r] |= 1 << o
    return State(((1 << scene.n_objects) - 1) ^ sets.from_indices(scene.removed), tuple(failed))


@scene_cache(maxsize=256)
def _tables(base: Scene, geometry: ArmGeometry) -> Tables:
    swept = graph.sweeps(base, geometry)
    n, w, fan, robots = base.n_objects, sets.words(base.n_objects), swept.fan, range(base.num_robots)
    ok = np.flatnonzero(swept.walls)
    pair_a, pair_b = (np.ascontiguousarray(a, dtype=np.int64) for a in (swept.i[ok], swept.j[ok]))
    pair_row = np.full((n, n), -1, dtype=np.int64)
    pair_row[pair_a, pair_b] = pair_row[pair_b, pair_a] = np.arange(len(ok))
    pairs = (pair_a, pair_b, pair_row, sets.pack(swept.hits[ok]), np.ascontiguousarray(swept.length[ok]))
    reach = [sets.from_bools(in_reach(base, r, geometry)) for r in robots]
    reach_any = 0
    for mask in reach:
        reach_any |= mask
    # Every robot's tables stacked (robot first), as the plan kernels take them.
    stack = (
        np.array([sets.to_words(mask, w) for mask in reach]),
        np.array([fan.by_robot[r] & fan.walls for r in robots]),
        sets.pack(np.array([fan.robot_hits(r) for r in robots])),
        np.array([graph.yaw_devs(base, r, geometry) for r in robots]),
        np.array([hops.hop_table(base, r, geometry) for r in robots]),
        np.array([hops.hop_grasp_hits(base, r, geometry) for r in robots]),
    )
    back = np.ascontiguousarray(fan.back)
    return Tables(
        n=n,
        num_robots=base.num_robots,
        target=base.target,
        w=w,
        positions=base.positions,
        pair_len=pairs[4],
        pair_blk=pairs[3],
        pair_row=pair_row,
        entries=fan.entries,
        back=back,
        robots=tuple(RobotTables(reach[r], *(a[r] for a in stack)) for r in robots),
        compiled=((stack[0], sets.to_words(reach_any, w), *stack[1:]), pairs, (fan.entries, back)),
    )

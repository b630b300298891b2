"""The T-graph's answers against its networkx reference on random states: counts and differences.

    python benchmarks/tgraph_equivalence.py --states 5000
    python benchmarks/tgraph_equivalence.py --states 300 --draws 40   # a quick look

The package answers state queries on object sets with compiled loops
(:mod:`dual_retrieval_env.tgraph.state_kernels`) over a geometry it computes with
compiled loops too (:mod:`dual_retrieval_env.tgraph.geometry_kernels`,
:mod:`dual_retrieval_env.arm.capability_kernel`); ``tests/reference_tgraph.py``
answers the queries by building and travelling networkx graphs, and
``tests/reference_geometry.py`` computes the geometry in numpy, as the package did
before. Both must give identical answers. Random states: a scene sampled with N drawn from 8-30, then either a
random subset of its objects relocated (the target too, now and then) and random failed
(robot, object) pairs, or the state after a few random steps of an episode (an
accessible pair relocated, or failed). Per state and robot it compares ``accessible``,
``relocation_plan``, the strict plan, ``blocker_order`` to a random goal with a random
object gone, ``access_path`` of every object and ``approach_paths`` of the accessible
ones; and, per scene, its geometry: every corridor swept on the state itself in numpy
against the package's (pairs and the entry fan, the hop tables, the hops' grasps, the
reach, the yaw deviations). ``--draws`` also replays the sampler's draws, every one of
them, judging each with both (its rejection test, ``sampling._acceptable``), so the
sampled scenes and the sampler's random stream cannot diverge.

Prints the states, queries and draws compared and every difference; exits 1 if any.
``tests/test_tgraph_reference.py`` runs a few hundred states of it on every test run.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Generator, Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for path in (ROOT, ROOT / "tests"):  # the package of this tree, and the reference beside its tests
    if str(path) not in sys.path:
        sys.path.insert(0, str(path))

import numpy as np  # noqa: E402
import reference_geometry  # noqa: E402
import reference_tgraph as ref  # noqa: E402

import dual_retrieval_env  # noqa: E402, F401  (wires Scene.sample)
from dual_retrieval_env import sampling, tgraph  # noqa: E402
from dual_retrieval_env.arm import capability  # noqa: E402
from dual_retrieval_env.tgraph import blockers, corridor, entry_fan, graph, hops  # noqa: E402
from dual_retrieval_env.tgraph.corridor import DEFAULT_GEOMETRY as G  # noqa: E402
from dual_retrieval_env.world.scene import Scene  # noqa: E402

#: Object counts of the random states.
N_RANGE = (8, 30)


def random_state(scene: Scene, rng: np.random.Generator) -> Scene:
    """``scene`` with a random subset of objects relocated and random failed pairs."""
    others = [k for k in range(scene.n_objects) if k != scene.target]
    k = int(rng.integers(0, len(others)))
    removed = {int(o) for o in rng.choice(others, size=k, replace=False)} if k else set()
    if rng.random() < 0.05:
        removed.add(scene.target)
    present = [o for o in range(scene.n_objects) if o not in removed]
    failed = set()
    if rng.random() < 0.5:
        for _ in range(int(rng.integers(1, 5))):
            failed.add((int(rng.integers(scene.num_robots)), int(present[int(rng.integers(len(present)))])))
    return Scene(scene.shelf, scene.robots, scene.objects, scene.target, frozenset(removed), frozenset(failed))


def episode_states(scene: Scene, rng: np.random.Generator, steps: int) -> Iterator[Scene]:
    """The states of a random episode: an accessible pair relocated, or (a quarter of the time) failed."""
    state = scene
    for _ in range(steps):
        yield state
        pairs = [(o, r) for r in range(state.num_robots) for o in sorted(ref.accessible(state, r))]
        if not pairs or not state.target_present:
            return
        o, r = pairs[int(rng.integers(len(pairs)))]
        state = state.with_failed(r, o) if rng.random() < 0.25 else state.after_relocation(o)


def states(count: int, seed: int = 0) -> Iterator[tuple[str, Scene]]:
    """``count`` random states, each with a label naming how it was drawn."""
    made, k = 0, 0
    while made < count:
        rng = np.random.default_rng((seed, k))
        n = int(rng.integers(N_RANGE[0], N_RANGE[1] + 1))
        scene = Scene.sample(n, np.random.default_rng((seed, k, 1)), max_attempts=400)
        drawn = (
            ((f"N={n} scene {k} random {i}", random_state(scene, rng)) for i in range(3))
            if k % 2
            else ((f"N={n} scene {k} episode step {i}", s) for i, s in enumerate(episode_states(scene, rng, 6)))
        )
        for label, state in drawn:
            if made == count:
                return
            made += 1
            yield label, state
        k += 1


def _same(a, b) -> bool:
    """Equal answers: lists, sets and None as such, arrays and lists of arrays element for element."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return a is not None and b is not None and a.shape == b.shape and np.array_equal(a, b)
    if isinstance(a, list) and a and isinstance(a[0], np.ndarray):
        return isinstance(b, list) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return a == b


def compare_state(label: str, state: Scene, rng: np.random.Generator) -> tuple[int, list[str]]:
    """Queries compared on one state, and one line per difference."""
    out, queries = [], 0

    def check(name: str, fast, reference) -> None:
        nonlocal queries
        queries += 1
        if not _same(fast, reference):
            out.append(f"{label} {name}: package {fast!r} != reference {reference!r}")

    present = sorted(state.present)
    for r in range(state.num_robots):
        acc = ref.accessible(state, r)
        check(f"robot {r} accessible", tgraph.accessible(state, r), acc)
        check(f"robot {r} relocation_plan", tgraph.relocation_plan(state, r), ref.relocation_plan(state, r))
        if state.target_present:
            check(f"robot {r} strict plan", blockers.strict_plan(state, r, G), ref.strict_plan(state, r, G))
            goal = int(rng.choice(present))
            gone = frozenset({int(rng.choice(present))} if rng.random() < 0.5 else ()) - {goal}
            check(
                f"robot {r} blocker_order goal {goal} gone {sorted(gone)}",
                blockers.blocker_order(state, r, G, goal, gone),
                ref.blocker_order(state, r, G, goal, gone),
            )
        for o in range(state.n_objects):
            check(f"robot {r} access_path {o}", tgraph.access_path(state, r, o), ref.access_path(state, r, o))
        for o in sorted(acc):
            check(f"robot {r} approach_paths {o}", tgraph.approach_paths(state, r, o), ref.approach_paths(state, r, o))
    return queries, out


def compare_geometry(label: str, state: Scene) -> tuple[int, list[str]]:
    """The state's geometry, the package's against numpy's: arrays compared, differences."""
    out, arrays = [], 0

    def check(name: str, fast: np.ndarray, reference: np.ndarray) -> None:
        nonlocal arrays
        arrays += 1
        if not np.array_equal(fast, reference):
            out.append(f"{label} {name}: {int((np.asarray(fast) != np.asarray(reference)).sum())} entries differ")

    fast, want = graph.sweeps(state, G), ref.sweeps(state, G)
    for name in ("i", "j", "length", "hits", "walls"):
        check(f"pair sweep {name}", getattr(fast, name), getattr(want, name))
    for name in ("angles", "entries", "back", "by_robot", "walls", "hits", "grasp_hits"):
        check(f"fan {name}", getattr(fast.fan, name), getattr(want.fan, name))
    objs, angles = np.arange(state.n_objects), entry_fan.directions(G)[0]
    pos, gz = state.positions, G.grasp_height(state.heights)
    for r in range(state.num_robots):
        check(f"robot {r} hop table", hops.hop_table(state, r, G), reference_geometry.hop_table(state, r, G))
        u, v = np.nonzero(hops.hop_table(state, r, G) & graph.wall_clear_pairs(state, G))
        d = pos[v] - pos[u]
        grasps = reference_geometry.grasp_hits(state, r, v, np.arctan2(d[:, 0], d[:, 1]), G)
        expected = np.zeros((state.n_objects,) * 2, dtype=bool)
        expected[u, v] = ~grasps.any(axis=1)
        check(f"robot {r} hop grasps", hops.hop_grasp_clear(state, r, G), expected)
        cmap = capability.for_robot(state, r)
        every_yaw = reference_geometry.lookup(
            cmap, "approach", (pos[:, 0] - state.robots[r][0])[:, None], pos[:, 1][:, None], gz[:, None], cmap.yaw
        )
        check(f"robot {r} reach", corridor.in_reach(state, r), every_yaw.any(axis=-1))
        check(
            f"robot {r} yaw deviations",
            corridor.yaw_dev(state, r, angles, objs),
            reference_geometry.yaw_dev(state, r, angles, objs),
        )
    return arrays, out


def reference_acceptable(scene: Scene) -> bool:
    """``sampling._acceptable`` with the reference's access and plans."""
    robots = range(scene.num_robots)
    access = [ref.accessible(scene, r) for r in robots]
    if any(scene.target in a for a in access) or not any(access):
        return False
    return any(ref.relocation_plan(scene, r) for r in robots)


def compare_draws(count: int, seed: int = 0) -> tuple[int, list[str]]:
    """Every draw the sampler judges while sampling ``count`` scenes, judged by both."""
    judged, out = 0, []
    fast = sampling._acceptable

    def both(scene: Scene) -> Generator[None, None, bool]:  # staged, as the sampler's test
        nonlocal judged
        judged += 1
        verdict = yield from fast(scene)
        if verdict != reference_acceptable(scene):
            out.append(f"draw {judged} (N={scene.n_objects}): package says {verdict}, reference {not verdict}")
        return verdict

    sampling._acceptable = both
    try:
        for k in range(count):
            rng = np.random.default_rng((seed, k))
            n = int(rng.integers(N_RANGE[0], N_RANGE[1] + 1))
            Scene.sample(n, rng, max_attempts=400)
    finally:
        sampling._acceptable = fast
    return judged, out


def run(count: int, draws: int = 0, seed: int = 0) -> tuple[int, int, int, list[str]]:
    """(states, queries and geometry arrays, draws judged, differences) of ``count`` random
    states and ``draws`` sampled scenes."""
    diffs, queries, made = [], 0, 0
    rng = np.random.default_rng(seed)
    for label, state in states(count, seed):
        q, d = compare_state(label, state, rng)
        g, e = compare_geometry(label, state)
        made, queries = made + 1, queries + q + g
        diffs += d + e
        if made % 500 == 0:
            tgraph.clear_caches()
            ref.clear_caches()
    judged, d = compare_draws(draws, seed) if draws else (0, [])
    return made, queries, judged, diffs + d


def main(argv: list[str] | None = None) -> int:
    """Compare and print the counts and every difference."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--states", type=int, default=5000)
    ap.add_argument("--draws", type=int, default=200, help="sampled scenes whose every draw is judged by both")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    made, queries, judged, diffs = run(args.states, args.draws, args.seed)
    for line in diffs:
        print(line)
    print(
        f"{made} states ({queries} queries and geometry arrays) and {judged} sampler draws compared, "
        f"{len(diffs)} differences ({time.perf_counter() - t0:.0f} s)"
    )
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main())

"""The T-graph's compiled core agrees with the networkx reference, and its fast paths with theirs.

Every answer of a state query (access, access and approach paths, the minimum-blocker
search, the strict plan, relocation plans, the sampler's verdict on its draws) is
checked against ``reference_tgraph``, which builds and travels networkx graphs per
state, on random states (``benchmarks/tgraph_equivalence.py``, which runs thousands);
the geometry's fast paths against theirs (the sweep of each state, the fan posing only
clear corridors); the compiled Dijkstra against ``networkx.dijkstra_path`` on graphs
full of ties; and ``Scene.sample`` still draws the same scenes as with the reference
access (and as pinned digests record).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json

import networkx as nx
import numpy as np
import pytest
import reference_geometry
import reference_tgraph

import dual_retrieval_env  # noqa: F401  (wires Scene.sample)
from benchmarks import tgraph_equivalence
from dual_retrieval_env import sampling, tgraph
from dual_retrieval_env.arm import capability
from dual_retrieval_env.tgraph import access, blockers, corridor, entry_fan, graph, hops, sets, tables
from dual_retrieval_env.tgraph.corridor import DEFAULT_GEOMETRY as G
from dual_retrieval_env.world.scene import Scene, Shelf

#: sha1 of ``json.dumps(Scene.sample(n, default_rng(seed)).to_dict(), sort_keys=True)``,
#: first 16 hex digits, pinned when robot 1 got its own capability map;
#: the fast paths were first pinned against commit d707f78, before them, and
#: :func:`test_sample_draws_what_the_reference_access_draws` checks them in-process.
SAMPLED = {
    (8, 0): "43260fc319dec8a6",
    (8, 1): "ebe2f3a8ef4991ea",
    (8, 2): "8a49d8d9fab50f2c",
    (8, 3): "7d31b58474febfad",
    (12, 0): "7c250925e18d37e1",
    (12, 1): "53f4d2195f89082c",
    (12, 2): "0a3585bbd8a464f4",
    (12, 3): "9f352fabea40f454",
    (20, 0): "df62ca4d31e8de4b",
    (20, 1): "180ff5fc0095cc5a",
    (20, 2): "b1eca5b69ffcebcc",
    (20, 3): "68554a10c1deeee3",
}


@pytest.mark.parametrize("n, seed", sorted(SAMPLED))
def test_sample_draws_the_same_scenes(n, seed):
    scene = Scene.sample(n, np.random.default_rng(seed))
    digest = hashlib.sha1(json.dumps(scene.to_dict(), sort_keys=True).encode()).hexdigest()[:16]
    assert digest == SAMPLED[(n, seed)]


@pytest.mark.parametrize("n, seed", [(12, 1), (20, 2)])
def test_sample_draws_what_the_reference_access_draws(n, seed, monkeypatch):
    fast = Scene.sample(n, np.random.default_rng(seed))
    tgraph.clear_caches()
    monkeypatch.setattr(sampling.tgraph, "accessible", reference_tgraph.accessible)
    assert Scene.sample(n, np.random.default_rng(seed)).to_dict() == fast.to_dict()
    tgraph.clear_caches()


def _states(seeds=range(12), steps=6):
    """States of random episodes: relocations of accessible objects, some failed pairs."""
    for seed in seeds:
        n = (8, 12, 20)[seed % 3]
        rng = np.random.default_rng(seed)
        state = Scene.sample(n, np.random.default_rng(seed))
        for _ in range(steps):
            yield state
            pairs = [(o, r) for r in range(2) for o in sorted(reference_tgraph.accessible(state, r))]
            if not pairs or not state.target_present:
                break
            o, r = pairs[int(rng.integers(len(pairs)))]
            state = state.with_failed(r, o) if rng.random() < 0.25 else state.after_relocation(o)


STATES = list(_states())


def test_sweeps_match_a_sweep_of_each_state():
    for state in STATES:
        fast, ref = graph.sweeps(state, G), reference_tgraph.sweeps(state, G)
        for name in ("i", "j", "length", "hits", "walls"):
            assert np.array_equal(getattr(fast, name), getattr(ref, name)), name
        for name in ("angles", "entries", "back", "by_robot", "walls", "hits", "grasp_hits"):
            assert np.array_equal(getattr(fast.fan, name), getattr(ref.fan, name)), name


def test_entry_access_is_access_straight_from_the_robot_node():
    for state in STATES:
        for o in sorted(state.present):
            direct = access.entry_access(state, o)
            for r in range(state.num_robots):
                if not state.removed:  # nothing vacated: the same set
                    assert direct[r] == (o in access.accessible(state, r))
                elif direct[r]:  # a subset of it otherwise
                    assert o in access.accessible(state, r)
        for u in state.removed:  # a relocated object is nobody's to pick
            assert not access.entry_access(state, u).any()
    assert any(state.removed for state in STATES)  # both branches ran


def test_entry_access_is_the_numpy_fans_clear_entries():
    # The sampler's trivial-draw test, swept only as far as it takes, against the numpy
    # fan posing the clear corridors only and the numpy reach.
    for state in STATES:
        for o in sorted(state.present):
            fan = reference_geometry.fan(state, G, np.array([o]), clear_only=True)
            want = []
            for r in range(state.num_robots):
                cmap = capability.for_robot(state, r)
                x, y, z = (
                    state.positions[o, 0] - state.robots[r][0],
                    state.positions[o, 1],
                    G.grasp_height(state.heights[o]),
                )
                reach = reference_geometry.lookup(cmap, "approach", x, y, z, cmap.yaw).any()
                want.append((r, o) not in state.failed and bool(reach) and bool(fan.clear(r, 0).any()))
            assert access.entry_access(state, o).tolist() == want


def test_hop_grasp_clear_is_every_hops_own_grasp_test():
    blocked = 0
    for state in STATES[::2]:
        n = state.n_objects
        for r in range(state.num_robots):
            swept = graph.sweeps(state, G)
            edge = np.zeros((n, n), dtype=bool)
            edge[swept.i[swept.walls], swept.j[swept.walls]] = True  # pairs a T-graph edge may join
            u, v = np.nonzero(hops.hop_table(state, r, G) & (edge | edge.T))
            d = state.positions[v] - state.positions[u]
            hits = entry_fan.grasp_hits(state, r, v, np.arctan2(d[:, 0], d[:, 1]), G)  # present objects only
            expected = np.zeros((n, n), dtype=bool)
            expected[u, v] = ~hits.any(axis=1)
            assert np.array_equal(hops.hop_grasp_clear(state, r, G), expected)
            blocked += int((~expected[u, v]).sum())
    assert blocked  # some hop's grasp is blocked


def test_accessible_matches_the_robot_view():
    for state in STATES:
        for r in range(state.num_robots):
            assert access.accessible(state, r) == reference_tgraph.accessible(state, r)


def test_blocker_search_matches_networkx():
    for state in STATES:
        if not state.target_present:
            continue
        present = sorted(state.present)
        for r in range(state.num_robots):
            for goal in [None, *present[::4]]:
                for gone in (frozenset(), frozenset(present[1:2])):
                    if goal in gone:
                        continue
                    args = (state, r, G, goal, gone)
                    assert blockers.blocker_order(*args) == reference_tgraph.blocker_order(*args)


def test_access_path_matches_networkx():
    for state in STATES:
        for r in range(state.num_robots):
            for obj in range(state.n_objects):
                path, ref = access.access_path(state, r, obj), reference_tgraph.access_path(state, r, obj)
                assert (path is None and ref is None) or np.array_equal(path, ref)


def test_random_states_match_the_reference():
    made, queries, judged, diffs = tgraph_equivalence.run(240, draws=12, seed=1)
    assert made == 240 and judged >= 12 and queries > 10_000
    assert diffs == []


def test_sets_of_more_than_one_word_match_the_reference():
    # 70 objects: two words per set in every kernel.
    scene = Scene.sample(70, np.random.default_rng(0), shelf=Shelf(width=3.3), max_attempts=400)
    assert sets.words(scene.n_objects) == 2
    rng = np.random.default_rng(0)
    for state in [scene, *(tgraph_equivalence.random_state(scene, rng) for _ in range(2))]:
        _, diffs = tgraph_equivalence.compare_state("N=70", state, rng)
        assert diffs == []


def test_sets_round_trip():
    rng = np.random.default_rng(0)
    for n in (1, 8, 63, 64, 65, 130):
        flags = rng.random((3, n)) < 0.5
        packed = sets.pack(flags)
        assert packed.shape == (3, sets.words(n)) and packed.dtype == np.uint64
        for row, words in zip(flags, packed):
            mask = sets.from_bools(row)
            assert mask == sets.from_words(words) == sets.from_indices(np.flatnonzero(row).tolist())
            assert np.array_equal(sets.to_words(mask, sets.words(n)), words)
            assert np.array_equal(sets.to_bools(mask, n), row)
            assert sets.members(mask) == np.flatnonzero(row).tolist() and sets.count(mask) == row.sum()


def test_compiled_dijkstra_breaks_ties_as_networkx():
    # Small integer weights make many equal-length paths; absent edges are inf.
    rng = np.random.default_rng(0)
    for _ in range(300):
        v = int(rng.integers(2, 12))
        costs = np.where(rng.random((v, v)) < 0.5, rng.integers(1, 4, (v, v)).astype(float), np.inf)
        np.fill_diagonal(costs, np.inf)
        net = nx.DiGraph()
        net.add_nodes_from(range(v))
        for a in range(v):
            for b in range(v):
                if costs[a, b] < np.inf:
                    net.add_edge(a, b, weight=costs[a, b])
        src, goal = (int(x) for x in rng.choice(v, 2, replace=False))
        try:
            want = nx.dijkstra_path(net, src, goal)
        except nx.NetworkXNoPath:
            want = []
        assert tables.state_kernels().shortest(costs, src, goal).tolist() == want


def test_capability_lookup_matches_the_four_corner_vote():
    from dual_retrieval_env.arm import capability

    cmap = capability.for_robot(STATES[0], 0)
    rng = np.random.default_rng(0)
    dx, y = rng.uniform(-1.1, 1.1, 4000), rng.uniform(-0.15, 0.6, 4000)
    dx[:500], y[:500] = np.round(dx[:500], 2), np.round(y[:500], 2)  # on grid lines too
    z, yaw = rng.uniform(0.1, 0.3, 4000), rng.uniform(-100, 100, 4000)
    t, in_t = reference_geometry._yaw_index(cmap, yaw)
    k, in_z = reference_geometry._z_cell(cmap, z)
    fx = np.round((dx - cmap.dx[0]) / (cmap.dx[1] - cmap.dx[0]), 6)
    fy = np.round((y - cmap.y[0]) / (cmap.y[1] - cmap.y[0]), 6)
    votes = 0
    for ix in (np.floor(fx), np.ceil(fx)):
        for iy in (np.floor(fy), np.ceil(fy)):
            ok = (ix >= 0) & (ix < len(cmap.dx)) & (iy >= 0) & (iy < len(cmap.y))
            i, j = np.clip(ix, 0, len(cmap.dx) - 1).astype(int), np.clip(iy, 0, len(cmap.y) - 1).astype(int)
            votes = votes + (ok & cmap.approach[i, j, k, t])
    expected = in_t & in_z & (votes >= capability.MAJORITY)
    assert np.array_equal(cmap.can_approach(dx, y, z, yaw), expected)


def test_compiled_lookups_match_numpy():
    from dual_retrieval_env.arm import capability

    rng = np.random.default_rng(1)
    n = 20_000
    dx, y = rng.uniform(-1.1, 1.1, n), rng.uniform(-0.15, 0.6, n)
    dx[:5000], y[:5000] = np.round(dx[:5000], 2), np.round(y[:5000], 2)  # on grid lines and nodes
    z, yaw = rng.uniform(0.09, 0.3, n), rng.uniform(-200, 200, n)
    yaw[:3000] = np.round(yaw[:3000] / 5) * 5  # half-way between yaw cells
    for r in range(2):
        cmap = capability.for_robot(STATES[0], r)
        for name in ("pose", "approach"):
            assert np.array_equal(
                cmap._lookup(name, dx, y, z, yaw), reference_geometry.lookup(cmap, name, dx, y, z, yaw)
            )
            grid = (dx[:60, None], y[:60, None], z[:60, None], yaw[None, :17])  # broadcast shapes
            assert np.array_equal(cmap._lookup(name, *grid), reference_geometry.lookup(cmap, name, *grid))
        for fast, ref in zip(cmap.cells(dx, y, z, yaw), reference_geometry.cells(cmap, dx, y, z, yaw)):
            assert np.array_equal(fast, ref)
        every_yaw = reference_geometry.lookup(cmap, "approach", dx[:, None], y[:, None], z[:, None], cmap.yaw)
        assert np.array_equal(cmap.reachable(dx, y, z), every_yaw.any(axis=-1))
        assert cmap.can_pose(0.0, 0.3, 0.19, 0.0) == reference_geometry.lookup(cmap, "pose", 0.0, 0.3, 0.19, 0.0)


def test_compiled_sweeps_and_grasps_match_numpy():
    rng = np.random.default_rng(5)
    for state in STATES[::3]:
        n = state.n_objects
        i, j = np.triu_indices(n, 1)
        pos, r, gz = state.positions, state.radii, G.grasp_height(state.heights)
        reach = np.full(len(i), G.finger_reach)
        pairs = (state, G, pos[i], pos[j], (i, j), np.maximum(r[i], r[j]), np.minimum(gz[i], gz[j]), reach, reach)
        m = 200  # segments anywhere, in and out of the shelf, trimmed at either end or not, some of length 0
        p, q = (np.stack([rng.uniform(-0.7, 0.7, m), rng.uniform(-0.3, 0.6, m)], 1) for _ in range(2))
        q[:10] = p[:10]
        trims = (np.where(rng.random(m) < 0.5, 0.0, rng.uniform(0, 0.3, m)) for _ in range(2))
        anywhere = (
            state,
            G,
            p,
            q,
            (rng.integers(0, n, m),),
            rng.uniform(0.02, 0.05, m),
            rng.uniform(0.1, 0.25, m),
            *trims,
        )
        for args in (pairs, anywhere):
            for fast, ref in zip(corridor.arm_hits(*args), reference_geometry.arm_hits(*args)):
                assert np.array_equal(fast, ref)
        for robot in range(state.num_robots):
            objs, angles = rng.integers(0, n, 150), rng.uniform(-1.6, 1.6, 150)
            angles[:40] = np.deg2rad(np.round(np.rad2deg(angles[:40]) / 10) * 10)  # on the yaw grid
            fast = entry_fan.grasp_hits(state, robot, objs, angles, G)
            assert np.array_equal(fast, reference_geometry.grasp_hits(state, robot, objs, angles, G))


def test_compiled_fan_and_hop_tables_match_numpy():
    # The default fan, and the radial one with a wrist limit (hand-derived tests use it).
    radial = dataclasses.replace(G, max_yaw=0.6, fan_step=1.0)
    for k, state in enumerate(STATES[::2]):
        for geometry in (G, radial) if k % 3 == 0 else (G,):
            objs = np.arange(state.n_objects)
            for chosen in (objs, objs[state.target : state.target + 1]):
                fast, ref = entry_fan.fan(state, geometry, chosen), reference_geometry.fan(state, geometry, chosen)
                for name in ("angles", "entries", "back", "by_robot", "walls", "hits", "grasp_hits"):
                    assert np.array_equal(getattr(fast, name), getattr(ref, name)), name
            for r in range(state.num_robots):
                assert np.array_equal(
                    hops.hop_table(state, r, geometry), reference_geometry.hop_table(state, r, geometry)
                )


@pytest.mark.slow
def test_compiled_core_matches_the_reference_on_5000_states():
    # The full equivalence run (python benchmarks/tgraph_equivalence.py --states 5000 --draws 300).
    made, queries, judged, diffs = tgraph_equivalence.run(5000, draws=300)
    assert made >= 5000 and queries > 0 and judged > 0
    assert diffs == []

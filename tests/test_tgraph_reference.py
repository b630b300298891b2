"""The T-graph's fast paths agree with the reference computations they replace.

Every fast path is checked against the code it replaced, kept as a reference
(``reference_tgraph``: the sweep of each state, access and the blocker search with
networkx; and the networkx access path), on the states of sampled episodes; and
``Scene.sample`` still draws the same scenes as with the reference access (and as
pinned digests record).
"""

from __future__ import annotations

import hashlib
import json

import networkx as nx
import numpy as np
import pytest
import reference_tgraph

import dual_retrieval_env  # noqa: F401  (wires Scene.sample)
from dual_retrieval_env import sampling, tgraph
from dual_retrieval_env.tgraph import access, blockers, entry_fan, graph, hops
from dual_retrieval_env.tgraph.corridor import DEFAULT_GEOMETRY as G
from dual_retrieval_env.world.scene import Scene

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


def test_a_fan_posing_only_clear_corridors_clears_the_same_entries():
    posed_fewer = False
    for state in STATES:
        objs = np.array(sorted(state.present))
        full = entry_fan.fan(state, G, objs)
        lean = entry_fan.fan(state, G, objs, clear_only=True)
        for r in range(state.num_robots):
            assert np.array_equal(lean.clear(r), full.clear(r))
        assert not (lean.grasp_hits & ~full.grasp_hits).any()
        posed_fewer |= bool((full.grasp_hits & ~lean.grasp_hits).any())
    assert posed_fewer  # blocked corridors were skipped somewhere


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
            acc = reference_tgraph.accessible(state, r)
            view, reached = access._vacated_component(state, r, G)
            for obj in range(state.n_objects):
                path = access.access_path(state, r, obj)
                if obj not in acc:
                    assert path is None
                    continue
                hops = nx.dijkstra_path(
                    view.subgraph(reached | {obj}), graph.robot_node(state, r), obj, weight="length"
                )
                assert np.array_equal(path, access._path_through(view, state, hops))


def test_search_adjacency_is_the_blocked_graphs():
    for state in STATES[::3]:
        base = graph.geometry_of(state)
        net = reference_tgraph.blocked_graph(state, G)
        succ, *_ = blockers._adjacency(base, G)
        assert [[u for u, _ in nbrs] for nbrs in succ] == [list(net._adj[v]) for v in range(len(net))]


def test_capability_lookup_matches_the_four_corner_vote():
    from dual_retrieval_env.arm import capability

    cmap = capability.for_robot(STATES[0], 0)
    rng = np.random.default_rng(0)
    dx, y = rng.uniform(-1.1, 1.1, 4000), rng.uniform(-0.15, 0.6, 4000)
    dx[:500], y[:500] = np.round(dx[:500], 2), np.round(y[:500], 2)  # on grid lines too
    z, yaw = rng.uniform(0.1, 0.3, 4000), rng.uniform(-100, 100, 4000)
    t, in_t = cmap._yaw_index(yaw)
    k, in_z = cmap._z_cell(z)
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

"""Scale and throughput benches: N = 40 and 60 in the wider shelf, the lockstep ceiling."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import dual_retrieval_env  # noqa: F401  (registers the id)
from baselines import make_policy
from benchmarks import planning, throughput
from benchmarks.common import SCALE_SHELF_WIDTH, scale_shelf
from dual_retrieval_env import Scene, Shelf


def _search_episode(n: int, motion: str, seed: int = 0) -> dict:
    """One Search episode in the scale shelf, passed through the env's own ``shelf`` argument."""
    env = gym.make("DualRetrieval-v0", n_objects=n, motion=motion, shelf={"width": SCALE_SHELF_WIDTH})
    try:
        obs, info = env.reset(seed=seed)
        assert info["scene"].shelf == scale_shelf() and info["scene"].n_objects == n
        policy = make_policy("search")
        policy.reset(seed=seed)
        while True:
            obs, _, term, trunc, info = env.step(policy(obs, info))
            if term or trunc:
                return info["metrics"] if term else {}
    finally:
        env.close()


def test_scale_shelf_is_the_default_shelf_twice_as_wide():
    assert scale_shelf() == Shelf(width=2.20, depth=Shelf().depth, height=Shelf().height)
    assert Shelf() == Shelf(1.10, 0.50, 0.85)  # the default every published figure uses


@pytest.mark.parametrize(("n", "seed"), [(40, 0), (40, 1), (60, 0), (60, 1)])
def test_scale_shelf_samples_large_n(n, seed):
    scene = Scene.sample(n, np.random.default_rng(seed), shelf=scale_shelf())
    assert scene.n_objects == n and scene.shelf == scale_shelf()
    assert scene == Scene.sample(n, np.random.default_rng(seed), shelf=scale_shelf())  # the seed decides


def test_default_shelf_cannot_hold_60():
    with pytest.raises(ValueError, match="n_objects=60"):
        Scene.sample(60, np.random.default_rng(0), max_attempts=3)


@pytest.mark.parametrize("n", [40, 60])
def test_scale_shelf_runs_in_tgraph_mode(n):
    metrics = _search_episode(n, "geometric")
    assert metrics["success"] and metrics["relocated"] >= 2
    assert _search_episode(n, "geometric")["allocation"] == metrics["allocation"]


def test_scale_shelf_runs_in_planned_mode_at_60():
    metrics = _search_episode(60, "planned")
    assert metrics["success"] and metrics["relocated"] >= 2


def test_scale_rows_are_labelled_with_their_shelf():
    rows = [planning.NResult(40, na="x"), planning.NResult(60, scale_shelf(), na="y")]
    assert [r.label for r in rows] == ["40", "60 (2.20 m shelf)"]
    _, body = planning.speed_table(rows)
    assert [row[0] for row in body] == ["40", "60 (2.20 m shelf)"]
    assert planning.notes(rows) == ["- N = 40: n/a -- x", "- N = 60 (2.20 m shelf): n/a -- y"]


def test_lockstep_ceiling_prices_the_imbalance():
    assert throughput.lockstep_ceiling([0.002] * 10) == pytest.approx(2.0)  # equal steps: two cores' worth
    # Worker A resets (12 ms) while B steps (2 ms), then the other way round: the
    # vector step lasts 12 ms both times, 14 ms of work per 12 ms of wall.
    assert throughput.lockstep_ceiling([0.012, 0.002, 0.002, 0.012]) == pytest.approx(2 * 0.007 / 0.012)
    assert throughput.lockstep_ceiling([0.01]) is None
    # Two envs per worker: A holds the streams [12, 2] and [2, 2], B [2, 12] and [2, 2];
    # the shares are A (14, 4), B (4, 14): 36 ms of work in 28 ms.
    costs = [0.012, 0.002, 0.002, 0.002, 0.002, 0.012, 0.002, 0.002]
    assert throughput.lockstep_ceiling(costs, per_worker=2) == pytest.approx(0.036 / 0.028)
    assert throughput.lockstep_ceiling([0.01] * 3, per_worker=2) is None


def test_vector_bench_refuses_unknown_mask_source():
    with pytest.raises(ValueError, match="masks"):
        throughput.vector("geometric", 8, 1, 0.0, 1.0, masks="obs")


def test_vector_bench_rows_run_the_batched_env():
    from benchmarks import vector_bench

    labels = [label for label, _ in vector_bench.kinds((2,))]
    assert labels[2:] == [
        "2-worker batched, 2 per worker, infos masks",
        "2-worker batched, 2 per worker, action_masks()",
    ]
    r = vector_bench.vector("geometric", 6, 2, 0.0, 20.0, masks="call", per_worker=2)
    assert r["episodes"] >= 2 and r["steps"] >= r["episodes"]


def test_ceiling_note_names_the_figures():
    row = {"motion": "geometric", "kind": "1 env", "ceiling": 1.31, "ceiling_quarter_resets": 1.55}
    row.update(ceiling_free_resets=1.71, reset_share=0.47, step_cpu_ms=2.27, reset_cpu_ms=15.3)
    note = throughput.ceiling_note([row])
    assert "1.31x one env" in note and "2.27 ms" in note and "15.3 ms" in note and "47 %" in note
    assert "1.55x" in note and "1.71x" in note and "K envs per worker" not in note
    row["ceiling_per_worker"] = {2: 1.4, 4: 1.52}
    assert "K = 2 1.40x, K = 4 1.52x." in throughput.ceiling_note([row])
    assert throughput.ceiling_note([{"motion": "planned", "kind": "1 env"}]) == ""


def test_vector_diag_reports_busy_workers_and_their_threads():
    from benchmarks import vector_diag

    for per_worker in (None, 2):  # Gymnasium's async env, the batched one
        b = vector_diag.busy(8, 0.5, per_worker=per_worker)
        assert b["steps"] > 0 and len(b["busy"]) == len(b["threads"]) == 3  # two workers and the main process
        assert all(0.0 <= f <= 1.5 for f in b["busy"]) and all(len(t) >= 1 for t in b["threads"])
    costs = vector_diag.per_step_costs(8, number=20)
    assert costs["reply bytes"] > costs["scene bytes"] > 0 and all(v > 0 for v in costs.values())
    with pytest.raises(ValueError, match="seconds"):
        vector_diag.main(["--seconds", "0"])


def test_memory_child_reports_cache_fill_and_rss_after_clearing():
    out = throughput._memory_child("geometric", [1, 2], n=8)
    assert set(out["after"]) == set(out["gc_objects"]) == set(out["caches"]) == {"1", "2"}
    fill = out["caches"]["2"]["dual_retrieval_env.tgraph.tables._tables"]
    used, size = map(int, fill.split("/"))
    assert 0 < used <= size == 256
    assert out["after_clear"]["rss"] > 0 and out["after_clear"]["gc_objects"] < out["gc_objects"]["2"]


def test_pool_reset_walks_its_scenes_and_yields_to_an_explicit_scene():
    from benchmarks.vector_diag import PoolReset

    scenes = [Scene.sample(6, np.random.default_rng(k)) for k in range(2)]
    env = PoolReset(gym.make("DualRetrieval-v0", n_objects=6, motion="geometric"), scenes)
    try:
        got = [env.reset(seed=k)[1]["scene"] for k in range(3)]
        assert got == [scenes[0], scenes[1], scenes[0]]
        assert env.reset(options={"scene": scenes[1]})[1]["scene"] == scenes[1]
    finally:
        env.close()
    with pytest.raises(ValueError, match="at least one scene"):
        PoolReset(gym.make("DualRetrieval-v0", n_objects=6, motion="geometric"), [])


def test_independent_runs_two_children_and_sums_them():
    r = throughput.independent("geometric", 6, 1, 0.0, 2.0)
    assert r["episodes"] >= 2 and r["steps"] >= r["episodes"] and r["seconds"] > 0

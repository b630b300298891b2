"""Tests of the makespan-minimising search policy (``make_policy("makespan")``)."""

from __future__ import annotations

import csv
import itertools

import gymnasium as gym
import numpy as np
import pytest
from hand_scenes import brute_force_scenes, chain, contract, fig3a, fig3b, play  # noqa: F401

import baselines
import dual_retrieval_env  # noqa: F401 - registers DualRetrieval-v0
from baselines import make_policy, makespan_allocation, search_allocation
from baselines.cli import DEFAULT_POLICIES, main
from baselines.policies.makespan import MakespanSearchPolicy, geometric_conflict, replay
from dual_retrieval_env import tgraph
from dual_retrieval_env.mmas.schedule import Schedule, bound_gap
from dual_retrieval_env.mmas.time_model import TimeModel, actions_conflict, task_motions
from dual_retrieval_env.mmas.timeline import Timeline
from dual_retrieval_env.world.scene import Scene

MODEL = TimeModel()


def model_makespan(scene: Scene, tasks, prefix=(), schedule: str = "sync") -> float | None:
    """Time-model MMAS makespan of ``tasks`` (after ``prefix``), with geometric mode's
    conflict rule in ``schedule``'s form; None if infeasible."""
    slots = [sum(1 for t in prefix if t[0] == k) for k in range(scene.num_robots)]
    timed, first = list(prefix), scene
    for obj, r in tasks:
        if obj not in tgraph.accessible(scene, r):
            return None
        durations, out = MODEL.task_timing(scene, r, obj, slots[r], 1.0)
        timed.append((r, obj, durations, task_motions(scene, r, obj, slots[r]), out))
        slots[r] += 1
        scene = scene.after_relocation(obj)
    if schedule == "async":
        return replay(scene.num_robots, timed, geometric_conflict(first, "async"), "async").makespan
    return replay(scene.num_robots, timed, lambda a, b: actions_conflict(first, a, b)).makespan


def brute_force(scene: Scene, prefix=(), schedule: str = "sync") -> float:
    """Minimal makespan over both subtrees' sequences and every robot assignment."""
    best = np.inf
    for root in range(scene.num_robots):
        seq = chain(scene, root)
        if not seq:  # no plan from this robot: an empty subtree
            continue
        for robots in itertools.product(range(scene.num_robots), repeat=len(seq)):
            m = model_makespan(scene, list(zip(seq, robots)), prefix, schedule)
            best = min(best, np.inf if m is None else m)
    return best


# -- optimality by brute force -----------------------------------------------------------
@pytest.mark.parametrize("k", range(14))
def test_makespan_allocation_is_minimal(k):
    scene = brute_force_scenes()[k]
    alloc, generated, expanded = makespan_allocation(scene)
    assert alloc is not None and alloc.objects[-1] == scene.target
    assert list(alloc.objects) == chain(scene, alloc.plan_robot)
    assert alloc.cost == pytest.approx(model_makespan(scene, alloc.tasks), abs=1e-9)
    assert alloc.cost == pytest.approx(brute_force(scene), abs=1e-9)
    # never worse than the paper's Search, whose allocation is in the same tree
    turn_alloc, _, _ = search_allocation(scene)
    assert alloc.cost <= model_makespan(scene, turn_alloc.tasks) + 1e-9
    assert generated >= expanded >= len(alloc.objects) + 1


@pytest.mark.parametrize("k", range(14))
def test_async_makespan_allocation_is_minimal(k):
    """Under async the nodes' schedules are timelines; the first goal expanded is still the best."""
    scene = brute_force_scenes()[k]
    alloc, _, _ = makespan_allocation(scene, schedule="async")
    assert isinstance(alloc.state[0], Timeline)
    assert alloc.cost == pytest.approx(model_makespan(scene, alloc.tasks, schedule="async"), abs=1e-9)
    assert alloc.cost == pytest.approx(brute_force(scene, schedule="async"), abs=1e-9)
    assert alloc.state[0].lower_bound() <= alloc.cost + 1e-9


def test_fig3a_alternates():
    alloc, _, _ = makespan_allocation(fig3a())
    assert alloc.objects == (1, 2, 0) and alloc.turn_takings == 2


def test_prefix_continues_the_schedule():
    scene = fig3a()
    first = (0, 1, MODEL.task_durations(scene, 0, 1, 0, 1.0))
    rest = scene.without(1)
    alloc, _, _ = makespan_allocation(rest, prefix=[first])
    assert alloc.cost == pytest.approx(brute_force(rest, prefix=[first]), abs=1e-9)
    assert alloc.cost >= replay(2, [first]).makespan
    assert alloc.robots[0] == 1  # continuing with the other arm overlaps pick and place


def test_copy_leaves_the_parent_alone():
    parent = replay(2, [(0, 1, (1.0, 1.0, 1.0, 1.0))])
    child = parent.copy()
    child.add_task(1, 2, (2.0, 2.0, 2.0, 2.0))
    assert len(parent.tasks) == 1 and parent.makespan == 4.0
    assert child.makespan == replay(2, [(0, 1, (1.0,) * 4), (1, 2, (2.0,) * 4)]).makespan


# -- the policy ------------------------------------------------------------------------------
def test_registry():
    assert "makespan" in baselines.POLICY_NAMES and baselines.POLICY_NAMES[:4] == (
        "search",
        "greedy",
        "distance",
        "random",
    )
    assert isinstance(make_policy("Makespan", max_nodes=5), MakespanSearchPolicy)
    assert "makespan" not in DEFAULT_POLICIES
    with pytest.raises(ValueError):
        make_policy("makespan", max_nodes=0)
    assert make_policy("makespan", schedule="async").schedule == "async"
    with pytest.raises(ValueError, match="schedule must be one of \\['sync', 'async'\\] or None, got 'steps'"):
        make_policy("makespan", schedule="steps")
    with pytest.raises(ValueError, match="got 'steps'"):
        makespan_allocation(fig3a(), schedule="steps")


def test_policy_follows_its_allocation():
    policy = make_policy("makespan")
    tasks = play(policy, fig3a())
    assert tasks == policy.allocation.tasks == [(1, 0), (2, 1), (0, 0)]
    assert policy.stats["searches"] == 1 and policy.stats["nodes_expanded"] >= 4
    assert [(t[1], t[0]) for t in policy.executed] == tasks[:-1]  # (object, robot); the last one is never seen done


def test_policy_replans_from_the_executed_prefix():
    policy = make_policy("makespan")
    tasks = play(policy, fig3a(), fail={(1, 2)})  # robot 1 fails on o3
    assert policy.stats["replans"] == 1 and policy.stats["searches"] == 2
    assert tasks[0] == (1, 0) and (2, 1) not in tasks
    prefix = policy.executed[:1]
    failed = fig3a().without(1).with_failed(1, 2)
    assert policy.allocation.cost == pytest.approx(brute_force(failed, prefix), abs=1e-9)


def test_policy_falls_back_to_greedy():
    policy = make_policy("makespan", max_nodes=1)
    assert play(policy, fig3a()) == play(make_policy("greedy"), fig3a())
    assert policy.stats["greedy_turns"] == 3


# -- the env ---------------------------------------------------------------------------------
def run(env, policy, scene: Scene) -> dict:
    obs, info = env.reset(seed=0, options={"scene": scene})
    policy.reset(seed=0)
    done = False
    while not done:
        a = policy(obs, info)
        assert info["action_mask"][a]
        obs, _, terminated, truncated, info = env.step(a)
        done = terminated or truncated
    return info["metrics"]


def test_tgraph_makespan_never_worse_than_search():
    env = gym.make("DualRetrieval-v0", n_objects=12, motion="geometric")
    ms, search = make_policy("makespan"), make_policy("search")
    compared = 0
    for seed in range(20):
        scene = Scene.sample(12, np.random.default_rng(500 + seed))
        a, b = run(env, ms, scene), run(env, search, scene)
        assert a["success"] and b["success"]
        if a["replans"] == 0 and b["replans"] == 0:
            assert a["makespan"] <= b["makespan"] + 1e-9, seed
            if ms.stats["searches"] == 1:  # executed exactly as planned
                assert a["makespan"] == pytest.approx(ms.allocation.cost, abs=1e-9)
            compared += 1
    assert compared >= 15
    env.close()


@pytest.mark.parametrize("env_id", ["DualRetrieval-v0", "DualRetrieval-v1"])
def test_policy_predicts_with_the_env_schedule(env_id):
    """The policy reads ``info["schedule_mode"]``: a timeline under async, steps under sync."""
    env = gym.make(env_id, n_objects=12, motion="geometric")
    mode = dual_retrieval_env.ENV_IDS[env_id]
    kind = Timeline if mode == "async" else Schedule
    ms, search, pinned = make_policy("makespan"), make_policy("search"), make_policy("makespan", schedule="sync")
    compared = 0
    for seed in range(12):
        scene = Scene.sample(12, np.random.default_rng(500 + seed))
        _, info = env.reset(seed=0, options={"scene": scene})
        assert info["schedule_mode"] == mode
        a, b = run(env, ms, scene), run(env, search, scene)
        assert isinstance(ms.allocation.state[0], kind) and a["success"]
        if a["replans"] == 0 and b["replans"] == 0 and ms.stats["searches"] == 1:  # executed as planned
            assert a["makespan"] == pytest.approx(ms.allocation.cost, abs=1e-9)
            assert a["makespan"] <= b["makespan"] + 1e-9
            assert ms.stats["predicted_makespan"] == ms.allocation.cost
            assert ms.stats["lower_bound"] == pytest.approx(a["makespan_lower_bound"], abs=1e-9)
            assert ms.stats["bound_gap"] == pytest.approx(bound_gap(a["makespan"], a["makespan_lower_bound"]))
            compared += 1
        run(env, pinned, scene)
        assert isinstance(pinned.allocation.state[0], Schedule)  # the override wins over the info
    assert compared >= 9
    env.close()


def test_planned_episode():
    env = gym.make("DualRetrieval-v0", n_objects=5, motion="planned")
    metrics = run(env, make_policy("makespan"), Scene.sample(5, np.random.default_rng(2)))
    assert metrics["success"] and metrics["relocated"] == len(metrics["allocation"])
    # The reported makespan is the executed schedule's, planned trajectories included.
    schedule = env.unwrapped.schedule
    assert (
        metrics["makespan"] == pytest.approx(schedule.makespan)
        and [(t.obj, t.robot) for t in schedule.tasks] == metrics["allocation"]
    )
    assert all(a.motion is not None for step in schedule.steps for a in step.actions.values())
    env.close()


def test_cli_bench(tmp_path):
    out = tmp_path / "bench"
    args = [
        "bench",
        "--policies",
        "makespan",
        "search",
        "--n-objects",
        "6",
        "--episodes",
        "2",
        "--motion",
        "geometric",
        "--no-progress",
        "--out",
        str(out),
    ]
    assert main(args) == 0
    with open(out / "episodes.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["policy"] for r in rows] == ["makespan"] * 2 + ["search"] * 2
    assert all(r["success"] == "1" for r in rows)
    by = {(r["policy"], r["scene"]): float(r["makespan"]) for r in rows}
    for scene in {r["scene"] for r in rows}:
        assert by["makespan", scene] <= by["search", scene] + 1e-9
    assert all(int(r["nodes_generated"]) > 0 for r in rows)

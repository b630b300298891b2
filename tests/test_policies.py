"""Tests of the built-in allocation policies (Search, Greedy, Distance, Random)."""

from __future__ import annotations

import itertools

import gymnasium as gym
import numpy as np
import pytest
from hand_scenes import TALL, R, brute_force_scenes, chain, contract, fig3a, fig3b, hand_scene, play  # noqa: F401

import baselines
import dual_retrieval_env  # noqa: F401 - registers DualRetrieval-v0
from baselines import make_policy, search_allocation
from dual_retrieval_env import tgraph
from dual_retrieval_env.world.scene import Scene


def turn_takings(robots) -> int:
    return sum(a != b for a, b in zip(robots, robots[1:]))


# -- registry ---------------------------------------------------------------------------
def test_make_policy_names():
    for name in baselines.POLICY_NAMES:
        p = make_policy(name)
        assert callable(p) and hasattr(p, "reset")
    assert isinstance(make_policy("SEARCH", max_nodes=10), baselines.SearchPolicy)
    with pytest.raises(ValueError, match="search, greedy, distance, random"):
        make_policy("nope")
    with pytest.raises(ValueError, match="no keyword arguments"):
        make_policy("ppo", max_nodes=10)  # a plug-in (the shipped model): built-ins' arguments do not apply


# -- the paper's Fig. 3 -------------------------------------------------------------------
def test_fig3a_scene_is_a_column():
    s = fig3a()
    assert tgraph.plans(s) == [[1, 2, 0], [1, 2, 0]]
    # The front object o1 is accessible to both, and so are both front flankers: the
    # capability map lets each arm come in well off its bearing (the old fixed 30 deg
    # wrist limit kept each robot to the flanker on its own side).
    assert tgraph.accessible(s, 0) == {1, 3, 4} and tgraph.accessible(s, 1) == {1, 3, 4}


def test_fig3a_search_and_greedy_alternate():
    for name in ("search", "greedy"):
        assert play(make_policy(name), fig3a()) == [(1, 0), (2, 1), (0, 0)], name


def test_fig3a_distance_keeps_the_closer_robot():
    ee = np.array([[-0.05, 0.0, 0.2], [0.3, -0.15, 0.3]])  # robot 0 hovers at the opening
    policy = make_policy("distance")
    obs, info = contract(fig3a(), ee=ee)
    assert policy(obs, info) == 0 * 7 + 1
    assert play(make_policy("distance"), fig3a()) == [(1, 0), (2, 0), (0, 0)]  # ties -> robot 0


def test_fig3b_final_task_by_r2():
    s = fig3b()
    assert tgraph.plans(s)[1] == [1, 2, 0]
    assert tgraph.plans(s)[0] == []  # the target is out of robot 0's reach
    tasks = play(make_policy("search"), s)
    # The paper's X_R = (r1, r2, r2) assumes r1 cannot reach o3 (index 2) either; the
    # capability map lets it once o1 is gone (the motion layer agrees, see
    # tests/test_validation.py), so Search alternates fully: (r2, r1, r2).
    assert tasks == [(1, 1), (2, 0), (0, 1)]
    greedy = play(make_policy("greedy"), s)
    assert greedy[-1] == (0, 1)
    assert turn_takings([r for _, r in greedy]) <= turn_takings([r for _, r in tasks])


# -- Search optimality by brute force ------------------------------------------------------
def best_assignment(scene: Scene, seq: list[int]) -> int | None:
    """Max turn-takings over every feasible robot assignment of ``seq``."""
    best = None
    for robots in itertools.product(range(scene.num_robots), repeat=len(seq)):
        state, ok = scene, True
        for obj, r in zip(seq, robots):
            if obj not in tgraph.accessible(state, r):
                ok = False
                break
            state = state.after_relocation(obj)
        if ok:
            best = max(best or 0, turn_takings(robots))
    return best


@pytest.mark.parametrize("k", range(14))
def test_search_maximises_turn_taking(k):
    scene = brute_force_scenes()[k]
    alloc, generated, expanded = search_allocation(scene)
    assert alloc is not None and alloc.objects[-1] == scene.target
    seq = list(alloc.objects)
    assert seq == chain(scene, alloc.plan_robot)
    assert alloc.turn_takings == best_assignment(scene, seq)
    # fewest objects first, then the fewest tasks that did not take turns, over both
    # subtrees; the paper-literal variant minimises the missed turn-takings alone
    costs = []
    for root in range(scene.num_robots):
        s = chain(scene, root)
        tt = best_assignment(scene, s) if s else None
        if tt is not None:
            costs.append((len(s), len(s) - 1 - tt))
    assert (len(seq), alloc.cost) == min(costs)
    assert generated >= expanded >= len(seq) + 1
    literal, _, _ = search_allocation(scene, fewest_objects=False)
    assert literal.cost == min(c for _, c in costs)
    assert literal.turn_takings == best_assignment(scene, list(literal.objects))


def test_search_prefers_the_shorter_plan_over_more_turn_taking():
    # In this sampled scene the shorter plan relocates 2 objects with one missed
    # turn-taking (one robot must take both); the other robot's relocates 3 and
    # alternates fully. Fewest objects wins by default; the paper-literal cost takes
    # the longer plan.
    scene = Scene.sample(8, np.random.default_rng(19))
    alloc, _, _ = search_allocation(scene)
    literal, _, _ = search_allocation(scene, fewest_objects=False)
    assert (len(alloc.objects), alloc.cost, alloc.turn_takings) == (2, 1, 0)
    assert (len(literal.objects), literal.cost, literal.turn_takings) == (3, 0, 2)
    assert make_policy("search-tt").fewest_objects is False


def test_search_chain_keeps_the_previous_plan_when_replanning_comes_up_empty(monkeypatch):
    # Replanning can come up empty (the minimum-blocker replay is a heuristic): here
    # every recomputed plan is empty, as if the replay got stuck after the first
    # relocation. The chain continues with the rest of the previous plan.
    import baselines.policies.search as search_module

    scene = fig3a()
    plans = tgraph.plans(scene)
    real = tgraph.relocation_plan
    monkeypatch.setattr(
        search_module.tgraph, "relocation_plan", lambda s, r, *a: real(s, r, *a) if not s.removed else []
    )
    alloc, _, _ = search_allocation(scene, plans=plans)
    assert alloc is not None and alloc.objects == tuple(plans[0]) and alloc.objects[-1] == scene.target
    monkeypatch.undo()


def test_search_ties_go_to_the_older_node():
    # Fig. 3a: both subtrees are identical; the goal comes from robot 0's (generated first)
    alloc, _, _ = search_allocation(fig3a())
    assert alloc.plan_robot == 0 and alloc.robots == (0, 1, 0)


def test_search_replans_after_motion_failure():
    policy = make_policy("search")
    tasks = play(policy, fig3a(), fail={(1, 2)})  # r2 fails on o3
    assert policy.stats["replans"] == 1 and policy.stats["searches"] == 2
    assert tasks[0] == (1, 0) and (2, 1) not in tasks
    assert policy.stats["nodes_expanded"] > 0


def test_search_falls_back_to_greedy():
    policy = make_policy("search", max_nodes=1)
    tasks = play(policy, fig3a())
    assert tasks == play(make_policy("greedy"), fig3a())
    assert policy.stats["greedy_turns"] == 3


def test_search_continues_turn_taking_on_replan():
    s = fig3a().without(1)
    alloc, _, _ = search_allocation(s, last_robot=1)
    assert alloc.robots[0] == 0


# -- online rules -------------------------------------------------------------------------
def test_online_rules_fall_back_to_the_nearest_pair():
    s = fig3a()
    obs, info = contract(s)
    info["plans"] = [[], []]  # nobody has a plan: the nearest accessible pair
    for name in ("greedy", "distance", "random"):
        a = make_policy(name)(obs, info)
        assert info["action_mask"][a]
        assert a == baselines.Turn.read(obs, info).nearest_pair()


def test_random_repeats_under_the_same_seed():
    scenes = [Scene.sample(12, np.random.default_rng(s)) for s in range(6)] + [fig3a()]
    runs = [[play(make_policy("random"), s, seed=seed) for s in scenes] for seed in (3, 3, 4)]
    assert runs[0] == runs[1]
    many = {tuple(play(make_policy("random"), fig3a(), seed=k)) for k in range(12)}
    assert len(many) > 1


def test_policies_read_last_robot_from_obs_when_info_lacks_it():
    obs, info = contract(fig3a().without(1), last_robot=0)
    del info["last_robot"]
    assert make_policy("greedy")(obs, info) == 1 * 7 + 2


# -- the real env --------------------------------------------------------------------------
@pytest.mark.parametrize("name", baselines.POLICY_NAMES)
def test_policies_finish_tgraph_episodes(name):
    env = gym.make("DualRetrieval-v0", n_objects=12, motion="geometric")
    policy = make_policy(name)
    for seed in range(5):
        obs, info = env.reset(seed=seed)
        policy.reset(seed=seed)
        for _ in range(100):
            a = policy(obs, info)
            assert info["action_mask"][a]
            obs, _, terminated, truncated, info = env.step(a)
            assert not info["invalid_action"]
            if terminated or truncated:
                break
        assert info["metrics"]["success"]
    env.close()


def test_policies_finish_planned_episode():
    env = gym.make("DualRetrieval-v0", n_objects=6, motion="planned")
    scene = Scene.sample(6, np.random.default_rng(1))
    for name in baselines.POLICY_NAMES:
        policy = make_policy(name)
        obs, info = env.reset(seed=0, options={"scene": scene})
        policy.reset(seed=0)
        done, failures = False, 0
        while not done:
            a = policy(obs, info)
            assert info["action_mask"][a]
            obs, _, terminated, truncated, info = env.step(a)
            failures += info["motion_failed"]
            done = terminated or truncated
        assert not info["invalid_action"] and terminated, name
        m = info["metrics"]
        # Success means the target is out. (On this scene every policy ends with the
        # target masked after motion failures; the metrics must say so, not hide it.)
        assert m["success"] == (not info["scene"].target_present), name
        assert m["relocated"] == len(m["allocation"]) and m["replans"] == failures, name
    env.close()


def test_policies_in_a_sync_vector_env():
    n_envs = 3
    envs = gym.make_vec("DualRetrieval-v0", num_envs=n_envs, vectorization_mode="sync", n_objects=8, motion="geometric")
    policies = [make_policy(name) for name in ("search", "greedy", "random")]
    obs, info = envs.reset(seed=0)
    for k, p in enumerate(policies):
        p.reset(seed=k)
    finished, just_done = [0] * n_envs, [False] * n_envs
    for _ in range(200):
        actions = []
        for i, p in enumerate(policies):
            if just_done[i]:  # next-step autoreset: this step resets env i
                p.reset(seed=100 + finished[i])
            obs_i = {k: v[i] for k, v in obs.items()}
            info_i = {k: v[i] for k, v in info.items() if not k.startswith("_") and not isinstance(v, dict)}
            actions.append(p(obs_i, info_i))
        obs, _, terminated, truncated, info = envs.step(np.array(actions))
        just_done = list(terminated | truncated)
        for i, d in enumerate(just_done):
            if d:
                assert info["metrics"]["success"][i]
                finished[i] += 1
        if min(finished) >= 2:
            break
    assert min(finished) >= 2
    envs.close()

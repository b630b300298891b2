"""DualRetrieval-v0 and -v1: the contract of docs/design.md, in the geometric and planned modes and both schedules."""

from __future__ import annotations

import ast
import inspect
import json
import re

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import dual_retrieval_env  # noqa: F401  (registers the id)
from dual_retrieval_env import tgraph
from dual_retrieval_env.env import DualRetrievalEnv
from dual_retrieval_env.mmas.schedule import makespan_lower_bound
from dual_retrieval_env.world.scene import Scene

MODES = ["geometric", pytest.param("planned", marks=pytest.mark.planned)]


def random_episode(env, seed, rng_seed=0, max_steps=200):
    rng = np.random.default_rng(rng_seed)
    obs, info = env.reset(seed=seed)
    trace = [(obs, info)]
    for _ in range(max_steps):
        a = int(rng.choice(np.flatnonzero(info["action_mask"])))
        obs, r, term, trunc, info = env.step(a)
        trace.append((obs, r, term, trunc, info))
        if term or trunc:
            return trace
    raise AssertionError("episode did not end")


def same(a, b):
    return gym.utils.env_checker.data_equivalence(a, b)


def test_check_env_tgraph():
    check_env(gym.make("DualRetrieval-v0", n_objects=8, motion="geometric").unwrapped, skip_render_check=True)


@pytest.mark.parametrize("env_id", ["DualRetrieval-v0", "DualRetrieval-v1"])
@pytest.mark.parametrize("motion", MODES)
def test_same_seed_same_episode(motion, env_id):
    n = 12 if motion == "geometric" else 6
    e1 = gym.make(env_id, n_objects=n, motion=motion)
    e2 = gym.make(env_id, n_objects=n, motion=motion)
    try:
        t1, t2 = random_episode(e1, seed=3), random_episode(e2, seed=3)
        assert len(t1) == len(t2)
        for x, y in zip(t1, t2):
            assert same(x, y)
    finally:
        e1.close(), e2.close()


def test_encode_decode_and_mask_match_tgraph():
    env = gym.make("DualRetrieval-v0", n_objects=10, max_objects=14, motion="geometric").unwrapped
    obs, info = env.reset(seed=1)
    assert env.action_space.n == 28 and len(info["action_mask"]) == 28
    for a in range(env.action_space.n):
        o, r = env.decode(a)
        assert env.encode(o, r) == a == r * 14 + o
        expect = o < 10 and o in tgraph.accessible(info["scene"], r)
        assert bool(env.action_masks()[a]) == expect
    assert obs["valid"].sum() == 10 and obs["target"].sum() == 1
    assert env.observation_space.contains(obs)


def test_codec_mask_sets_each_robots_objects_and_rejects_outsiders():
    from dual_retrieval_env.world.pairs import ActionCodec

    codec = ActionCodec(4, 2)
    assert codec.mask([{0, 3}, {1}]).tolist() == [
        a in (codec.encode(0, 0), codec.encode(3, 0), codec.encode(1, 1)) for a in range(8)
    ]
    assert not codec.mask([set(), set()]).any()
    for bad, says in (([{4}, set()], "obj=4, robot=0"), ([{0}, {-1, 2}], "obj=-1, robot=1"), ([{0}], "1 sets")):
        with pytest.raises(ValueError, match=re.escape(says)):
            codec.mask(bad)


def test_every_unmasked_accepted_every_masked_noop():
    env = gym.make("DualRetrieval-v0", n_objects=12, motion="geometric").unwrapped
    obs, info = env.reset(seed=5)
    scene = info["scene"]
    for a in np.flatnonzero(~info["action_mask"]):
        obs2, r, term, trunc, info2 = env.step(int(a))
        assert info2["invalid_action"] and r == -env.invalid_penalty and not term
        assert info2["scene"] == scene and same(obs2, obs)
    for a in np.flatnonzero(info["action_mask"]):
        env.reset(seed=5)
        _, r, _, _, info3 = env.step(int(a))
        assert not info3["invalid_action"] and info3["scene"].removed == {env.decode(a)[0]}
        assert r < 0 and np.isclose(-r, info3["makespan"])


def test_invalid_action_raise_mode():
    env = gym.make("DualRetrieval-v0", n_objects=8, motion="geometric", invalid_action="raise").unwrapped
    _, info = env.reset(seed=0)
    bad = int(np.flatnonzero(~info["action_mask"])[0])
    with pytest.raises(ValueError, match="masked"):
        env.step(bad)
    with pytest.raises(ValueError, match="outside"):
        env.step(env.action_space.n)


@pytest.mark.parametrize("n", [2, 5, 12, 20])
def test_random_masked_episodes_end(n):
    env = gym.make("DualRetrieval-v0", n_objects=n, motion="geometric")
    for seed in range(3):
        trace = random_episode(env, seed=seed, rng_seed=seed)
        info = trace[-1][-1]
        m = info["metrics"]
        assert m["success"] and m["relocated"] == len(m["allocation"])
        assert m["turn_takings"] <= m["relocated"] - 1 and m["makespan"] > 0
        assert np.isclose(-sum(t[1] for t in trace[1:]), m["makespan"])  # return = -makespan


def test_turn_taking_reward():
    env = gym.make("DualRetrieval-v0", n_objects=12, motion="geometric", reward="turn_taking")
    trace = random_episode(env, seed=2)
    m = trace[-1][-1]["metrics"]
    assert sum(t[1] for t in trace[1:]) == m["turn_takings"]


def test_reset_with_scene_dict_scene_and_path(tmp_path):
    scene = Scene.sample(9, np.random.default_rng(4))
    path = tmp_path / "scene.json"
    scene.save(path)
    env = gym.make("DualRetrieval-v0", n_objects=9, motion="geometric").unwrapped
    for spec in (scene, scene.to_dict(), str(path), path):
        _, info = env.reset(options={"scene": spec})
        assert info["scene"] == scene
    bad = scene.to_dict()
    bad["objects"][0]["radius"] = -1
    with pytest.raises(ValueError, match="radius"):
        env.reset(options={"scene": bad})
    path.write_text(json.dumps({"objects": []}))
    with pytest.raises(ValueError, match="missing"):
        env.reset(options={"scene": path})
    with pytest.raises(ValueError, match="at most 5 objects"):
        gym.make("DualRetrieval-v0", n_objects=5, motion="geometric").unwrapped.reset(options={"scene": scene})


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"num_robots": 3}, "num_robots"),
        ({"motion": "fast"}, "motion"),
        ({"reward": "x"}, "reward"),
        ({"n_objects": 1}, "n_objects"),
        ({"n_objects": 12, "max_objects": 4}, "max_objects"),
        ({"speed": 0}, "speed"),
        ({"speed": 1.5}, "speed"),
        ({"accel_scaling": 0}, "accel_scaling"),
        ({"accel_scaling": "fast"}, "accel_scaling"),
        ({"invalid_action": "ignore"}, "invalid_action"),
        ({"render_mode": "ascii"}, "render_mode"),
        ({"schedule": "synchronized"}, "schedule"),
        ({"n_objects": 200}, "cannot place 200"),
    ],
)
def test_bad_arguments_name_the_argument(kwargs, name):
    with pytest.raises(ValueError, match=name):
        DualRetrievalEnv(**{"motion": "geometric", **kwargs})


def test_close_twice_is_fine():
    env = gym.make("DualRetrieval-v0", n_objects=6, motion="geometric")
    env.reset(seed=0)
    env.close()
    env.close()


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_vector_env_runs_whole_episodes(mode):
    envs = gym.make_vec("DualRetrieval-v0", num_envs=2, vectorization_mode=mode, n_objects=8, motion="geometric")
    try:
        obs, info = envs.reset(seed=0)
        finished, rng = 0, np.random.default_rng(0)
        for _ in range(200):
            masks = np.stack(envs.call("action_masks"))
            # After an episode ends the next step only resets (autoreset): any action.
            actions = np.array([rng.choice(np.flatnonzero(m)) if m.any() else 0 for m in masks])
            obs, r, term, trunc, info = envs.step(actions)
            finished += int(np.sum(term | trunc))
            if finished >= 4:
                break
        assert finished >= 4
    finally:
        envs.close()


def column_scene() -> Scene:
    from dual_retrieval_env.world.scene import DEFAULT_ROBOTS, SceneObject, Shelf

    ys = (0.10, 0.23, 0.36)
    return Scene(Shelf(), DEFAULT_ROBOTS, tuple(SceneObject(0.0, y, 0.03, 0.22) for y in ys), target=2)


def run_allocation(env, scene, robots):
    obs, info = env.reset(options={"scene": scene})
    for k, r in enumerate(robots):
        obs, _, term, _, info = env.step(env.unwrapped.encode(k, r))
        assert not info["motion_failed"] and not info["invalid_action"]
    assert term
    return info["metrics"]


@pytest.mark.parametrize("motion", MODES)
def test_alternating_beats_one_robot_on_a_column(motion):
    env = gym.make("DualRetrieval-v0", n_objects=4, motion=motion)
    try:
        alt = run_allocation(env, column_scene(), [0, 1, 0])
        one = run_allocation(env, column_scene(), [0, 0, 0])
    finally:
        env.close()
    assert alt["turn_takings"] == 2 and one["turn_takings"] == 0
    # Two of the three picks overlap a place: well over 15 % faster.
    assert alt["makespan"] < 0.85 * one["makespan"]


def test_motion_failure_masks_the_pair_until_the_next_relocation(monkeypatch):
    from dual_retrieval_env.mmas.executors import TaskOutcome

    env = gym.make("DualRetrieval-v0", n_objects=12, motion="geometric").unwrapped
    obs, info = env.reset(seed=4)
    valid = np.flatnonzero(info["action_mask"])
    assert len(valid) >= 2, "this seed offers two accessible pairs"
    bad, good = int(valid[0]), int(valid[-1])
    real_plan = env._executor.plan
    monkeypatch.setattr(
        env._executor,
        "plan",
        lambda s, r, o: TaskOutcome(False, "forced") if env.encode(o, r) == bad else real_plan(s, r, o),
    )
    _, reward, term, _, info = env.step(bad)
    assert info["motion_failed"] and reward == 0.0 and not term
    assert not info["action_mask"][bad] and info["scene"].failed == {env.decode(bad)[::-1]}
    assert info["scene"].removed == frozenset()  # nothing moved
    monkeypatch.setattr(env._executor, "plan", real_plan)
    _, _, _, _, info = env.step(good)
    assert info["scene"].failed == frozenset(), "a relocation clears earlier failures"
    obj_bad, robot_bad = env.decode(bad)
    assert info["action_mask"][bad] == (obj_bad in tgraph.accessible(info["scene"], robot_bad))


#: The sections of a Gymnasium env's documentation, in order.
SPEC_SECTIONS = [
    "Description",
    "Action Space",
    "Observation Space",
    "Rewards",
    "Starting State",
    "Episode End",
    "Arguments",
    "Version History",
]


def test_class_docs_are_a_gymnasium_spec_naming_every_argument_and_default():
    doc = inspect.getdoc(DualRetrievalEnv)
    assert [line[3:] for line in doc.splitlines() if line.startswith("## ")] == SPEC_SECTIONS
    table = doc.split("## Arguments")[1].split("## Version History")[0]
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in table.splitlines() if line.startswith("| ``")]
    documented = {name.strip("`"): ast.literal_eval(default) for name, _, default, _ in rows}
    params = inspect.signature(DualRetrievalEnv.__init__).parameters
    assert documented == {name: p.default for name, p in params.items() if name != "self"}


def test_the_former_mode_name_warns_and_runs_the_geometric_mode():
    with pytest.warns(DeprecationWarning, match="motion='tgraph' is deprecated, use motion='geometric'"):
        old = DualRetrievalEnv(n_objects=8, motion="tgraph")
    new = DualRetrievalEnv(n_objects=8, motion="geometric")
    assert old.motion == new.motion == "geometric"
    (_, a), (_, b) = old.reset(seed=4), new.reset(seed=4)
    assert a["scene"] == b["scene"] and np.array_equal(a["action_mask"], b["action_mask"])
    old.close()
    new.close()


@pytest.mark.parametrize(
    ("env_id", "kwargs", "mode"),
    [
        ("DualRetrieval-v0", {}, "sync"),
        ("DualRetrieval-v1", {}, "async"),
        ("DualRetrieval-v0", {"schedule": "async"}, "async"),
        ("DualRetrieval-v1", {"schedule": "sync"}, "sync"),
    ],
)
def test_ids_and_the_schedule_argument(env_id, kwargs, mode):
    env = gym.make(env_id, n_objects=8, motion="geometric", **kwargs)
    env.reset(seed=0)
    assert env.unwrapped.schedule_mode == mode
    assert type(env.unwrapped.schedule).__name__ == ("Schedule" if mode == "sync" else "Timeline")


@pytest.mark.parametrize("motion", MODES)
def test_both_schedules_report_the_schedule_metrics_on_one_allocation(motion):
    """The same allocation sequenced both ways: the schedule metrics are consistent."""
    n = 10 if motion == "geometric" else 6
    sync = gym.make("DualRetrieval-v0", n_objects=n, motion=motion)
    trace = random_episode(sync, seed=5)
    allocation = trace[-1][-1]["metrics"]["allocation"]
    asyn = gym.make("DualRetrieval-v1", n_objects=n, motion=motion)
    _, info = asyn.reset(seed=5)
    for obj, robot in allocation:
        _, _, term, _, info = asyn.step(asyn.unwrapped.encode(obj, robot))
    assert term and info["metrics"]["allocation"] == allocation
    for m in (trace[-1][-1]["metrics"], info["metrics"]):
        assert 0.0 < m["makespan_lower_bound"] <= m["makespan"] + 1e-9
        assert 0.0 <= m["idle_fraction"] < 1.0 and m["conflict_delay"] >= 0.0
    # The same tasks; the timeline's bound counts the shelf only up to each object's exit
    # (the steps', to each carry-out's end), so it is never above the steps' bound and
    # equals the same tasks' bound with those exits.
    line = asyn.unwrapped.schedule
    bound = info["metrics"]["makespan_lower_bound"]
    assert bound <= trace[-1][-1]["metrics"]["makespan_lower_bound"] + 1e-9
    assert bound == pytest.approx(makespan_lower_bound(2, line.tasks, line._durations, line.abandoned, line._exits))
    assert all(out is not None for out in line._exits)
    for env in (sync, asyn):
        rows = env.unwrapped.schedule.gantt()
        assert max(end for *_, end in rows) == pytest.approx(env.unwrapped.schedule.makespan)
        env.close()


def test_bad_schedules_are_refused():
    with pytest.raises(ValueError, match="schedule"):
        DualRetrievalEnv(n_objects=8, motion="geometric", schedule="asap")

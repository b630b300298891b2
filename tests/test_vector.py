"""The batched async vector env (dual_retrieval_env.vector.vector_env): Gymnasium's semantics, K envs per worker."""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import dual_retrieval_env  # noqa: F401  (registers the id)
from dual_retrieval_env.vector.env_batch import EnvBatch, resets_through
from dual_retrieval_env.vector.pool import PAUSE
from dual_retrieval_env.vector.vector_env import BatchedVectorEnv, split

KW = dict(n_objects=6, motion="geometric")


def batched(num_envs=4, workers=2, **kwargs):
    return gym.make_vec(
        "DualRetrieval-v0", num_envs=num_envs, vectorization_mode="vector_entry_point", workers=workers, **KW, **kwargs
    )


def legal(infos, rng):
    """A random legal action per env (0 where the mask is empty: an autoreset step)."""
    masks = infos["action_mask"] & infos["_action_mask"][:, None]
    return np.array([rng.choice(np.flatnonzero(m)) if m.any() else 0 for m in masks])


def assert_same(a, b):
    """Equal nested observations / infos (arrays exactly, scenes by value)."""
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            assert_same(a[k], b[k])
    elif isinstance(a, (tuple, list)) or (isinstance(a, np.ndarray) and a.dtype == object):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            assert_same(x, y)
    elif isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b)
    else:
        assert a == b


@pytest.fixture(scope="module")
def shared():
    envs = batched()
    yield envs
    envs.close()


def test_make_vec_reaches_it_through_the_vector_entry_point(shared):
    assert isinstance(shared.unwrapped, BatchedVectorEnv)
    assert shared.num_envs == 4 and shared.workers == 2 and len(shared.processes) == 2
    assert shared.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    single = gym.make("DualRetrieval-v0", **KW)
    assert shared.single_observation_space == single.observation_space
    assert shared.single_action_space == single.action_space
    assert shared.action_space == gym.vector.utils.batch_space(single.action_space, 4)
    assert shared.spec.id == "DualRetrieval-v0" and shared.spec.kwargs["workers"] == 2
    assert shared.get_attr("spec")[0].max_episode_steps == dual_retrieval_env.MAX_EPISODE_STEPS


@pytest.mark.parametrize(
    "mode, pause", [(AutoresetMode.NEXT_STEP, False), (AutoresetMode.SAME_STEP, False), (AutoresetMode.NEXT_STEP, True)]
)
def test_same_seeds_give_the_sync_vector_envs_episodes(mode, pause):
    """Obs, rewards, ends and merged infos equal a sync vector env's, step for step, autoresets included.

    ``pause``: every few steps the main process waits longer than the workers' ``PAUSE``,
    so they sample several scenes ahead per env (as during a learner's update).
    """
    sync = gym.make_vec(
        "DualRetrieval-v0", num_envs=4, vectorization_mode="sync", vector_kwargs={"autoreset_mode": mode}, **KW
    )
    vec = batched(autoreset_mode=mode)
    try:
        (o1, i1), (o2, i2) = sync.reset(seed=7), vec.reset(seed=7)
        assert_same(o1, o2)
        assert_same(i1, i2)
        rng, ends = np.random.default_rng(0), 0
        for k in range(40):
            if pause and k % 4 == 0:
                time.sleep(3 * PAUSE)
            actions = legal(i1, rng)
            *r1, i1 = sync.step(actions)
            *r2, i2 = vec.step(actions)
            for x, y in zip(r1, r2):
                assert_same(x, y)
            assert_same(i1, i2)
            ends += int(np.sum(r1[2] | r1[3]))
        assert ends >= 2  # the run crossed episode ends
        assert_same(sync.call("action_masks"), vec.call("action_masks"))
    finally:
        sync.close()
        vec.close()


def test_masks_are_each_envs_action_masks(shared):
    _, infos = shared.reset(seed=1)
    rng = np.random.default_rng(1)
    for _ in range(12):
        masks = shared.action_masks()
        assert masks.shape == (4, shared.single_action_space.n) and masks.dtype == bool
        np.testing.assert_array_equal(masks, np.stack(shared.call("action_masks")))
        live = infos["_action_mask"]
        np.testing.assert_array_equal(masks[live], infos["action_mask"][live])
        *_, infos = shared.step(legal(infos, rng))


def test_masks_cost_no_round_trip_until_a_call_may_change_an_env(shared, monkeypatch):
    _, infos = shared.reset(seed=4)
    *_, infos = shared.step(legal(infos, np.random.default_rng(4)))
    requests = []
    real = shared.pool.request
    monkeypatch.setattr(shared.pool, "request", lambda *a: requests.append(a[0]) or real(*a))
    expected = np.stack(shared.call("action_masks"))  # read-only: the cached masks stay
    np.testing.assert_array_equal(shared.action_masks(), expected)
    assert requests == ["call"]  # the call above; action_masks() itself asked no worker
    shared.set_attr("invalid_penalty", 10.0)  # may change an env: the envs are asked again
    np.testing.assert_array_equal(shared.action_masks(), expected)
    assert requests == ["call", "set_attr", "call"]


def test_next_step_autoreset_resets_instead_of_stepping(shared):
    """After an episode ends, that env's next step is its reset: reward 0, a fresh episode's info."""
    _, infos = shared.reset(seed=2)
    rng = np.random.default_rng(2)
    for _ in range(60):
        _, _, term, trunc, infos = shared.step(legal(infos, rng))
        if (term | trunc).any():
            break
    done = term | trunc
    assert done.any() and infos["_metrics"][done].all()
    assert not shared.action_masks()[done].any()  # the ended env is still in its final state
    _, reward, term, trunc, infos = shared.step(legal(infos, rng))
    assert (reward[done] == 0).all() and not (term | trunc)[done].any()
    assert (infos["makespan"][done] == 0).all() and not infos["_metrics"][done].any()
    assert shared.action_masks()[done].any(axis=1).all()


def test_reset_mask_resets_only_the_masked_envs(shared):
    _, first = shared.reset(seed=3)
    rng = np.random.default_rng(3)
    shared.step(legal(first, rng))
    mask = np.array([True, False, False, True])
    obs, infos = shared.reset(seed=3, options={"reset_mask": mask})
    np.testing.assert_array_equal(infos["_scene"], mask)
    assert_same(infos["scene"][mask], first["scene"][mask])  # same seeds: same scenes
    with pytest.raises(ValueError, match="reset_mask"):
        shared.reset(options={"reset_mask": np.zeros(4, dtype=bool)})


def test_call_get_attr_set_attr(shared):
    assert shared.get_attr("n_objects") == (6, 6, 6, 6)
    shared.set_attr("invalid_penalty", [1.0, 2.0, 3.0, 4.0])
    assert shared.get_attr("invalid_penalty") == (1.0, 2.0, 3.0, 4.0)
    shared.set_attr("invalid_penalty", 10.0)
    assert shared.call("decode", 7) == ((1, 1),) * 4
    with pytest.raises(ValueError, match="set_attr needs 4 values"):
        shared.set_attr("invalid_penalty", [1.0])
    with pytest.raises(ValueError, match="use the vector env's own step"):
        shared.call("step", 0)


def test_a_worker_error_is_raised_and_the_env_goes_on():
    vec = batched(num_envs=2, invalid_action="raise")
    try:
        _, infos = vec.reset(seed=0)
        masks = vec.action_masks()
        bad = np.array([np.flatnonzero(masks[0])[0], np.flatnonzero(~masks[1])[0]])
        with pytest.raises(ValueError, match="masked out"):
            vec.step(bad)
        _, infos = vec.reset(seed=0)  # the pipes are still in step
        vec.step(legal(infos, np.random.default_rng(0)))
    finally:
        vec.close()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(num_envs=3, workers=2), r"num_envs \(3\) must be a multiple of workers \(2\)"),
        (dict(num_envs=4, workers=0), "workers must be an integer >= 1"),
        (dict(num_envs=0, workers=1), "num_envs must be an integer >= 1"),
        (dict(num_envs=2, workers=2.0), "workers must be an integer"),
        (dict(num_envs=2, workers=1, context="fork"), "context must be one of"),
        (dict(num_envs=2, workers=1, autoreset_mode="Sometimes"), "autoreset_mode must be one of"),
        (dict(num_envs=2, workers=1, n_objects=1), "n_objects"),
    ],
)
def test_bad_arguments_are_value_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        BatchedVectorEnv(**{**KW, **kwargs})


def test_default_workers_divide_num_envs(monkeypatch):
    assert [list(b) for b in split(4, 2)] == [[0, 1], [2, 3]]
    monkeypatch.setattr("os.cpu_count", lambda: 4)
    assert [len(b) for b in split(6)] == [2, 2, 2]  # 3 workers: the largest divisor of 6 up to 4 cores
    assert len(split(5)) == 1 and len(split(2)) == 2


def test_close_stops_every_worker_and_twice_is_fine():
    vec = batched(num_envs=2, workers=2)
    procs = list(vec.processes)
    vec.reset(seed=0)
    vec.close()
    assert all(not p.is_alive() and p.exitcode == 0 for p in procs)
    vec.close()
    with pytest.raises(gym.error.ClosedEnvironmentError):
        vec.step(np.zeros(2, dtype=int))


def test_env_batch_is_the_workers_core_in_process():
    envs = [gym.make("DualRetrieval-v0", **KW) for _ in range(2)]
    batch = EnvBatch(envs)
    try:
        out = batch.reset([5, 6], None, [True, False])
        assert out[1] == (None, {}) and "action_mask" in out[0][1]
        with pytest.raises(ValueError, match="use the vector env's own reset"):
            batch.call("reset")
    finally:
        batch.close()


def rng_state(batch):
    return [env.unwrapped.np_random.bit_generator.state for env in batch.envs]


@pytest.mark.parametrize("depth, stages", [(1, None), (3, None), (2, 1), (1, 3)])
def test_prefetched_scenes_give_the_same_episodes(depth, stages):
    """Prefetching at every chance changes no step: scenes, rewards, ends, masks equal a plain batch's.

    ``stages``: prefetch stages between two steps (None: until the queues are full), so
    that steps and resets come while a draw is under way.
    """
    plain = EnvBatch([gym.make("DualRetrieval-v0", **KW) for _ in range(2)], prefetch=False)
    eager = EnvBatch([gym.make("DualRetrieval-v0", **KW) for _ in range(2)])
    try:
        a, b = plain.reset([4, 5], None, [True, True]), eager.reset([4, 5], None, [True, True])
        rng, ends, used = np.random.default_rng(4), 0, 0
        for _ in range(40):
            assert not plain.prefetch(depth)
            if stages is None:
                while eager.prefetch(depth):
                    pass
                assert all(len(p) == depth for p in eager.pending) and eager.drawing is None
            else:
                for _ in range(stages):
                    eager.prefetch(depth)
            masks = [info["action_mask"] for *_, info in a]
            actions = [rng.choice(np.flatnonzero(m)) if m.any() else 0 for m in masks]
            a, b = plain.step(actions), eager.step(actions)
            used += sum(len(p) < depth for p in eager.pending)  # a reset took its oldest scene
            for x, y in zip(a, b):
                assert_same(list(x), list(y))
            ends += sum(bool(r[2] or r[3]) for r in a)
        assert ends >= 2 and (used >= 2 or stages is not None)
        while eager.prefetch(depth):
            pass
        assert eager.call("action_masks") and eager.pending[0]  # read-only: the scenes stay
        eager.call("np_random_seed")  # may read the generator: forget the scenes, restore its state
        assert eager.pending == [[], []] and rng_state(eager) == rng_state(plain)
        eager.prefetch(depth)
        eager.set_attr("invalid_penalty", [1.0, 1.0])
        assert eager.pending == [[], []] and rng_state(eager) == rng_state(plain)
        eager.prefetch(depth)
        assert_same(list(plain.reset([9, None], None, [True, True])), list(eager.reset([9, None], None, [True, True])))
    finally:
        plain.close()
        eager.close()


def test_a_queued_scene_of_other_settings_is_resampled():
    """A scene queued before n_objects changed is not the reset's: the reset samples from its state."""
    plain = EnvBatch([gym.make("DualRetrieval-v0", **KW)], prefetch=False)
    eager = EnvBatch([gym.make("DualRetrieval-v0", **KW)])
    try:
        plain.reset([3], None, [True])
        eager.reset([3], None, [True])
        while eager.prefetch(2):
            pass
        for batch in (plain, eager):  # as a curriculum wrapper does between episodes
            batch.envs[0].unwrapped.n_objects = KW["n_objects"] - 1
        for _ in range(2):
            assert_same(list(plain.reset([None], None, [True])), list(eager.reset([None], None, [True])))
        assert rng_state(eager) == rng_state(plain)
        with pytest.raises(ValueError, match="depth"):
            eager.prefetch(0)
    finally:
        plain.close()
        eager.close()


class Reseeding(gym.Wrapper):
    """A wrapper whose reset is not its env's (it picks the seed)."""

    def reset(self, *, seed=None, options=None):
        return self.env.reset(seed=123 if seed is None else seed, options=options)


def test_only_envs_whose_wrappers_pass_resets_through_are_prefetched():
    env = gym.make("DualRetrieval-v0", **KW)
    assert resets_through(env) and resets_through(gym.wrappers.RecordEpisodeStatistics(env)) is False
    assert not resets_through(Reseeding(env)) and resets_through(Reseeding(env), trusted=(Reseeding,))
    assert resets_through(gym.Wrapper(env))  # overrides nothing
    batch = EnvBatch([Reseeding(env), env])
    batch.reset([None, 1], None, [True, True])
    assert batch.can_prefetch == [False, True] and batch.prefetch()
    while batch.prefetch():  # the draw's remaining stages
        pass
    assert not batch.pending[0] and len(batch.pending[1]) == 1
    batch.close()

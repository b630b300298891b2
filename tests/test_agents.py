"""The learned allocators: training, loading, masked play, the missing-extra message."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from extras import require

import dual_retrieval_env  # noqa: F401 - registers the id

ROOT = Path(__file__).resolve().parents[1]
require("sb3_contrib", "rl", module_level=True)  # the RL extra: skip, saying how to install it

from agents import load_policy, train  # noqa: E402
from agents.evaluate import RandomMaskedPolicy, compare, markdown_table, run_episodes  # noqa: E402

N = 5


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    """A few hundred steps on two SubprocVecEnv workers, with eval and checkpoints."""
    out = tmp_path_factory.mktemp("run")
    return tiny_train(out, timesteps=256, n_steps=64, n_epochs=2, eval_freq=128, eval_episodes=2, vec_env="subproc")


def tiny_train(out: Path, **options) -> Path:
    """A short training run at N objects (``options`` override the small defaults)."""
    defaults = dict(
        n_objects=N, n_envs=2, envs_per_worker=1, batch_size=64, seed=0, checkpoint_freq=128, progress_bar=False
    )
    return train(**{**defaults, "out": out, **options})


def test_training_writes_model_checkpoints_logs(trained: Path) -> None:
    out = trained.parent
    assert trained == out / "model.zip" and trained.is_file()
    assert sorted(p.name for p in (out / "checkpoints").glob("*.zip"))
    assert (out / "best_model.zip").is_file() and (out / "eval" / "evaluations.npz").is_file()
    assert list((out / "tb").rglob("events.out.tfevents.*"))
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["env_kwargs"]["n_objects"] == N and cfg["trained_timesteps"] >= 256 and cfg["vec_env"] == "subproc"


def test_loaded_policy_plays_only_unmasked_actions(trained: Path) -> None:
    policy = load_policy(trained)
    env = gym.make("DualRetrieval-v0", n_objects=N, motion="geometric")
    for seed in range(30_000, 30_005):
        policy.reset(seed=seed)
        obs, info = env.reset(seed=seed)
        done = False
        while not done:
            action = policy(obs, info)
            assert isinstance(action, int) and info["action_mask"][action]
            obs, _, terminated, truncated, info = env.step(action)
            assert not info["invalid_action"]
            done = terminated or truncated
        assert terminated and info["metrics"]["success"]
        assert policy.stats["repaired"] == 0 and policy.stats["decisions"] > 0
    env.close()


def test_load_policy_accepts_directory_and_rejects_missing(trained: Path, tmp_path: Path) -> None:
    assert load_policy(trained.parent).path == trained
    with pytest.raises(FileNotFoundError):
        load_policy(tmp_path / "nope.zip")


def test_policy_falls_back_to_a_valid_action(trained: Path) -> None:
    policy = load_policy(trained)
    env = gym.make("DualRetrieval-v0", n_objects=N, motion="geometric")
    obs, info = env.reset(seed=1)

    class Wrong:  # a model that always predicts a masked action
        observation_space, action_space = policy.model.observation_space, policy.model.action_space

        def predict(self, obs, action_masks, deterministic):
            return np.array(int(np.flatnonzero(~action_masks)[0])), None

    policy.model = Wrong()
    action = policy(obs, info)
    assert action == int(np.flatnonzero(info["action_mask"])[0]) and policy.stats["repaired"] == 1


def test_policy_rejects_an_env_of_another_size(trained: Path) -> None:
    env = gym.make("DualRetrieval-v0", n_objects=N + 1, motion="geometric")
    obs, info = env.reset(seed=0)
    with pytest.raises(ValueError, match="max_objects"):
        load_policy(trained)(obs, info)


def test_masks_reach_subprocess_workers() -> None:
    from sb3_contrib.common.maskable.utils import get_action_masks
    from stable_baselines3.common.vec_env import SubprocVecEnv

    from agents.train import make_env_fn

    venv = SubprocVecEnv([make_env_fn({"n_objects": N, "motion": "geometric"}, 0.1) for _ in range(2)])
    try:
        venv.seed(3)
        venv.reset()
        masks = get_action_masks(venv)
        assert masks.shape == (2, 2 * N) and masks.dtype == bool and masks.any(axis=1).all()
    finally:
        venv.close()


def test_evaluation_helpers() -> None:
    res = compare({"random-masked": RandomMaskedPolicy()}, range(20_000, 20_003), n_objects=N)
    s = res["random-masked"]["summary"]
    assert s["episodes"] == 3 and s["success_rate"] == 1.0 and s["invalid_actions"] == 0
    assert "random-masked" in markdown_table(res, None)
    env = gym.make("DualRetrieval-v0", n_objects=N, motion="geometric")
    a = run_episodes(RandomMaskedPolicy(), env, [7, 8])
    b = run_episodes(RandomMaskedPolicy(), env, [7, 8])
    assert [r["makespan"] for r in a] == [r["makespan"] for r in b]  # seeded per episode


def test_train_parser_and_bad_arguments(tmp_path: Path) -> None:
    from agents.train import add_train_parser, main

    parser = argparse.ArgumentParser()
    add_train_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(
        [
            "train",
            "--algo",
            "maskable-ppo",
            "--n-objects",
            "12",
            "--timesteps",
            "200000",
            "--n-envs",
            "2",
            "--motion",
            "geometric",
            "--seed",
            "0",
            "--out",
            "runs/x",
        ]
    )
    assert (args.n_objects, args.timesteps, args.n_envs, args.out) == (12, 200_000, 2, Path("runs/x"))
    assert callable(args.func)
    with pytest.raises(SystemExit):
        parser.parse_args(["train", "--timesteps", "0"])
    assert main(["--n-objects", "1", "--timesteps", "10", "--out", str(tmp_path / "bad"), "--no-progress"]) == 2
    assert not (tmp_path / "bad").exists()


def _run(code: str, *args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run(
        [sys.executable, *(("-c", code) if code else ()), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
        env=env,
    )


def test_missing_extra_message_and_exit_status() -> None:
    code = textwrap.dedent("""
        import sys
        for m in ("torch", "stable_baselines3", "sb3_contrib"):
            sys.modules[m] = None
        import dual_retrieval_env, baselines, agents
        from baselines import make_policy
        make_policy("greedy")
        assert not agents.rl_available()
        try:
            agents.load_policy("model.zip")
        except agents.MissingExtraError as e:
            assert 'pip install -e ".[rl]"' in str(e), e
        else:
            raise SystemExit("load_policy did not fail")
        from agents.train import main
        rc = main(["--timesteps", "10", "--out", "runs/never"])
        from baselines import cli
        cli_rc = cli.main(["train", "--timesteps", "10", "--out", "runs/never"]) if "train" in cli.COMMANDS else rc
        sys.exit(10 * rc + cli_rc)
    """)
    r = _run(code)
    assert r.returncode == 22, r.stderr
    assert 'pip install -e ".[rl]"' in r.stderr and "torch==2.13.0" in r.stderr
    assert not (ROOT / "runs" / "never").exists()


def test_example_runs_with_tiny_budget(tmp_path: Path) -> None:
    r = _run(
        "",
        str(ROOT / "examples" / "train_allocator.py"),
        "--n-objects",
        str(N),
        "--timesteps",
        "64",
        "--n-envs",
        "1",
        "--n-steps",
        "64",
        "--episodes",
        "2",
        "--out",
        str(tmp_path / "ex"),
        "--no-progress",
    )
    assert r.returncode == 0, r.stderr
    assert "| ppo |" in r.stdout and "| random-masked |" in r.stdout
    assert (tmp_path / "ex" / "model.zip").is_file()


def test_batched_vec_env_gives_the_dummy_vec_envs_episodes() -> None:
    """K = 2 envs per worker, SB3's API: obs, rewards, dones, infos and reset_infos equal DummyVecEnv's."""
    from sb3_contrib.common.maskable.utils import get_action_masks
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.batched import BatchedVecEnv
    from agents.train import make_env_fn

    fns = [make_env_fn({"n_objects": N, "motion": "geometric"}, 0.1) for _ in range(4)]
    dummy, batched = DummyVecEnv(fns), BatchedVecEnv(fns, workers=2)
    try:
        assert batched.workers == 2 and batched.num_envs == 4
        assert batched.env_is_wrapped(Monitor) == [True] * 4 and batched.get_attr("n_objects", [1, 3]) == [N, N]
        for venv in (dummy, batched):
            venv.seed(11)
        o1, o2 = dummy.reset(), batched.reset()
        rng, dones = np.random.default_rng(0), 0
        for _ in range(30):
            for k in o1:
                np.testing.assert_array_equal(o1[k], o2[k])
            masks = get_action_masks(batched)
            np.testing.assert_array_equal(masks, get_action_masks(dummy))
            actions = np.array([rng.choice(np.flatnonzero(m)) for m in masks])
            for venv in (dummy, batched):
                venv.step_async(actions)
            (o1, r1, d1, i1), (o2, r2, d2, i2) = dummy.step_wait(), batched.step_wait()
            np.testing.assert_array_equal(r1, r2)
            np.testing.assert_array_equal(d1, d2)
            for a, b in zip(i1, i2):
                assert a.keys() == b.keys() and a["makespan"] == b["makespan"]
                if "terminal_observation" in a:
                    for k in a["terminal_observation"]:
                        np.testing.assert_array_equal(a["terminal_observation"][k], b["terminal_observation"][k])
                    assert a["episode"]["r"] == b["episode"]["r"] and a["is_success"] == b["is_success"]
            assert [x["scene"] for x in dummy.reset_infos] == [x["scene"] for x in batched.reset_infos]
            dones += int(d1.sum())
        assert dones >= 2
        batched.set_attr("reward_scale", 1.0, indices=[0])
        assert batched.get_attr("reward_scale") == [1.0, 0.1, 0.1, 0.1]
        assert batched.env_method("decode", 1, indices=2) == [(1, 0)]
        assert batched.env_method("action_masks", indices=[3])[0].shape == (2 * N,)
    finally:
        dummy.close()
        batched.close()


def test_envs_per_worker_follows_the_cores_by_default(monkeypatch) -> None:
    """Unset, the envs go to as many workers as divide them and the cores run at once."""
    from agents.config import TrainConfig

    for cores, n_envs, per_worker, kind in (
        (2, 8, 4, "batched"),
        (2, 2, 1, "subproc"),
        (1, 8, 8, "batched"),
        (8, 8, 1, "subproc"),
        (4, 6, 2, "batched"),
        (2, 1, 1, "dummy"),
    ):
        monkeypatch.setattr("os.cpu_count", lambda c=cores: c)
        config = TrainConfig(n_envs=n_envs)
        config.validate()
        assert (config.per_worker, config.vec_kind) == (per_worker, kind), (cores, n_envs)
    assert TrainConfig().n_envs == 8
    with pytest.raises(ValueError, match="envs_per_worker must be an integer >= 1"):
        TrainConfig(envs_per_worker=0).validate()


def test_training_with_envs_per_worker(tmp_path: Path) -> None:
    from agents.config import TrainConfig

    with pytest.raises(ValueError, match="multiple of envs_per_worker"):
        TrainConfig(n_envs=3, envs_per_worker=2).validate()
    assert TrainConfig(n_envs=4, envs_per_worker=2).vec_kind == "batched"
    assert TrainConfig(n_envs=2, envs_per_worker=1).vec_kind == "subproc" and TrainConfig(n_envs=1).vec_kind == "dummy"
    path = tiny_train(
        tmp_path / "run",
        timesteps=128,
        n_envs=4,
        envs_per_worker=2,
        n_steps=32,
        n_epochs=1,
        eval_freq=0,
        checkpoint_freq=0,
    )
    cfg = json.loads((path.parent / "config.json").read_text())
    assert cfg["vec_env"] == "batched" and cfg["envs_per_worker"] == 2 and cfg["trained_timesteps"] >= 128


def test_seed_cycle_envs_are_not_prefetched() -> None:
    """SeedCycle seeds its resets, so a prefetched scene would start another episode."""
    from stable_baselines3.common.monitor import Monitor

    from agents.train import make_env_fn
    from dual_retrieval_env.vector.env_batch import EnvBatch

    kwargs = {"n_objects": N, "motion": "geometric"}
    batch = EnvBatch([make_env_fn(kwargs, seeds=[1, 2])(), make_env_fn(kwargs)()], trusted=(Monitor,))
    assert batch.can_prefetch == [False, True]
    batch.close()

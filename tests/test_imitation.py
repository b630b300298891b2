"""The behaviour-cloning warm start: demonstrations, the fit, and a run that starts from it."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from extras import require
from tiny_runs import TINY_SET

import dual_retrieval_env  # noqa: F401 - registers the ids

require("sb3_contrib", "rl", module_level=True)  # the RL extra: skip, saying how to install it

from sb3_contrib import MaskablePPO  # noqa: E402

from agents import train  # noqa: E402
from agents.config import TrainConfig  # noqa: E402
from agents.imitation import Demonstrations, collect_demonstrations, pretrain  # noqa: E402
from agents.set_encoder import SetAllocatorPolicy  # noqa: E402
from baselines import make_policy  # noqa: E402

KWARGS = dict(n_objects=9, max_objects=10, motion="geometric", reward="makespan")


def _demos(episodes: int = 12, workers: int = 1) -> Demonstrations:
    return collect_demonstrations("DualRetrieval-v1", KWARGS, episodes, (6, 9), expert="makespan", workers=workers)


def test_demonstrations_are_the_experts_decisions_and_returns() -> None:
    demos = _demos()
    assert len(demos) >= 12 and demos.masks.shape == (len(demos), 20)
    assert demos.masks[np.arange(len(demos)), demos.actions].all()  # every recorded action was unmasked
    # Replaying the first episode reproduces its actions and its return (gamma 1, unscaled).
    env = gym.make("DualRetrieval-v1", **KWARGS)
    env.unwrapped.n_objects = int(demos.obs["valid"][0].sum())
    obs, info = env.reset(seed=2_000_000)
    policy = make_policy("makespan")
    policy.reset(seed=2_000_000)
    total, k, done = 0.0, 0, False
    while not done:
        np.testing.assert_array_equal(obs["positions"], demos.obs["positions"][k])
        action = policy(obs, info)
        assert action == demos.actions[k]
        obs, reward, terminated, truncated, info = env.step(action)
        total, k, done = total + reward, k + 1, terminated or truncated
    assert demos.returns[0] == pytest.approx(total, rel=1e-5)
    assert demos.makespans[0] == pytest.approx(info["makespan"])
    env.close()


def test_demonstrations_do_not_depend_on_the_workers() -> None:
    one, two = _demos(6, workers=1), _demos(6, workers=2)
    assert sorted(one.returns.tolist()) == sorted(two.returns.tolist())
    with pytest.raises(ValueError, match="episodes"):
        collect_demonstrations("DualRetrieval-v1", KWARGS, 0, (6, 9))


def test_pretraining_fits_the_expert() -> None:
    demos = _demos(20)
    env = gym.make("DualRetrieval-v1", **KWARGS)
    model = MaskablePPO(
        SetAllocatorPolicy,
        env,
        device="cpu",
        seed=0,
        policy_kwargs=dict(features_extractor_kwargs=dict(d_model=16, n_heads=2, n_layers=1), net_arch=[16]),
    )
    env.close()
    first = pretrain(model, demos, epochs=1, batch_size=32)
    last = pretrain(model, demos, epochs=30, batch_size=32)
    assert last["loss"] < first["loss"] and last["accuracy"] > max(first["accuracy"], 0.6)
    assert last["samples"] == len(demos)


def test_imitation_option_is_checked_and_recorded(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="imitate must be a built-in policy"):
        TrainConfig(imitate="nope").validate()
    with pytest.raises(ValueError, match="imitate_episodes"):
        TrainConfig(imitate="makespan", imitate_episodes=0).validate()
    out = tmp_path / "run"
    train(
        **TINY_SET,
        n_objects=7,
        max_objects=10,
        curriculum=(6, 8),
        timesteps=64,
        n_envs=1,
        n_steps=32,
        batch_size=32,
        n_epochs=1,
        eval_freq=32,
        checkpoint_freq=0,
        imitate="makespan",
        imitate_episodes=8,
        imitate_epochs=2,
        out=out,
    )
    record = json.loads((out / "config.json").read_text())["imitation"]
    assert record["expert"] == "makespan" and record["episodes"] == 8 and record["samples"] > 0
    assert (out / "imitation_model.zip").is_file()
    with np.load(out / "eval" / "evaluations.npz") as log:
        assert log["timesteps"][0] == 0  # the warm start's own evaluation comes first

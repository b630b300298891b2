"""Gymnasium habits over every registered id of the package (``docs/design.md``).

``gym.register_envs`` accepts the package, ``check_env`` passes, and two envs made
with the same seed play the same episode, in both motion modes (``planned`` under
its marker, so the default suite stays quick).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import dual_retrieval_env

gym.register_envs(dual_retrieval_env)
IDS = [env_id for env_id, spec in gym.registry.items() if str(spec.entry_point).startswith("dual_retrieval_env.")]
N = 5
MODES = ["geometric", pytest.param("planned", marks=pytest.mark.planned)]


def test_register_envs_and_limit() -> None:
    assert dual_retrieval_env.ENV_ID in IDS
    assert gym.spec(dual_retrieval_env.ENV_ID).max_episode_steps == dual_retrieval_env.MAX_EPISODE_STEPS


@pytest.mark.parametrize("motion", MODES)
@pytest.mark.parametrize("env_id", IDS)
def test_check_env(env_id: str, motion: str) -> None:
    env = gym.make(env_id, n_objects=N, motion=motion)
    try:
        check_env(env.unwrapped, skip_render_check=True)
    finally:
        env.close()


def _rollout(env_id: str, motion: str, seed: int) -> list:
    env = gym.make(env_id, n_objects=N, motion=motion)
    try:
        obs, info = env.reset(seed=seed)
        trace = [(sorted((k, v.tobytes()) for k, v in obs.items()), info["action_mask"].tobytes())]
        done = False
        while not done:
            action = int(np.flatnonzero(info["action_mask"])[0])
            obs, reward, terminated, truncated, info = env.step(action)
            trace.append((action, reward, terminated, truncated, info["makespan"], info["action_mask"].tobytes()))
            done = terminated or truncated
        return trace + [info["metrics"]["allocation"]]
    finally:
        env.close()


@pytest.mark.parametrize("motion", MODES)
@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_same_episode(env_id: str, motion: str) -> None:
    assert _rollout(env_id, motion, 3) == _rollout(env_id, motion, 3)

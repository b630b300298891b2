"""Env wrappers and factories for training (pure gymnasium; picklable for SubprocVecEnv workers)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym


class AllocatorWrapper(gym.Wrapper):
    """Scales the reward and adds ``info["is_success"]`` at the end of an episode.

    Args:
        env: A ``DualRetrieval-v0`` env (possibly wrapped).
        reward_scale: Factor applied to every reward.
    """

    def __init__(self, env: gym.Env, reward_scale: float = 1.0) -> None:
        super().__init__(env)
        self.reward_scale = float(reward_scale)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if "metrics" in info:
            info["is_success"] = bool(info["metrics"]["success"])
        elif terminated or truncated:
            info["is_success"] = False
        return obs, float(reward) * self.reward_scale, terminated, truncated, info


class SeedCycle(gym.Wrapper):
    """Resets without a seed draw the next seed of a fixed list (held-out scenes).

    Args:
        env: The env to wrap.
        seeds: Reset seeds, used in order and cyclically; :meth:`rewind` restarts.
    """

    def __init__(self, env: gym.Env, seeds: Sequence[int]) -> None:
        super().__init__(env)
        self.seeds = [int(s) for s in seeds]
        self._next = 0

    def rewind(self) -> None:
        """Make the next reset use the first seed again."""
        self._next = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is None and self.seeds:
            seed = self.seeds[self._next % len(self.seeds)]
            self._next += 1
        return self.env.reset(seed=seed, options=options)


def make_env_fn(
    env_kwargs: dict[str, Any], reward_scale: float = 1.0, seeds: Sequence[int] | None = None, monitor: bool = True
) -> Callable[[], gym.Env]:
    """A factory of wrapped envs for SB3 vector envs.

    Order: ``gym.make`` -> [``SeedCycle``] -> ``Monitor`` (unscaled episode return)
    -> ``AllocatorWrapper`` (scaling, ``is_success``).
    """

    def _make() -> gym.Env:
        from stable_baselines3.common.monitor import Monitor

        import dual_retrieval_env  # noqa: F401 - registers the id in a fresh worker

        env = gym.make("DualRetrieval-v0", **env_kwargs)
        if seeds is not None:
            env = SeedCycle(env, seeds)
        if monitor:
            env = Monitor(env)
        return AllocatorWrapper(env, reward_scale)

    return _make

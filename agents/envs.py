"""Env wrappers and factories for training (pure gymnasium; picklable for SubprocVecEnv workers)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

#: The env id training runs on unless told otherwise (the paper's synchronised MMAS).
DEFAULT_ENV_ID = "DualRetrieval-v0"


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


class ObjectCountCurriculum(gym.Wrapper):
    """Episodes of N objects drawn from ``[low, upper]``, where ``upper`` grows with training progress.

    The env samples its scenes with ``unwrapped.n_objects`` objects, so this wrapper
    sets that attribute to the next episode's N right after each reset (and once when
    it is made); the env itself, its seeding and its spaces (``max_objects`` slots)
    are untouched. Because the next N is known before the next reset, a batched
    vector env's worker may sample that scene ahead of time (its scene prefetch,
    :class:`dual_retrieval_env.vector.env_batch.EnvBatch`): the wrapper passes seeds
    and options through unchanged and is a trusted wrapper there
    (:class:`agents.batched.BatchedVecEnv`).

    ``upper = low + round((high - low) * min(1, progress / ramp))``: N = ``low`` at the
    start, the whole range ``[low, high]`` from ``progress = ramp`` on (at once when
    ``ramp = 0``). N is drawn uniformly from the wrapper's own generator.

    Args:
        env: A ``DualRetrieval`` env made with ``n_objects=high`` (so that its own
            check covers the largest scene) and ``max_objects >= high``.
        low, high: The range of N.
        ramp: The fraction of training over which ``upper`` grows from ``low`` to ``high``.
        seed: Seed of the generator of N.

    Raises:
        ValueError: For ``low < 2``, ``high < low``, ``high`` beyond the env's slots or ``ramp`` outside [0, 1].
    """

    def __init__(self, env: gym.Env, low: int, high: int, ramp: float = 0.5, seed: int | None = None) -> None:
        super().__init__(env)
        if not 2 <= low <= high <= env.unwrapped.max_objects:
            raise ValueError(
                f"the curriculum's N range [{low}, {high}] must lie in [2, max_objects = {env.unwrapped.max_objects}]"
            )
        if not 0.0 <= ramp <= 1.0:
            raise ValueError(f"curriculum ramp must be in [0, 1], got {ramp!r}")
        self.low, self.high, self.ramp = int(low), int(high), float(ramp)
        self.progress = 0.0
        self.rng = np.random.default_rng(seed)
        self._draw()

    @property
    def upper(self) -> int:
        """The largest N of the next episodes at the current progress."""
        grown = 1.0 if self.ramp == 0 else min(1.0, self.progress / self.ramp)
        return self.low + int(round((self.high - self.low) * grown))

    def set_progress(self, progress: float) -> None:
        """Training progress in [0, 1] (``num_timesteps / timesteps``); the episode after next sees it."""
        self.progress = float(np.clip(progress, 0.0, 1.0))

    def _draw(self) -> None:
        self.unwrapped.n_objects = int(self.rng.integers(self.low, self.upper + 1))

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        out = self.env.reset(seed=seed, options=options)
        self._draw()  # the next episode's N
        return out


def make_env_fn(
    env_kwargs: dict[str, Any],
    reward_scale: float = 1.0,
    seeds: Sequence[int] | None = None,
    monitor: bool = True,
    env_id: str = DEFAULT_ENV_ID,
    curriculum: dict[str, Any] | None = None,
) -> Callable[[], gym.Env]:
    """A factory of wrapped envs for SB3 vector envs.

    Order: ``gym.make(env_id)`` -> [``ObjectCountCurriculum(**curriculum)``] ->
    [``SeedCycle``] -> ``Monitor`` (unscaled episode return) -> ``AllocatorWrapper``
    (scaling, ``is_success``).
    """

    def _make() -> gym.Env:
        from stable_baselines3.common.monitor import Monitor

        import dual_retrieval_env  # noqa: F401 - registers the id in a fresh worker

        env = gym.make(env_id, **env_kwargs)
        if curriculum is not None:
            env = ObjectCountCurriculum(env, **curriculum)
        if seeds is not None:
            env = SeedCycle(env, seeds)
        if monitor:
            env = Monitor(env)
        return AllocatorWrapper(env, reward_scale)

    return _make

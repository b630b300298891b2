"""The one episode loop: a policy plays an env from reset to the end.

Every harness plays its episodes through :func:`play_episode`: the benchmark runner
(:mod:`baselines.bench.jobs`), the learner's evaluation (:mod:`agents.evaluate`), GIF
recording (:func:`dual_retrieval_env.render.record_episode_gif`) and the benchmark
scripts. A policy is any ``policy(obs, info) -> action`` callable; one with a
``reset(seed=...)`` method is reseeded with the episode's seed first.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["EpisodeLog", "play_episode"]


@dataclass(frozen=True)
class EpisodeLog:
    """What :func:`play_episode` saw: the env's final metrics and the loop's counts.

    Attributes:
        metrics: ``info["metrics"]`` at the end (or ``env.unwrapped.metrics()``).
        steps: Env steps taken.
        invalid: Steps whose action was invalid.
        failures: Steps whose motion failed.
        decision_time: Wall-clock seconds spent inside the policy.
        timed_out: Whether the episode was cut by the TAMP time limit.
    """

    metrics: dict[str, Any]
    steps: int
    invalid: int
    failures: int
    decision_time: float
    timed_out: bool


def play_episode(
    env,
    policy: Callable,
    seed: int | None,
    options: dict[str, Any] | None = None,
    time_limit: float = float("inf"),
    on_step: Callable[[], None] | None = None,
) -> EpisodeLog:
    """Reset ``policy`` and ``env`` with ``seed`` (and ``options``) and play one episode.

    The episode ends when the env terminates or truncates, when no action is
    unmasked, or when the TAMP time plus the policy's time exceeds ``time_limit``.
    ``on_step`` is called after the reset and after every step (e.g. to render).
    """
    if hasattr(policy, "reset"):
        policy.reset(seed=seed)
    obs, info = env.reset(seed=seed, options=options)
    if on_step is not None:
        on_step()
    steps = invalid = failures = 0
    decision_time, timed_out, done = 0.0, False, False
    while not done and np.any(info["action_mask"]):
        start = time.perf_counter()
        action = policy(obs, info)
        decision_time += time.perf_counter() - start
        obs, _, terminated, truncated, info = env.step(action)
        steps += 1
        invalid += bool(info.get("invalid_action"))
        failures += bool(info.get("motion_failed"))
        if on_step is not None:
            on_step()
        done = terminated or truncated
        timed_out = not done and info["planning_time"] + decision_time > time_limit
        done = done or timed_out
    metrics = info.get("metrics") or env.unwrapped.metrics()
    return EpisodeLog(metrics, steps, invalid, failures, decision_time, timed_out)

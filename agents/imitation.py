"""A warm start for the learner: behaviour cloning of a planner before PPO.

PPO from a random initialisation spends most of a short budget discovering what the
paper's planners already know (follow the T-graph's plans, alternate the arms). So a
run may first *imitate* a built-in policy -- by default ``makespan``, the uniform-cost
search over the MMAS makespan under the same time model the geometric training env
executes -- and then let PPO improve on it with the env's own reward.

1. :func:`collect_demonstrations` plays the planner on ``episodes`` training scenes
   (reset seeds :data:`DEMO_SEED` and up, N uniform over the curriculum's range, or
   ``n_objects``), in ``workers`` processes. Each step records the observation, the
   env's action mask, the planner's action and the return to go (the scaled reward
   summed to the episode's end; gamma is 1). The scenes are neither the held-out
   evaluation's (seeds 10,000 and up) nor the bench's.
2. :func:`pretrain` fits the model's policy to those actions (cross-entropy over the
   masked distribution, as MaskablePPO's ``evaluate_actions`` computes it) and its
   value to the returns (mean squared error), so that PPO starts from the planner with
   a critic that already knows what its states are worth.

The result is deterministic for a given config: demonstrations are gathered in seed
order and the minibatches are drawn from ``np.random.default_rng(seed)``.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["DEMO_SEED", "Demonstrations", "collect_demonstrations", "pretrain"]

#: First reset seed of the demonstration scenes.
DEMO_SEED = 2_000_000


@dataclass
class Demonstrations:
    """A planner's decisions, one row per env step.

    Attributes:
        obs: The observations, one array per key of the env's Dict space.
        masks: The env's action masks (bool, ``(steps, actions)``).
        actions: The planner's actions.
        returns: The scaled return to go of each step.
        makespans: The makespan of each episode (s), for the record.
    """

    obs: dict[str, np.ndarray]
    masks: np.ndarray
    actions: np.ndarray
    returns: np.ndarray
    makespans: np.ndarray

    def __len__(self) -> int:
        return len(self.actions)

    @classmethod
    def concatenate(cls, parts: Sequence[Demonstrations]) -> Demonstrations:
        """The rows of ``parts`` in order."""
        return cls(
            obs={k: np.concatenate([p.obs[k] for p in parts]) for k in parts[0].obs},
            masks=np.concatenate([p.masks for p in parts]),
            actions=np.concatenate([p.actions for p in parts]),
            returns=np.concatenate([p.returns for p in parts]),
            makespans=np.concatenate([p.makespans for p in parts]),
        )


def _play(
    env_id: str, env_kwargs: dict[str, Any], expert: str, jobs: Sequence[tuple[int, int]], reward_scale: float
) -> Demonstrations:
    """Play ``expert`` on each (reset seed, N) of ``jobs`` in one env."""
    import gymnasium as gym

    import dual_retrieval_env  # noqa: F401 - registers the ids in a fresh worker
    from baselines import make_policy

    env = gym.make(env_id, **env_kwargs)
    policy = make_policy(expert)
    obs_rows: list[dict[str, np.ndarray]] = []
    masks, actions, returns, makespans = [], [], [], []
    try:
        for seed, n in jobs:
            env.unwrapped.n_objects = n
            obs, info = env.reset(seed=seed)
            policy.reset(seed=seed)
            rows: list[tuple[dict[str, np.ndarray], np.ndarray, int]] = []
            rewards: list[float] = []
            done = False
            while not done:
                mask = np.asarray(env.unwrapped.action_masks(), dtype=bool)
                action = int(policy(obs, info))
                if not mask[action]:  # a planner does not do this on a solvable scene: drop the episode
                    break
                rows.append(({k: np.asarray(v) for k, v in obs.items()}, mask, action))
                obs, reward, terminated, truncated, info = env.step(action)
                rewards.append(float(reward) * reward_scale)
                done = terminated or truncated
            if not done or not info.get("success", terminated):
                continue  # only whole, solved episodes: their returns are the expert's makespans
            for row in rows:
                obs_rows.append(row[0])
                masks.append(row[1])
                actions.append(row[2])
            returns.extend(np.cumsum(rewards[::-1])[::-1].tolist())
            makespans.append(float(info.get("makespan", np.nan)))
    finally:
        env.close()
    keys = list(env.observation_space.spaces) if obs_rows else []
    return Demonstrations(
        obs={k: np.stack([row[k] for row in obs_rows]) for k in keys},
        masks=np.asarray(masks, dtype=bool),
        actions=np.asarray(actions, dtype=np.int64),
        returns=np.asarray(returns, dtype=np.float32),
        makespans=np.asarray(makespans, dtype=np.float64),
    )


def collect_demonstrations(
    env_id: str,
    env_kwargs: dict[str, Any],
    episodes: int,
    n_range: tuple[int, int],
    expert: str = "makespan",
    reward_scale: float = 1.0,
    workers: int = 1,
    seed: int = 0,
) -> Demonstrations:
    """The expert's decisions on ``episodes`` scenes (module docs).

    Args:
        env_id: The env to play (``gym.make`` id).
        env_kwargs: Its ``gym.make`` arguments; ``max_objects`` must hold ``n_range[1]``.
        episodes: Scenes to play.
        n_range: ``(low, high)``: each scene's N is drawn uniformly from it.
        expert: A built-in policy name (:func:`baselines.make_policy`).
        reward_scale: The factor on the returns (the training envs').
        workers: Processes (forkserver, so no PyBullet client is forked).
        seed: Seeds the draws of N; the scenes are reset seeds ``DEMO_SEED + k``.

    Raises:
        ValueError: For a non-positive ``episodes`` or ``workers`` or a bad range.
    """
    low, high = n_range
    if episodes < 1 or workers < 1 or not 2 <= low <= high:
        raise ValueError(f"need episodes >= 1, workers >= 1 and 2 <= low <= high, got {episodes}, {workers}, {n_range}")
    ns = np.random.default_rng([seed, DEMO_SEED]).integers(low, high + 1, size=episodes)
    jobs = [(DEMO_SEED + k, int(n)) for k, n in enumerate(ns)]
    chunks = [jobs[i::workers] for i in range(workers)]
    if workers == 1:
        parts = [_play(env_id, env_kwargs, expert, jobs, reward_scale)]
    else:
        context = multiprocessing.get_context("forkserver")
        with ProcessPoolExecutor(workers, mp_context=context) as pool:
            futures = [pool.submit(_play, env_id, env_kwargs, expert, c, reward_scale) for c in chunks if c]
            parts = [f.result() for f in futures]
    return Demonstrations.concatenate([p for p in parts if len(p)])


def pretrain(
    model: Any,
    demos: Demonstrations,
    epochs: int = 10,
    batch_size: int = 256,
    learning_rate: float = 1e-3,
    value_coef: float = 0.5,
    seed: int = 0,
) -> dict[str, float]:
    """Fit ``model.policy`` to the demonstrations (module docs); returns the last epoch's figures.

    Args:
        model: A MaskablePPO model (its policy is trained in place).
        demos: From :func:`collect_demonstrations`.
        epochs: Passes over the demonstrations.
        batch_size: Rows per minibatch.
        learning_rate: Adam's step size (a fresh optimiser; PPO's own is left as it was).
        value_coef: Weight of the value loss.
        seed: Seeds the minibatch order.

    Returns:
        ``loss``, ``accuracy`` (the argmax of the masked policy is the expert's action)
        and ``value_mse`` of the last epoch, and ``samples``.
    """
    import torch

    policy = model.policy
    policy.set_training_mode(True)
    optimiser = torch.optim.Adam(policy.parameters(), lr=learning_rate)
    rng = np.random.default_rng(seed)
    n = len(demos)
    figures: dict[str, float] = {"samples": float(n)}
    for _ in range(epochs):
        order = rng.permutation(n)
        totals = np.zeros(3)
        for start in range(0, n, batch_size):
            rows = order[start : start + batch_size]
            obs = {k: torch.as_tensor(v[rows]) for k, v in demos.obs.items()}
            actions = torch.as_tensor(demos.actions[rows])
            masks = demos.masks[rows]
            returns = torch.as_tensor(demos.returns[rows])
            values, log_prob, _ = policy.evaluate_actions(obs, actions, action_masks=masks)
            value_mse = torch.mean((values.flatten() - returns) ** 2)
            loss = -log_prob.mean() + value_coef * value_mse
            optimiser.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(policy.parameters(), 0.5)
            optimiser.step()
            with torch.no_grad():
                logits = policy.get_distribution(obs, action_masks=masks).distribution.logits
                hits = (logits.argmax(dim=1) == actions).float().sum()
            totals += (loss.item() * len(rows), hits.item(), value_mse.item() * len(rows))
        figures.update(loss=totals[0] / n, accuracy=totals[1] / n, value_mse=totals[2] / n)
    policy.set_training_mode(False)
    return figures

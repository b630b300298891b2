"""The training callbacks: episode metrics, a wall-time stop, held-out evaluation, checkpoints.

Imported only once the rl extra is known to be there (they subclass SB3 classes).
"""

from __future__ import annotations

import time
from collections import deque
from pathlib import Path

import numpy as np
from sb3_contrib.common.maskable.callbacks import MaskableEvalCallback
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback

from agents.config import TrainConfig

__all__ = ["EpisodeMetricsCallback", "HeldOutEvalCallback", "WallTimeCallback", "make_callbacks"]


class WallTimeCallback(BaseCallback):
    """Stops training after ``max_wall_time`` seconds (checked every step)."""

    def __init__(self, max_wall_time: float) -> None:
        super().__init__()
        self.max_wall_time = float(max_wall_time)

    def _on_training_start(self) -> None:
        self.deadline = time.perf_counter() + self.max_wall_time

    def _on_step(self) -> bool:
        return time.perf_counter() < self.deadline


class EpisodeMetricsCallback(BaseCallback):
    """Logs the env's episode metrics (makespan, turn-taking, success) of training episodes."""

    def __init__(self) -> None:
        super().__init__()
        self.buffers = {k: deque(maxlen=100) for k in ("makespan", "turn_taking_rate", "success", "relocated")}

    def _on_step(self) -> bool:
        for info in self.locals.get("infos", ()):
            m = info.get("metrics")
            if m is not None:
                for k, buf in self.buffers.items():
                    buf.append(float(m[k]))
        return True

    def _on_rollout_end(self) -> None:
        for k, buf in self.buffers.items():
            if buf:
                self.logger.record(f"rollout/{k}", float(np.mean(buf)))


class HeldOutEvalCallback(MaskableEvalCallback):
    """MaskableEvalCallback on the same held-out scenes at every evaluation.

    With the makespan reward, also logs ``eval/makespan`` (minus the mean reward).
    """

    def __init__(self, *args, reward: str = "makespan", **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.reward = reward

    def _on_step(self) -> bool:
        due = self.eval_freq > 0 and self.n_calls % self.eval_freq == 0
        if due:
            self.eval_env.env_method("rewind")
        keep_going = super()._on_step()
        if due and self.reward == "makespan":
            self.logger.record("eval/makespan", -float(self.last_mean_reward))
        return keep_going


def make_callbacks(config: TrainConfig, out: Path, eval_env) -> list[BaseCallback]:
    """The callbacks of a run: metrics always; wall time, checkpoints, evaluation as configured."""
    n_envs = config.n_envs
    cbs: list[BaseCallback] = [EpisodeMetricsCallback()]
    if config.max_wall_time is not None:
        cbs.append(WallTimeCallback(config.max_wall_time))
    if config.checkpoint_freq > 0:
        cbs.append(
            CheckpointCallback(max(config.checkpoint_freq // n_envs, 1), str(out / "checkpoints"), name_prefix="model")
        )
    if config.eval_freq > 0 and config.eval_episodes > 0:
        cbs.append(
            HeldOutEvalCallback(
                eval_env,
                n_eval_episodes=config.eval_episodes,
                eval_freq=max(config.eval_freq // n_envs, 1),
                best_model_save_path=str(out),
                log_path=str(out / "eval"),
                deterministic=True,
                verbose=0,
                reward=config.reward,
            )
        )
    return cbs

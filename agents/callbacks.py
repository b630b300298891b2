"""The training callbacks: episode metrics, a wall-time stop, the curriculum, held-out evaluation, checkpoints.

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

__all__ = [
    "CurriculumCallback",
    "EpisodeMetricsCallback",
    "HeldOutEvalCallback",
    "WallTimeCallback",
    "make_callbacks",
]


class WallTimeCallback(BaseCallback):
    """Stops training after ``max_wall_time`` seconds (checked every step)."""

    def __init__(self, max_wall_time: float) -> None:
        super().__init__()
        self.max_wall_time = float(max_wall_time)

    def _on_training_start(self) -> None:
        self.deadline = time.perf_counter() + self.max_wall_time

    def _on_step(self) -> bool:
        return time.perf_counter() < self.deadline


class CurriculumCallback(BaseCallback):
    """Tells the training envs' :class:`~agents.envs.ObjectCountCurriculum` the progress, before each rollout.

    Args:
        timesteps: The run's total steps (progress = ``num_timesteps / timesteps``).
    """

    def __init__(self, timesteps: int) -> None:
        super().__init__()
        self.timesteps = int(timesteps)

    def _progress(self) -> None:
        self.training_env.env_method("set_progress", self.num_timesteps / self.timesteps)

    def _on_training_start(self) -> None:
        self._progress()

    def _on_rollout_start(self) -> None:
        self._progress()

    def _on_step(self) -> bool:
        return True


class EpisodeMetricsCallback(BaseCallback):
    """Logs the env's episode metrics (makespan, turn-taking, success, N) of training episodes."""

    KEYS = ("makespan", "turn_taking_rate", "success", "relocated")

    def __init__(self) -> None:
        super().__init__()
        self.buffers = {k: deque(maxlen=100) for k in (*self.KEYS, "n_objects")}

    def _on_step(self) -> bool:
        for info in self.locals.get("infos", ()):
            m = info.get("metrics")
            if m is not None:
                for k in self.KEYS:
                    self.buffers[k].append(float(m[k]))
                if info.get("scene") is not None:
                    self.buffers["n_objects"].append(float(info["scene"].n_objects))
        return True

    def _on_rollout_end(self) -> None:
        for k, buf in self.buffers.items():
            if buf:
                self.logger.record(f"rollout/{k}", float(np.mean(buf)))


class HeldOutEvalCallback(MaskableEvalCallback):
    """MaskableEvalCallback on the same held-out scenes at every evaluation.

    With the makespan reward, also logs ``eval/makespan`` (minus the mean reward).
    ``history`` (the arrays of an earlier ``evaluations.npz``, as lists) continues the
    log of a resumed run, and its best mean reward is the one to beat. ``evaluate_first``
    also evaluates before the first step (the model a warm start gave).
    """

    def __init__(
        self,
        *args,
        reward: str = "makespan",
        history: dict[str, list] | None = None,
        evaluate_first: bool = False,
        **kwargs,
    ) -> None:
        super().__init__(*args, **kwargs)
        self.reward = reward
        self.evaluate_first = evaluate_first
        if history and history.get("timesteps"):
            self.evaluations_timesteps = list(history["timesteps"])
            self.evaluations_results = list(history["results"])
            self.evaluations_length = list(history["ep_lengths"])
            self.evaluations_successes = list(history.get("successes", []))
            self.best_mean_reward = float(max(np.mean(r) for r in self.evaluations_results))

    def _on_training_start(self) -> None:
        if self.evaluate_first:  # the starting point of the curve, e.g. the imitated planner's level
            self._on_step()

    def _on_step(self) -> bool:
        due = self.eval_freq > 0 and self.n_calls % self.eval_freq == 0
        if due:
            self.eval_env.env_method("rewind")
        keep_going = super()._on_step()
        if due and self.reward == "makespan":
            self.logger.record("eval/makespan", -float(self.last_mean_reward))
        return keep_going


def make_callbacks(
    config: TrainConfig,
    out: Path,
    eval_env,
    history: dict[str, list] | None = None,
    evaluate_first: bool = False,
) -> list[BaseCallback]:
    """The callbacks of a run: metrics always; wall time, curriculum, checkpoints, evaluation as configured.

    Args:
        config: The run's options.
        out: The output directory.
        eval_env: The held-out evaluation's vector env.
        history: The evaluations of the run this one resumes (:func:`agents.trainer.eval_history`).
        evaluate_first: Evaluate once before training too.
    """
    n_envs = config.n_envs
    cbs: list[BaseCallback] = [EpisodeMetricsCallback()]
    if config.max_wall_time is not None:
        cbs.append(WallTimeCallback(config.max_wall_time))
    if config.curriculum is not None:
        cbs.append(CurriculumCallback(config.timesteps))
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
                history=history,
                evaluate_first=evaluate_first,
            )
        )
    return cbs

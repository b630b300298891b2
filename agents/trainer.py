"""Training a learned allocator: MaskablePPO (sb3-contrib) on ``DualRetrieval-v0``.

The options are a :class:`~agents.config.TrainConfig`, the callbacks live in
:mod:`agents.callbacks`, the command line in :mod:`agents.train`.

Design choices (kept deliberately simple):

* **Algorithm.** ``MaskablePPO`` with ``MultiInputPolicy``: the env's Dict of float32
  Boxes is flattened and concatenated by SB3's ``CombinedExtractor``, then a
  separate policy and value MLP (``net_arch``, default ``[128, 128]``, tanh) maps it
  to the ``Discrete(max_objects * num_robots)`` logits. Invalid (object, robot)
  pairs are masked out of the distribution with the env's own ``action_masks()``,
  which MaskablePPO reaches through ``VecEnv.env_method("action_masks")`` (works
  for ``SubprocVecEnv`` workers too), so the agent never plays an invalid action
  and the env's invalid-action penalty never occurs.
* **Objective.** The env's default ``reward="makespan"`` gives minus the makespan
  increment of each task, so the undiscounted return is minus the episode's
  makespan. We train with ``gamma = 1`` (episodes are short: a handful of tasks,
  truncated at ``dual_retrieval_env.MAX_EPISODE_STEPS`` = 160 steps at most), so the
  agent optimises the makespan itself,
  not a discounted proxy. The only shaping is a constant scale:
  rewards are multiplied by ``reward_scale`` (default 0.1, i.e. measured in units
  of 10 s), which brings typical returns to about -1..-3 for the value function.
  No VecNormalize: the observation is used as is (it is already in metres and
  0/1 flags), so a saved ``model.zip`` needs no extra statistics and a model
  trained with ``motion="geometric"`` can be evaluated with ``motion="planned"`` (same
  spaces). The Monitor sits inside the scaling, so TensorBoard's
  ``rollout/ep_rew_mean`` is minus the makespan in seconds.
* **Held-out evaluation.** ``MaskableEvalCallback`` every ``eval_freq`` steps on the
  same ``eval_episodes`` scenes each time (reset seeds 10_000, 10_001, ...; the
  training envs are seeded ``seed, seed + 1, ...`` once and then continue their own
  streams), deterministic actions, unscaled reward: ``eval/makespan`` and
  ``eval/success_rate`` in TensorBoard; the best model is ``out/best_model.zip``.
* **Parallelism.** ``n_envs`` envs in ``SubprocVecEnv`` workers (SB3's default
  ``forkserver`` start method on Linux, so no PyBullet client is ever forked; a
  script calling :func:`train` needs the usual ``if __name__ == "__main__":``
  guard), or, with ``envs_per_worker = K > 1``, K envs per worker process in
  :class:`agents.batched.BatchedVecEnv` (the batched vector env's workers, also
  ``forkserver``: one round trip per worker per step, scenes prefetched while idle).
  Torch runs single-threaded in the learner; the cores go to the envs.
  ``max_wall_time`` stops a run after a wall-clock budget (the model is saved).

Outputs under ``out``: ``model.zip`` (final), ``best_model.zip``,
``checkpoints/model_<steps>_steps.zip``, ``eval/evaluations.npz``, ``tb/``
(TensorBoard) and ``config.json`` (arguments, versions, wall time, steps/s).
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import platform
import time
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym

from agents.config import EVAL_SEED, TrainConfig
from agents.envs import make_env_fn
from agents.extra import require_rl

__all__ = ["train"]


def _progress_available() -> bool:
    return all(importlib.util.find_spec(m) is not None for m in ("tqdm", "rich"))


def train(config: TrainConfig | None = None, /, **options: Any) -> Path:
    """Train a masked allocator and save it; see the module docstring for the choices.

    Args:
        config: The run's options (default: :class:`~agents.config.TrainConfig`'s).
        **options: :class:`~agents.config.TrainConfig` fields overriding ``config``'s,
            e.g. ``train(n_objects=12, timesteps=200_000, out="runs/x")``.

    Returns:
        The path of the final model, ``out/model.zip``.

    Raises:
        MissingExtraError: Without torch / stable-baselines3 / sb3-contrib.
        ValueError: For bad arguments (also the env's own argument checks).
        TypeError: For an option that is not a :class:`~agents.config.TrainConfig` field.
    """
    require_rl("training")
    config = dataclasses.replace(config or TrainConfig(), **options)
    config.validate()

    import torch
    from sb3_contrib import MaskablePPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.callbacks import make_callbacks

    out = Path(config.out)
    kwargs = config.make_kwargs()
    # The eval env is built first, in this process: bad env arguments fail before any worker starts.
    eval_seeds = range(EVAL_SEED, EVAL_SEED + max(config.eval_episodes, 1))
    eval_env = DummyVecEnv([make_env_fn(kwargs, 1.0, seeds=eval_seeds)])
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        eval_env.close()
        raise ValueError(f"cannot write to {out}: {e.strerror or e}") from None
    fns = [make_env_fn(kwargs, config.reward_scale) for _ in range(config.n_envs)]
    venv = _vec_env(config, fns)
    torch.set_num_threads(1)  # small MLP, and the env workers want the other cores
    progress_bar = config.progress_bar
    if progress_bar and not _progress_available():
        warnings.warn("progress bar disabled: it needs tqdm and rich (pip install rich)", stacklevel=2)
        progress_bar = False
    record = _record(config, kwargs)
    hp = record["hyperparameters"]
    net_arch = list(config.net_arch)
    model = MaskablePPO(
        "MultiInputPolicy",
        venv,
        learning_rate=config.learning_rate,
        n_steps=config.n_steps,
        batch_size=hp["batch_size"],
        n_epochs=config.n_epochs,
        gamma=config.gamma,
        gae_lambda=config.gae_lambda,
        ent_coef=config.ent_coef,
        policy_kwargs=dict(net_arch=dict(pi=net_arch, vf=net_arch)),
        tensorboard_log=str(out / "tb"),
        seed=config.seed,
        device="cpu",
        verbose=config.verbose,
    )
    callbacks = make_callbacks(config, out, eval_env)
    start = time.perf_counter()
    try:
        with warnings.catch_warnings():  # SB3 warns that the eval env is a DummyVecEnv, which is on purpose
            warnings.filterwarnings("ignore", message="Training and eval env are not of the same type")
            model.learn(config.timesteps, callback=callbacks, tb_log_name="maskable_ppo", progress_bar=progress_bar)
    finally:  # also on Ctrl-C: keep what was learnt
        wall = time.perf_counter() - start
        model.save(out / "model.zip")
        record.update(
            trained_timesteps=int(model.num_timesteps),
            wall_time_s=round(wall, 1),
            steps_per_s=round(model.num_timesteps / wall, 1) if wall > 0 else None,
        )
        (out / "config.json").write_text(json.dumps(record, indent=2) + "\n")
        venv.close()
        eval_env.close()
    return out / "model.zip"


def _vec_env(config: TrainConfig, fns: list):
    """The training envs: ``SubprocVecEnv``, ``DummyVecEnv`` or K per worker (``BatchedVecEnv``)."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    if config.vec_kind == "batched":
        from agents.batched import BatchedVecEnv

        return BatchedVecEnv(fns, workers=config.n_envs // config.envs_per_worker)
    return SubprocVecEnv(fns) if config.vec_kind == "subproc" else DummyVecEnv(fns)


def _record(config: TrainConfig, kwargs: dict[str, Any]) -> dict[str, Any]:
    """What ``config.json`` says about the run before it starts."""
    return {
        "algo": config.algo,
        "env_id": "DualRetrieval-v0",
        "env_kwargs": kwargs,
        "seed": config.seed,
        "timesteps": config.timesteps,
        "n_envs": config.n_envs,
        "vec_env": config.vec_kind,
        "envs_per_worker": config.envs_per_worker if config.vec_kind == "batched" else 1,
        "reward_scale": config.reward_scale,
        "max_wall_time": config.max_wall_time,
        "eval_freq": config.eval_freq,
        "eval_episodes": config.eval_episodes,
        "eval_seeds_start": EVAL_SEED,
        "hyperparameters": config.hyperparameters(),
        "versions": _versions(),
    }


def _versions() -> dict[str, str]:
    import sb3_contrib
    import stable_baselines3
    import torch

    return {
        "python": platform.python_version(),
        "torch": torch.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "sb3_contrib": sb3_contrib.__version__,
        "gymnasium": gym.__version__,
    }

"""Training a learned allocator: MaskablePPO (sb3-contrib) on ``DualRetrieval-v0`` or ``-v1``.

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
  and the env's invalid-action penalty never occurs. ``policy="set"`` replaces the
  flat network by the set encoder of :mod:`agents.set_encoder`: one logit per
  (object, robot) pair from the object's token, for any N up to ``max_objects``.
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
  ``rollout/ep_rew_mean`` is minus the makespan in seconds. On ``DualRetrieval-v1``
  the increments are those of the asynchronous schedule.
* **Curriculum.** With ``curriculum=(low, high)`` each training episode draws its N
  (:class:`agents.envs.ObjectCountCurriculum`), the range widening with progress
  (:class:`agents.callbacks.CurriculumCallback`); the evaluation stays at ``n_objects``.
* **Held-out evaluation.** ``MaskableEvalCallback`` every ``eval_freq`` steps on the
  same ``eval_episodes`` scenes each time (reset seeds 10_000, 10_001, ...; the
  training envs are seeded ``seed, seed + 1, ...`` once and then continue their own
  streams), deterministic actions, unscaled reward: ``eval/makespan`` and
  ``eval/success_rate`` in TensorBoard; the best model is ``out/best_model.zip``.
* **Parallelism.** ``n_envs`` envs in ``SubprocVecEnv`` workers (SB3's default
  ``forkserver`` start method on Linux, so no PyBullet client is ever forked; a
  script calling :func:`train` needs the usual ``if __name__ == "__main__":``
  guard), or, with K = ``per_worker`` > 1, K envs per worker process in
  :class:`agents.batched.BatchedVecEnv` (the batched vector env's workers, also
  ``forkserver``: one round trip per worker per step, scenes prefetched while idle).
  By default 8 envs share the cores: on 2 cores, 2 workers of 4.
  Torch runs single-threaded in the learner; the cores go to the envs.
  ``max_wall_time`` stops a run after a wall-clock budget (the model is saved), and
  ``resume`` continues it from its latest model or checkpoint (:func:`latest_model`),
  the evaluation log included, up to ``timesteps`` in total.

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

__all__ = ["eval_history", "latest_model", "train"]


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
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.callbacks import make_callbacks

    out = Path(config.out)
    kwargs = config.make_kwargs()
    # The eval env is built first, in this process: bad env arguments fail before any worker starts.
    eval_seeds = range(EVAL_SEED, EVAL_SEED + max(config.eval_episodes, 1))
    eval_env = DummyVecEnv([make_env_fn(kwargs, 1.0, seeds=eval_seeds, env_id=config.env_id)])
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        eval_env.close()
        raise ValueError(f"cannot write to {out}: {e.strerror or e}") from None
    resumed = latest_model(out) if config.resume else None
    done = resumed[1] if resumed else 0
    train_kwargs = config.make_kwargs(training=True)
    scale, env_id = config.reward_scale, config.env_id
    fns = [
        make_env_fn(train_kwargs, scale, env_id=env_id, curriculum=config.curriculum_kwargs(i, done))
        for i in range(config.n_envs)
    ]
    venv = _vec_env(config, fns)
    torch.set_num_threads(1)  # small networks, and the env workers want the other cores
    progress_bar = config.progress_bar
    if progress_bar and not _progress_available():
        warnings.warn("progress bar disabled: it needs tqdm and rich (pip install rich)", stacklevel=2)
        progress_bar = False
    record = _record(config, kwargs, train_kwargs)
    model = _load_model(resumed[0], config, venv, out) if resumed else _new_model(config, venv, out, record)
    record.update(parameters=sum(p.numel() for p in model.policy.parameters()))
    if resumed:
        record.update(resumed_from=str(resumed[0]), resumed_timesteps=done)
    elif config.imitate is not None:
        record["imitation"] = _imitate(config, model, train_kwargs)
        model.save(out / "imitation_model.zip")
    history = eval_history(out, done) if resumed else None
    warm = config.imitate is not None and not resumed
    callbacks = make_callbacks(config, out, eval_env, history, evaluate_first=warm)
    start = time.perf_counter()
    try:
        with warnings.catch_warnings():  # SB3 warns that the eval env is a DummyVecEnv, which is on purpose
            warnings.filterwarnings("ignore", message="Training and eval env are not of the same type")
            if config.timesteps > model.num_timesteps:
                model.learn(
                    config.timesteps - model.num_timesteps,
                    callback=callbacks,
                    tb_log_name="maskable_ppo",
                    progress_bar=progress_bar,
                    reset_num_timesteps=not resumed,
                )
    finally:  # also on Ctrl-C: keep what was learnt
        wall = time.perf_counter() - start
        model.save(out / "model.zip")
        steps = int(model.num_timesteps) - done
        record.update(
            trained_timesteps=int(model.num_timesteps),
            wall_time_s=round(wall, 1),
            steps_per_s=round(steps / wall, 1) if wall > 0 and steps > 0 else None,
        )
        (out / "config.json").write_text(json.dumps(record, indent=2) + "\n")
        venv.close()
        eval_env.close()
    return out / "model.zip"


def _imitate(config: TrainConfig, model, train_kwargs: dict[str, Any]) -> dict[str, Any]:
    """Behaviour cloning of ``config.imitate`` into ``model`` (:mod:`agents.imitation`); what it did."""
    from agents.imitation import collect_demonstrations, pretrain

    start = time.perf_counter()
    n_range = config.curriculum or (config.n_objects, config.n_objects)
    demos = collect_demonstrations(
        config.env_id,
        train_kwargs,
        config.imitate_episodes,
        n_range,
        expert=config.imitate,
        reward_scale=config.reward_scale,
        workers=max(config.n_envs // config.per_worker, 1),
        seed=config.seed,
    )
    collected = time.perf_counter() - start
    figures = pretrain(model, demos, epochs=config.imitate_epochs, seed=config.seed)
    return dict(
        expert=config.imitate,
        episodes=config.imitate_episodes,
        epochs=config.imitate_epochs,
        expert_makespan=round(float(demos.makespans.mean()), 4),
        **{k: round(v, 4) for k, v in figures.items()},
        collect_s=round(collected, 1),
        fit_s=round(time.perf_counter() - start - collected, 1),
    )


def _new_model(config: TrainConfig, venv, out: Path, record: dict[str, Any]):
    """A fresh MaskablePPO of ``config``'s policy and hyperparameters on ``venv``."""
    from sb3_contrib import MaskablePPO

    hp = record["hyperparameters"]
    net_arch = list(config.net_arch)
    policy: Any = "MultiInputPolicy"
    policy_kwargs: dict[str, Any] = dict(net_arch=dict(pi=net_arch, vf=net_arch))
    if config.policy == "set":
        from agents.set_encoder import SetAllocatorPolicy

        policy = SetAllocatorPolicy
        policy_kwargs["features_extractor_kwargs"] = dict(
            d_model=config.d_model, n_heads=config.n_heads, n_layers=config.n_layers
        )
    return MaskablePPO(
        policy,
        venv,
        learning_rate=config.learning_rate,
        n_steps=config.n_steps,
        batch_size=hp["batch_size"],
        n_epochs=config.n_epochs,
        gamma=config.gamma,
        gae_lambda=config.gae_lambda,
        ent_coef=config.ent_coef,
        policy_kwargs=policy_kwargs,
        tensorboard_log=str(out / "tb"),
        seed=config.seed,
        device="cpu",
        verbose=config.verbose,
    )


def _load_model(path: Path, config: TrainConfig, venv, out: Path):
    """The model at ``path`` on ``venv``, to train on (its own hyperparameters; fresh seeds)."""
    from sb3_contrib import MaskablePPO

    model = MaskablePPO.load(path, env=venv, device="cpu", tensorboard_log=str(out / "tb"), verbose=config.verbose)
    model.set_random_seed(config.seed + int(model.num_timesteps))  # other scenes than before the stop
    return model


def latest_model(out: Path) -> tuple[Path, int] | None:
    """The model a resumed run continues from: the one of ``out`` with the most steps, and its steps.

    The candidates are ``out/model.zip`` (its steps from ``config.json``) and the
    checkpoints ``out/checkpoints/model_<steps>_steps.zip``; None when there is none.
    """
    found: list[tuple[int, Path]] = []
    for path in (out / "checkpoints").glob("model_*_steps.zip"):
        steps = path.stem.removeprefix("model_").removesuffix("_steps")
        if steps.isdigit():
            found.append((int(steps), path))
    record = out / "config.json"
    if (out / "model.zip").is_file() and record.is_file():
        steps = json.loads(record.read_text()).get("trained_timesteps")
        if isinstance(steps, int):
            found.append((steps, out / "model.zip"))
    if not found:
        return None
    steps, path = max(found)
    return path, steps


def eval_history(out: Path, up_to: int) -> dict[str, list] | None:
    """The held-out evaluations of ``out/eval/evaluations.npz`` made at ``up_to`` steps or before."""
    import numpy as np

    path = out / "eval" / "evaluations.npz"
    if not path.is_file():
        return None
    with np.load(path) as data:
        keep = [i for i, t in enumerate(data["timesteps"]) if t <= up_to]
        return {k: [data[k][i] for i in keep] for k in data.files}


def _vec_env(config: TrainConfig, fns: list):
    """The training envs: ``SubprocVecEnv``, ``DummyVecEnv`` or K per worker (``BatchedVecEnv``)."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    if config.vec_kind == "batched":
        from agents.batched import BatchedVecEnv

        return BatchedVecEnv(fns, workers=config.n_envs // config.per_worker)
    return SubprocVecEnv(fns) if config.vec_kind == "subproc" else DummyVecEnv(fns)


def _record(config: TrainConfig, kwargs: dict[str, Any], train_kwargs: dict[str, Any]) -> dict[str, Any]:
    """What ``config.json`` says about the run before it starts."""
    return {
        "algo": config.algo,
        "policy": config.policy,
        "env_id": config.env_id,
        "env_kwargs": kwargs,
        "train_env_kwargs": train_kwargs,
        "curriculum": list(config.curriculum) if config.curriculum else None,
        "curriculum_ramp": config.curriculum_ramp if config.curriculum else None,
        "seed": config.seed,
        "timesteps": config.timesteps,
        "n_envs": config.n_envs,
        "vec_env": config.vec_kind,
        "envs_per_worker": config.per_worker if config.vec_kind == "batched" else 1,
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

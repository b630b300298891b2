"""Training a learned allocator: MaskablePPO (sb3-contrib) on ``DualRetrieval-v0``.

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
  trained with ``motion="tgraph"`` can be evaluated with ``motion="planned"`` (same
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
  guard). Torch runs single-threaded in the learner; the cores go to the envs.
  ``max_wall_time`` stops a run after a wall-clock budget (the model is saved).

Outputs under ``out``: ``model.zip`` (final), ``best_model.zip``,
``checkpoints/model_<steps>_steps.zip``, ``eval/evaluations.npz``, ``tb/``
(TensorBoard) and ``config.json`` (arguments, versions, wall time, steps/s).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import platform
import sys
import time
import warnings
from collections import deque
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from agents import ALGOS
from agents.envs import AllocatorWrapper, SeedCycle, make_env_fn  # noqa: F401 - re-exported
from agents.extra import MissingExtraError, require_rl
from dual_retrieval_env.checks import int_at_least
from dual_retrieval_env.env import MOTIONS

#: First reset seed of the held-out evaluation scenes used during training.
EVAL_SEED = 10_000
PROG = "dual-retrieval train"


# -- callbacks (defined lazily: they subclass SB3 classes) -----------------------------
def _callbacks(  # noqa: C901 - three small callback classes defined in one place
    out: Path, eval_env, eval_freq: int, eval_episodes: int, checkpoint_freq: int, n_envs: int, reward: str,
    max_wall_time: float | None = None,
):
    from sb3_contrib.common.maskable.callbacks import MaskableEvalCallback
    from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback

    class WallTimeCallback(BaseCallback):
        """Stops training after ``max_wall_time`` seconds (checked every step)."""

        def _on_training_start(self) -> None:
            self.deadline = time.perf_counter() + float(max_wall_time)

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
        """MaskableEvalCallback on the same held-out scenes at every evaluation."""

        def _on_step(self) -> bool:
            due = self.eval_freq > 0 and self.n_calls % self.eval_freq == 0
            if due:
                self.eval_env.env_method("rewind")
            keep_going = super()._on_step()
            if due and reward == "makespan":
                self.logger.record("eval/makespan", -float(self.last_mean_reward))
            return keep_going

    cbs = [EpisodeMetricsCallback()]
    if max_wall_time is not None:
        cbs.append(WallTimeCallback())
    if checkpoint_freq > 0:
        cbs.append(CheckpointCallback(max(checkpoint_freq // n_envs, 1), str(out / "checkpoints"), name_prefix="model"))
    if eval_freq > 0 and eval_episodes > 0:
        cbs.append(
            HeldOutEvalCallback(
                eval_env,
                n_eval_episodes=eval_episodes,
                eval_freq=max(eval_freq // n_envs, 1),
                best_model_save_path=str(out),
                log_path=str(out / "eval"),
                deterministic=True,
                verbose=0,
            )
        )
    return cbs


def _progress_available() -> bool:
    return all(importlib.util.find_spec(m) is not None for m in ("tqdm", "rich"))


# -- training ----------------------------------------------------------------------------
def train(
    algo: str = "maskable-ppo",
    n_objects: int = 12,
    timesteps: int = 200_000,
    n_envs: int = 2,
    motion: str = "tgraph",
    seed: int = 0,
    out: str | Path = "runs/x",
    eval_freq: int = 10_000,
    eval_episodes: int = 20,
    checkpoint_freq: int = 50_000,
    max_objects: int | None = None,
    reward: str = "makespan",
    reward_scale: float = 0.1,
    net_arch: Sequence[int] = (128, 128),
    learning_rate: float = 3e-4,
    n_steps: int = 256,
    batch_size: int = 128,
    n_epochs: int = 10,
    gamma: float = 1.0,
    gae_lambda: float = 0.95,
    ent_coef: float = 0.01,
    vec_env: str = "auto",
    progress_bar: bool = True,
    verbose: int = 0,
    env_kwargs: dict[str, Any] | None = None,
    max_wall_time: float | None = None,
) -> Path:
    """Train a masked allocator and save it; see the module docstring for the choices.

    Args:
        algo: One of :data:`ALGOS`.
        n_objects: Objects per scene (N).
        timesteps: Environment steps (tasks) to train for, summed over envs.
        n_envs: Parallel training envs.
        motion: ``"tgraph"`` (fast, geometry-only) or ``"planned"`` (PyBullet).
        seed: Seed of the model and of the training envs (``seed + i`` for env i).
        out: Output directory (created).
        eval_freq: Held-out evaluation every this many steps (0 disables).
        eval_episodes: Held-out scenes per evaluation (seeds 10_000...).
        checkpoint_freq: Checkpoint every this many steps (0 disables).
        max_objects: Object slots of the env (default ``n_objects``).
        reward: The env's reward mode, ``"makespan"`` or ``"turn_taking"``.
        reward_scale: Factor on training rewards (not on evaluation rewards).
        net_arch: Hidden layer sizes of the policy and of the value MLP.
        learning_rate, n_steps, batch_size, n_epochs, gamma, gae_lambda, ent_coef:
            MaskablePPO hyperparameters (``n_steps`` per env per rollout).
        vec_env: ``"subproc"``, ``"dummy"`` or ``"auto"`` (subproc when ``n_envs > 1``).
        progress_bar: SB3's progress bar (needs tqdm and rich; skipped with a
            warning when rich is missing).
        verbose: SB3 verbosity.
        env_kwargs: Extra ``gym.make`` arguments (e.g. ``speed``).
        max_wall_time: Stop (and save) after this many seconds even if fewer
            than ``timesteps`` steps were taken (None: no limit).

    Returns:
        The path of the final model, ``out/model.zip``.

    Raises:
        MissingExtraError: Without torch / stable-baselines3 / sb3-contrib.
        ValueError: For bad arguments (also the env's own argument checks).
    """
    require_rl("training")
    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {list(ALGOS)}, got {algo!r}")
    if motion not in MOTIONS:
        raise ValueError(f"motion must be one of {list(MOTIONS)}, got {motion!r}")
    for name, v, low in (("timesteps", timesteps, 1), ("n_envs", n_envs, 1), ("n_steps", n_steps, 2),
                         ("batch_size", batch_size, 2), ("n_epochs", n_epochs, 1), ("eval_freq", eval_freq, 0),
                         ("eval_episodes", eval_episodes, 0), ("checkpoint_freq", checkpoint_freq, 0)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low:
            raise ValueError(f"{name} must be an integer >= {low}, got {v!r}")
    if vec_env not in ("auto", "subproc", "dummy"):
        raise ValueError(f"vec_env must be 'auto', 'subproc' or 'dummy', got {vec_env!r}")
    if max_wall_time is not None and not max_wall_time > 0:
        raise ValueError(f"max_wall_time must be positive, got {max_wall_time!r}")
    if not reward_scale > 0:
        raise ValueError(f"reward_scale must be positive, got {reward_scale!r}")

    import torch
    from sb3_contrib import MaskablePPO
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    out = Path(out)
    kwargs = dict(env_kwargs or {}, n_objects=n_objects, motion=motion, reward=reward)
    if max_objects is not None:
        kwargs["max_objects"] = max_objects
    # The eval env is built first, in this process: bad env arguments fail before any worker starts.
    eval_env = DummyVecEnv([make_env_fn(kwargs, 1.0, seeds=range(EVAL_SEED, EVAL_SEED + max(eval_episodes, 1)))])
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        eval_env.close()
        raise ValueError(f"cannot write to {out}: {e.strerror or e}") from None
    fns = [make_env_fn(kwargs, reward_scale) for _ in range(n_envs)]
    use_subproc = vec_env == "subproc" or (vec_env == "auto" and n_envs > 1)
    venv = SubprocVecEnv(fns) if use_subproc else DummyVecEnv(fns)
    torch.set_num_threads(1)  # small MLP, and the env workers want the other cores
    if progress_bar and not _progress_available():
        warnings.warn("progress bar disabled: it needs tqdm and rich (pip install rich)", stacklevel=2)
        progress_bar = False
    config = {
        "algo": algo, "env_id": "DualRetrieval-v0", "env_kwargs": kwargs, "seed": seed, "timesteps": timesteps,
        "n_envs": n_envs, "vec_env": "subproc" if use_subproc else "dummy", "reward_scale": reward_scale,
        "max_wall_time": max_wall_time, "eval_freq": eval_freq, "eval_episodes": eval_episodes,
        "eval_seeds_start": EVAL_SEED,
        "hyperparameters": dict(net_arch=list(net_arch), learning_rate=learning_rate, n_steps=n_steps,
                                batch_size=min(batch_size, n_steps * n_envs), n_epochs=n_epochs, gamma=gamma,
                                gae_lambda=gae_lambda, ent_coef=ent_coef),
        "versions": _versions(),
    }
    hp = config["hyperparameters"]
    model = MaskablePPO(
        "MultiInputPolicy", venv, learning_rate=learning_rate, n_steps=n_steps, batch_size=hp["batch_size"],
        n_epochs=n_epochs, gamma=gamma, gae_lambda=gae_lambda, ent_coef=ent_coef,
        policy_kwargs=dict(net_arch=dict(pi=list(net_arch), vf=list(net_arch))),
        tensorboard_log=str(out / "tb"), seed=seed, device="cpu", verbose=verbose,
    )
    callbacks = _callbacks(out, eval_env, eval_freq, eval_episodes, checkpoint_freq, n_envs, reward, max_wall_time)
    start = time.perf_counter()
    try:
        with warnings.catch_warnings():  # SB3 warns that the eval env is a DummyVecEnv, which is on purpose
            warnings.filterwarnings("ignore", message="Training and eval env are not of the same type")
            model.learn(timesteps, callback=callbacks, tb_log_name="maskable_ppo", progress_bar=progress_bar)
    finally:  # also on Ctrl-C: keep what was learnt
        wall = time.perf_counter() - start
        model.save(out / "model.zip")
        config.update(trained_timesteps=int(model.num_timesteps), wall_time_s=round(wall, 1),
                      steps_per_s=round(model.num_timesteps / wall, 1) if wall > 0 else None)
        (out / "config.json").write_text(json.dumps(config, indent=2) + "\n")
        venv.close()
        eval_env.close()
    return out / "model.zip"


def _versions() -> dict[str, str]:
    import sb3_contrib
    import stable_baselines3
    import torch

    return {"python": platform.python_version(), "torch": torch.__version__,
            "stable_baselines3": stable_baselines3.__version__,
            "sb3_contrib": sb3_contrib.__version__, "gymnasium": gym.__version__}


# -- command line ------------------------------------------------------------------------
_positive = int_at_least(1)
_non_negative = int_at_least(0)


def add_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the ``train`` options to ``p`` (shared by the CLI and ``python -m agents.train``)."""
    p.add_argument("--algo", choices=ALGOS, default="maskable-ppo")
    p.add_argument("--n-objects", type=_positive, default=12, metavar="N")
    p.add_argument("--max-objects", type=_positive, default=None, help="env object slots (default: N)")
    p.add_argument("--timesteps", type=_positive, default=200_000, help="env steps in total")
    p.add_argument("--n-envs", type=_positive, default=2, help="parallel training envs (subprocesses)")
    p.add_argument("--motion", choices=MOTIONS, default="tgraph")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=Path("runs/x"), help="output directory")
    p.add_argument("--eval-freq", type=_non_negative, default=10_000, help="held-out evaluation period (steps; 0: off)")
    p.add_argument("--eval-episodes", type=_non_negative, default=20, help="held-out scenes per evaluation")
    p.add_argument("--checkpoint-freq", type=_non_negative, default=50_000, help="checkpoint period (steps; 0: off)")
    p.add_argument("--reward", choices=("makespan", "turn_taking"), default="makespan")
    p.add_argument("--reward-scale", type=float, default=0.1)
    p.add_argument("--net-arch", type=_positive, nargs="+", default=[128, 128], metavar="UNITS")
    p.add_argument("--learning-rate", type=float, default=3e-4)
    p.add_argument("--n-steps", type=_positive, default=256, help="rollout steps per env")
    p.add_argument("--batch-size", type=_positive, default=128)
    p.add_argument("--ent-coef", type=float, default=0.01)
    p.add_argument("--max-time", type=float, default=None, metavar="SECONDS",
                   help="stop and save after this wall time even before --timesteps")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.add_argument("--verbose", type=int, default=0)
    return p


def add_train_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``train`` on an argparse subparsers object; dispatch to :func:`train_main`."""
    p = subparsers.add_parser("train", help="train a MaskablePPO allocator (needs the rl extra)",
                              description="Train a learned allocator (MaskablePPO) on DualRetrieval-v0.")
    add_arguments(p)
    p.set_defaults(func=train_main)
    return p


def train_main(args: argparse.Namespace) -> int:
    """Run ``train`` from parsed arguments; 0 on success, 2 on bad input or a missing extra."""
    try:
        require_rl(PROG)
        path = train(
            algo=args.algo, n_objects=args.n_objects, timesteps=args.timesteps, n_envs=args.n_envs, motion=args.motion,
            seed=args.seed, out=args.out, eval_freq=args.eval_freq, eval_episodes=args.eval_episodes,
            checkpoint_freq=args.checkpoint_freq, max_objects=args.max_objects, reward=args.reward,
            reward_scale=args.reward_scale, net_arch=args.net_arch, learning_rate=args.learning_rate,
            n_steps=args.n_steps, batch_size=args.batch_size, ent_coef=args.ent_coef,
            progress_bar=not args.no_progress, verbose=args.verbose, max_wall_time=args.max_time,
        )
    except (MissingExtraError, ValueError) as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted; the model so far is in {args.out}/model.zip", file=sys.stderr)
        return 130
    print(f"model written to {path} (TensorBoard: tensorboard --logdir {args.out}/tb)")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m agents.train``: the same options as ``dual-retrieval train``."""
    parser = add_arguments(argparse.ArgumentParser(prog=PROG, description="Train a MaskablePPO allocator."))
    return train_main(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())

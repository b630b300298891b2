"""``dual-retrieval train`` (and ``python -m agents.train``): the training command line.

The flags fill a :class:`~agents.config.TrainConfig`; :func:`~agents.trainer.train`
runs it (module docs there for the design choices). :func:`train`, :class:`TrainConfig`
and :data:`EVAL_SEED` are re-exported here, where callers have always found them.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from agents import ALGOS
from agents.config import EVAL_SEED, TrainConfig
from agents.envs import AllocatorWrapper, SeedCycle, make_env_fn
from agents.extra import MissingExtraError, require_rl
from agents.trainer import train
from dual_retrieval_env.env import MOTION_ALIASES, MOTIONS
from dual_retrieval_env.world.checks import int_at_least

__all__ = [
    "EVAL_SEED",
    "PROG",
    "AllocatorWrapper",
    "SeedCycle",
    "TrainConfig",
    "add_arguments",
    "add_train_parser",
    "config_from_args",
    "main",
    "make_env_fn",
    "train",
    "train_main",
]

PROG = "dual-retrieval train"


_positive = int_at_least(1)
_non_negative = int_at_least(0)


def add_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the ``train`` options to ``p`` (shared by the CLI and ``python -m agents.train``)."""
    p.add_argument("--algo", choices=ALGOS, default="maskable-ppo")
    p.add_argument("--n-objects", type=_positive, default=12, metavar="N")
    p.add_argument("--max-objects", type=_positive, default=None, help="env object slots (default: N)")
    p.add_argument("--timesteps", type=_positive, default=200_000, help="env steps in total")
    p.add_argument("--n-envs", type=_positive, default=2, help="parallel training envs (subprocesses)")
    p.add_argument(
        "--envs-per-worker",
        type=_positive,
        default=1,
        metavar="K",
        help="training envs per worker process (K > 1: a batched vector env of n-envs / K workers)",
    )
    p.add_argument("--motion", choices=MOTIONS + tuple(MOTION_ALIASES), default="geometric")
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
    p.add_argument(
        "--max-time",
        type=float,
        default=None,
        metavar="SECONDS",
        help="stop and save after this wall time even before --timesteps",
    )
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.add_argument("--verbose", type=int, default=0)
    return p


def add_train_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``train`` on an argparse subparsers object; dispatch to :func:`train_main`."""
    p = subparsers.add_parser(
        "train",
        help="train a MaskablePPO allocator (needs the rl extra)",
        description="Train a learned allocator (MaskablePPO) on DualRetrieval-v0.",
    )
    add_arguments(p)
    p.set_defaults(func=train_main)
    return p


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    """The :class:`TrainConfig` of parsed ``train`` flags."""
    return TrainConfig(
        algo=args.algo,
        n_objects=args.n_objects,
        timesteps=args.timesteps,
        n_envs=args.n_envs,
        envs_per_worker=args.envs_per_worker,
        motion=args.motion,
        seed=args.seed,
        out=args.out,
        eval_freq=args.eval_freq,
        eval_episodes=args.eval_episodes,
        checkpoint_freq=args.checkpoint_freq,
        max_objects=args.max_objects,
        reward=args.reward,
        reward_scale=args.reward_scale,
        net_arch=args.net_arch,
        learning_rate=args.learning_rate,
        n_steps=args.n_steps,
        batch_size=args.batch_size,
        ent_coef=args.ent_coef,
        progress_bar=not args.no_progress,
        verbose=args.verbose,
        max_wall_time=args.max_time,
    )


def train_main(args: argparse.Namespace) -> int:
    """Run ``train`` from parsed arguments; 0 on success, 2 on bad input or a missing extra."""
    try:
        require_rl(PROG)
        path = train(config_from_args(args))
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

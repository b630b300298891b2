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
from agents.config import EVAL_SEED, POLICIES, PRESETS, TrainConfig
from agents.envs import AllocatorWrapper, SeedCycle, make_env_fn
from agents.extra import MissingExtraError, require_rl
from agents.trainer import train
from dual_retrieval_env import ENV_IDS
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

#: Flags whose value is a :class:`TrainConfig` field of the same name (``--max-time``,
#: ``--heads``, ``--layers`` and ``--no-progress`` are mapped by :func:`config_from_args`).
FIELDS: tuple[str, ...] = (
    "algo",
    "policy",
    "env_id",
    "n_objects",
    "max_objects",
    "curriculum",
    "curriculum_ramp",
    "timesteps",
    "n_envs",
    "envs_per_worker",
    "motion",
    "seed",
    "out",
    "eval_freq",
    "eval_episodes",
    "checkpoint_freq",
    "reward",
    "reward_scale",
    "net_arch",
    "d_model",
    "learning_rate",
    "n_steps",
    "batch_size",
    "n_epochs",
    "ent_coef",
    "imitate",
    "imitate_episodes",
    "imitate_epochs",
    "verbose",
)


def _default(name: str) -> str:
    """``(default: X)`` for a help text, X the :class:`TrainConfig` default of field ``name``."""
    value = getattr(TrainConfig, name)
    shown = " ".join(map(str, value)) if isinstance(value, tuple) else value
    return f"(default: {shown})"


def add_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the ``train`` options to ``p`` (shared by the CLI and ``python -m agents.train``).

    Every option but ``--preset`` defaults to None: unset, it takes the preset's value,
    else :class:`TrainConfig`'s default (:func:`config_from_args`).
    """
    p.add_argument(
        "--preset",
        choices=tuple(PRESETS),
        default="mlp",
        help="a set of defaults: mlp (the flat MLP, the defaults below) or set-encoder (the set encoder on "
        "DualRetrieval-v1 with a curriculum over N, docs/learning.md); flags given beside it override it",
    )
    p.add_argument("--algo", choices=ALGOS, default=None)
    p.add_argument("--policy", choices=POLICIES, default=None, help=f"the network {_default('policy')}")
    p.add_argument("--env-id", choices=tuple(ENV_IDS), default=None, help=_default("env_id"))
    p.add_argument("--n-objects", type=_positive, default=None, metavar="N", help=_default("n_objects"))
    p.add_argument("--max-objects", type=_positive, default=None, help="env object slots (default: N)")
    p.add_argument(
        "--curriculum",
        type=_positive,
        nargs=2,
        default=None,
        metavar=("LOW", "HIGH"),
        help="draw each training episode's N from LOW..upper, upper growing to HIGH (N: the evaluation's)",
    )
    p.add_argument(
        "--curriculum-ramp",
        type=float,
        default=None,
        metavar="FRACTION",
        help=f"fraction of training over which the upper N grows {_default('curriculum_ramp')}",
    )
    p.add_argument("--timesteps", type=_positive, default=None, help=f"env steps in total {_default('timesteps')}")
    p.add_argument("--n-envs", type=_positive, default=None, help=f"parallel training envs {_default('n_envs')}")
    p.add_argument(
        "--envs-per-worker",
        type=_positive,
        default=None,
        metavar="K",
        help="training envs per worker process (K > 1: a batched vector env of n-envs / K workers; "
        "default: as few per worker as the cores allow)",
    )
    p.add_argument("--motion", choices=MOTIONS + tuple(MOTION_ALIASES), default=None, help=_default("motion"))
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--out", type=Path, default=None, help=f"output directory {_default('out')}")
    p.add_argument("--eval-freq", type=_non_negative, default=None, help="held-out evaluation period (steps; 0: off)")
    p.add_argument("--eval-episodes", type=_non_negative, default=None, help="held-out scenes per evaluation")
    p.add_argument("--checkpoint-freq", type=_non_negative, default=None, help="checkpoint period (steps; 0: off)")
    p.add_argument("--reward", choices=("makespan", "turn_taking"), default=None)
    p.add_argument("--reward-scale", type=float, default=None, help=_default("reward_scale"))
    p.add_argument("--net-arch", type=_positive, nargs="+", default=None, metavar="UNITS", help=_default("net_arch"))
    p.add_argument("--d-model", type=_positive, default=None, help=f"set encoder token width {_default('d_model')}")
    p.add_argument("--heads", type=_positive, default=None, help=f"set encoder attention heads {_default('n_heads')}")
    p.add_argument("--layers", type=_positive, default=None, help=f"set encoder layers {_default('n_layers')}")
    p.add_argument("--learning-rate", type=float, default=None, help=_default("learning_rate"))
    p.add_argument("--n-steps", type=_positive, default=None, help=f"rollout steps per env {_default('n_steps')}")
    p.add_argument("--batch-size", type=_positive, default=None, help=_default("batch_size"))
    p.add_argument("--n-epochs", type=_positive, default=None, help=f"epochs per rollout {_default('n_epochs')}")
    p.add_argument("--ent-coef", type=float, default=None, help=_default("ent_coef"))
    p.add_argument(
        "--imitate",
        default=None,
        metavar="POLICY",
        help=f"first imitate this built-in policy's decisions (agents.imitation; none: off) {_default('imitate')}",
    )
    p.add_argument(
        "--imitate-episodes", type=_positive, default=None, help=f"demonstration scenes {_default('imitate_episodes')}"
    )
    p.add_argument(
        "--imitate-epochs", type=_positive, default=None, help=f"passes over them {_default('imitate_epochs')}"
    )
    p.add_argument(
        "--max-time",
        type=float,
        default=None,
        metavar="SECONDS",
        help="stop and save after this wall time even before --timesteps",
    )
    p.add_argument(
        "--resume", action="store_true", help="continue the run in --out from its latest model or checkpoint"
    )
    p.add_argument(
        "--plot",
        type=Path,
        default=None,
        metavar="RUN_DIR",
        help="only draw RUN_DIR's learning curve (agents.learning_curve) and exit",
    )
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.add_argument("--verbose", type=int, default=None)
    return p


def add_train_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``train`` on an argparse subparsers object; dispatch to :func:`train_main`."""
    p = subparsers.add_parser(
        "train",
        help="train a MaskablePPO allocator (needs the rl extra)",
        description="Train a learned allocator (MaskablePPO) on DualRetrieval-v0 or -v1.",
    )
    add_arguments(p)
    p.set_defaults(func=train_main)
    return p


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    """The :class:`TrainConfig` of parsed ``train`` flags: the preset's, with the flags given over it.

    Raises:
        ValueError: For an unknown preset.
    """
    given = {name: getattr(args, name) for name in FIELDS if getattr(args, name, None) is not None}
    renamed = {"max_wall_time": args.max_time, "n_heads": args.heads, "n_layers": args.layers}
    given.update({k: v for k, v in renamed.items() if v is not None})
    for name in ("curriculum", "net_arch"):
        if name in given:
            given[name] = tuple(given[name])
    if str(given.get("imitate", "")).lower() == "none":  # switches a preset's imitation off
        given["imitate"] = None
    if args.no_progress:
        given["progress_bar"] = False
    if args.resume:
        given["resume"] = True
    return TrainConfig.from_preset(getattr(args, "preset", None) or "mlp", **given)


def train_main(args: argparse.Namespace) -> int:
    """Run ``train`` from parsed arguments; 0 on success, 2 on bad input or a missing extra."""
    if getattr(args, "plot", None) is not None:
        from agents.learning_curve import plot_main

        return plot_main(args.plot)
    config = config_from_args(args)
    try:
        require_rl(PROG)
        path = train(config)
    except (MissingExtraError, ValueError) as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted; the model so far is in {config.out}/model.zip (--resume goes on)", file=sys.stderr)
        return 130
    print(f"model written to {path} (TensorBoard: tensorboard --logdir {config.out}/tb)")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m agents.train``: the same options as ``dual-retrieval train``."""
    parser = add_arguments(argparse.ArgumentParser(prog=PROG, description="Train a MaskablePPO allocator."))
    return train_main(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())

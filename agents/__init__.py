"""Learned allocators (MMTA) for ``DualRetrieval-v0``: MaskablePPO from sb3-contrib.

Training::

    from agents import train
    model_path = train(n_objects=12, timesteps=200_000, n_envs=2, motion="geometric", out="runs/x")

or ``dual-retrieval train --algo maskable-ppo --n-objects 12 --timesteps 200000 --out runs/x``
(also ``python -m agents.train ...``). Using a trained model, with the same interface
as the built-in policies of :mod:`baselines`::

    from agents import load_policy
    policy = load_policy("runs/x/model.zip")   # load_policy(): the shipped set-encoder model
    policy.reset(seed=0)
    action = policy(obs, info)          # always an unmasked action when one exists

``dual-retrieval train --preset set-encoder`` trains the shipped model's recipe
(:mod:`agents.set_encoder`, a curriculum over N on ``DualRetrieval-v1``).

This package imports without the RL extra; torch, stable-baselines3 and sb3-contrib
are imported only inside the functions that need them. Without them,
:func:`train` and :func:`load_policy` raise :class:`MissingExtraError` whose message
says how to install the extra (:data:`RL_INSTALL_HINT`).
"""

from __future__ import annotations

from typing import Any

from agents.extra import RL_INSTALL_HINT, MissingExtraError, require_rl, rl_available
from agents.policy import AgentPolicy, load_policy

ALGOS: tuple[str, ...] = ("maskable-ppo",)


def train(*args: Any, **kwargs: Any):
    """Train an allocator; see :func:`agents.train.train` (imported lazily)."""
    from agents.train import train as _train

    return _train(*args, **kwargs)


__all__ = [
    "ALGOS",
    "AgentPolicy",
    "MissingExtraError",
    "RL_INSTALL_HINT",
    "load_policy",
    "require_rl",
    "rl_available",
    "train",
]

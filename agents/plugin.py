"""The ``ppo`` policy plug-in and the ``train`` subcommand, found by :mod:`baselines` through
entry points (``pyproject.toml``: groups ``dual_retrieval_env.policies`` and
``dual_retrieval_env.commands``), so that :mod:`baselines` never imports :mod:`agents`.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from agents.extra import RL_INSTALL_HINT, rl_available
from agents.policy import SHIPPED_MODEL


class PPOPlugin:
    """``ppo:PATH``: a trained MaskablePPO model file; ``ppo`` alone: the shipped one."""

    def check(self, argument: str) -> None:
        """Refuse a missing rl extra or a missing model file (``ValueError``)."""
        spec = f"ppo:{argument}" if argument else "ppo"
        if not rl_available():
            raise ValueError(f"policy {spec!r} needs the rl extra: {RL_INSTALL_HINT}")
        if argument and not Path(argument).exists():
            raise ValueError(f"model file {argument} does not exist")
        if not argument and not SHIPPED_MODEL.is_file():
            raise ValueError(f"the shipped model {SHIPPED_MODEL} is missing; give one with ppo:PATH")

    def load(self, argument: str) -> Callable:
        """The model at ``argument`` (the shipped one if empty) as a policy (:func:`agents.policy.load_policy`)."""
        from agents.policy import load_policy

        return load_policy(argument or None)


#: The ``dual_retrieval_env.policies`` entry point ``ppo``.
ppo = PPOPlugin()


def register_train(subparsers) -> None:
    """The ``dual_retrieval_env.commands`` entry point ``train``."""
    from agents.train import add_train_parser

    add_train_parser(subparsers)

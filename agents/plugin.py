"""The ``ppo`` policy plug-in and the ``train`` subcommand, found by :mod:`baselines` through
entry points (``pyproject.toml``: groups ``dual_retrieval_env.policies`` and
``dual_retrieval_env.commands``), so that :mod:`baselines` never imports :mod:`agents`.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from agents.extra import RL_INSTALL_HINT, rl_available


class PPOPlugin:
    """``ppo:PATH``: a trained MaskablePPO model file."""

    def check(self, argument: str) -> None:
        """Refuse an empty path, a missing rl extra or a missing model file (``ValueError``)."""
        if not argument:
            raise ValueError("ppo: needs a model path, e.g. ppo:models/ppo.zip")
        if not rl_available():
            raise ValueError(f"policy 'ppo:{argument}' needs the rl extra: {RL_INSTALL_HINT}")
        if not Path(argument).exists():
            raise ValueError(f"model file {argument} does not exist")

    def load(self, argument: str) -> Callable:
        """The model at ``argument`` as a policy (:func:`agents.policy.load_policy`)."""
        from agents.policy import load_policy

        return load_policy(argument)


#: The ``dual_retrieval_env.policies`` entry point ``ppo``.
ppo = PPOPlugin()


def register_train(subparsers) -> None:
    """The ``dual_retrieval_env.commands`` entry point ``train``."""
    from agents.train import add_train_parser

    add_train_parser(subparsers)

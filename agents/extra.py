"""Detecting the optional RL extra (torch, stable-baselines3, sb3-contrib) lazily."""

from __future__ import annotations

import importlib

#: Modules the learned allocators need, in import order.
RL_MODULES: tuple[str, ...] = ("torch", "stable_baselines3", "sb3_contrib")

#: How to install the RL extra (CPU torch first, so pip does not pull a CUDA build).
RL_INSTALL_HINT = 'pip install torch==2.13.0 && pip install -e ".[rl]"'


class MissingExtraError(ImportError):
    """The RL extra is not installed; the message says how to install it."""


def rl_available() -> bool:
    """Whether torch, stable-baselines3 and sb3-contrib can all be imported."""
    try:
        require_rl()
    except MissingExtraError:
        return False
    return True


def require_rl(what: str = "the learned allocators") -> None:
    """Import the RL modules or raise :class:`MissingExtraError`.

    Args:
        what: What needs the extra, for the message (e.g. ``"dual-retrieval train"``).

    Raises:
        MissingExtraError: If one of :data:`RL_MODULES` cannot be imported.
    """
    for name in RL_MODULES:
        try:
            importlib.import_module(name)
        except ImportError as e:  # also a module set to None in sys.modules
            raise MissingExtraError(
                f"{what} needs the RL extra (torch, stable-baselines3, sb3-contrib, tensorboard); "
                f"{name} cannot be imported ({e}). Install it with: {RL_INSTALL_HINT}"
            ) from None

"""Argument validation shared by the env, the sampler and the command lines.

World layer: imports nothing from the package. Two flavours of the same rules:
``check_*`` raise :class:`ValueError` naming the argument (library calls), and
:func:`int_at_least` / :func:`positive_seconds` are ``argparse`` types that raise
:class:`argparse.ArgumentTypeError` (command lines). The ``json_*`` checks read the
fields of a scene's JSON (:meth:`~dual_retrieval_env.world.scene.Scene.from_dict`).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable, Iterable, Mapping
from typing import Any

import numpy as np


def is_integer(value: Any) -> bool:
    """Whether ``value`` is an int or numpy integer (``bool`` is not)."""
    return not isinstance(value, bool) and isinstance(value, (int, np.integer))


def check_int(name: str, value: Any, low: int) -> None:
    """Raise ``ValueError`` unless ``value`` is an integer >= ``low``."""
    if not is_integer(value) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")


def check_choice(name: str, value: Any, choices: Iterable[Any]) -> None:
    """Raise ``ValueError`` unless ``value`` is one of ``choices``."""
    choices = list(choices)
    if value not in choices:
        raise ValueError(f"{name} must be one of {choices}, got {value!r}")


def int_at_least(low: int) -> Callable[[str], int]:
    """An ``argparse`` type: an integer >= ``low``."""
    what = "a positive integer" if low == 1 else f"an integer >= {low}"

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"expected {what}, got {value}")
        return value

    return parse


def positive_seconds(text: str) -> float:
    """An ``argparse`` type: a positive number of seconds."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a positive number of seconds, got {text}")
    return value


# -- JSON field checks (Scene.from_dict): each raises ValueError naming the field -----
def json_get(m: Mapping[str, Any], key: str, where: str) -> Any:
    """``m[key]``; ``where`` names ``m`` in the error."""
    if key not in m:
        raise ValueError(f"{where} is missing the key '{key}'")
    return m[key]


def json_mapping(v: Any, name: str, keys: Iterable[str] | None = None) -> Mapping[str, Any]:
    """``v`` if it is a mapping whose keys are all among ``keys`` (any key when None).

    An unknown key is an error, not ignored: a misspelt optional field
    (``{"removd": [3]}``) would otherwise pass silently and change the scene.
    """
    if not isinstance(v, Mapping):
        raise ValueError(f"{name} must be an object/dict, got {type(v).__name__}")
    if keys is not None:
        known = tuple(keys)
        unknown = [k for k in v if k not in known]
        if unknown:
            raise ValueError(f"{name} has an unknown key {unknown[0]!r}; known keys: {', '.join(known)}")
    return v


def json_sequence(v: Any, name: str) -> list[Any]:
    """``v`` as a list if it is a sequence (not a string or a mapping)."""
    if isinstance(v, (str, bytes, Mapping)) or not isinstance(v, Iterable):
        raise ValueError(f"{name} must be a list, got {type(v).__name__}")
    return list(v)


def json_number(v: Any, name: str) -> float:
    """``v`` as a finite float (not a bool)."""
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a number, got {v!r}")
    number = float(v)
    if not math.isfinite(number):
        raise ValueError(f"{name} must be finite, got {v!r}")
    return number


def json_integer(v: Any, name: str) -> int:
    """``v`` as an int (not a bool)."""
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
        raise ValueError(f"{name} must be an integer, got {v!r}")
    return int(v)

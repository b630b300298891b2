"""Scene-keyed caches that the planning layer can forget at once.

The T-graph's sweeps, graphs, robot views and plans are cached per scene (the env,
the sampler and every policy ask for the same states). Each such cache is declared
with :func:`scene_cache`, which registers it, so :func:`clear` forgets them all
without a hand-kept list (benchmarks time cold builds). Pure, no imports beyond the
standard library: the bottom of the world layer.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache
from typing import Any, TypeVar

__all__ = ["clear", "scene_cache"]

_F = TypeVar("_F", bound=Callable[..., Any])
_REGISTERED: list[Any] = []


def scene_cache(maxsize: int) -> Callable[[_F], _F]:
    """``functools.lru_cache(maxsize)``, registered for :func:`clear`."""

    def wrap(fn: _F) -> _F:
        cached = lru_cache(maxsize=maxsize)(fn)
        _REGISTERED.append(cached)
        return cached  # type: ignore[return-value]

    return wrap


def clear() -> None:
    """Forget the entries of every registered cache."""
    for cached in _REGISTERED:
        cached.cache_clear()

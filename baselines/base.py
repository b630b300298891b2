"""The interface every built-in allocation policy implements."""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any

import numpy as np

from baselines.turn import Turn, fallback_action


class AllocationPolicy(ABC):
    """A callable MMTA policy: ``policy(obs, info) -> action``.

    Subclasses implement :meth:`choose` on a :class:`~baselines.turn.Turn`. The base
    class reads the turn from ``obs``/``info``, guarantees an unmasked action whenever
    one exists, and accounts the policy's own compute time in ``stats``.

    Attributes:
        name: The registry name of the policy.
        stats: Per-episode counters; ``allocation_time`` (s of wall-clock compute
            spent choosing actions) and ``decisions`` for every policy.
    """

    name: str = "policy"

    def __init__(self) -> None:
        self.rng = np.random.default_rng()
        self.stats: dict[str, float] = {}
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode; ``seed`` seeds the policy's random generator."""
        self.rng = np.random.default_rng(seed)
        self.stats = {"allocation_time": 0.0, "decisions": 0}
        self._reset_episode()

    def _reset_episode(self) -> None:  # noqa: B027 - an optional hook, empty by default
        """Hook for subclasses: clear per-episode state."""

    def __call__(self, obs: Mapping[str, Any], info: Mapping[str, Any]) -> int:
        """The action for this turn: ``robot * max_objects + obj``."""
        start = time.perf_counter()
        turn = Turn.read(obs, info)
        action = self.choose(turn)
        if not turn.is_valid(action):
            action = turn.nearest_pair()
            action = fallback_action(turn) if action is None else action
        self.stats["allocation_time"] += time.perf_counter() - start
        self.stats["decisions"] += 1
        return int(action)

    @abstractmethod
    def choose(self, turn: Turn) -> int:
        """The action for this turn (the base class repairs a masked one)."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"

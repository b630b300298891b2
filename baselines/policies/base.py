"""The interface every built-in allocation policy implements, and the bookkeeping every policy keeps."""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from baselines.policies.turn import Turn, fallback_action


class Bookkeeping:
    """The per-episode counters every policy keeps, learned ones too (:class:`agents.policy.AgentPolicy`).

    Attributes:
        stats: ``allocation_time`` (s of wall-clock compute spent choosing actions)
            and ``decisions``, plus any counters the policy adds.
    """

    stats: dict[str, float]

    def start_episode(self, **counters: float) -> None:
        """Zero the counters, with ``counters`` as the policy's own extra ones."""
        self.stats = {"allocation_time": 0.0, "decisions": 0, **counters}

    def timed_decision(self, decide: Callable[[], int]) -> int:
        """``decide()``, its compute time and the decision counted in ``stats``."""
        start = time.perf_counter()
        action = decide()
        self.stats["allocation_time"] += time.perf_counter() - start
        self.stats["decisions"] += 1
        return action


class AllocationPolicy(Bookkeeping, ABC):
    """A callable MMTA policy: ``policy(obs, info) -> action``.

    Subclasses implement :meth:`choose` on a :class:`~baselines.policies.turn.Turn`. The base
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
        self.start_episode()
        self._reset_episode()

    def _reset_episode(self) -> None:  # noqa: B027 - an optional hook, empty by default
        """Hook for subclasses: clear per-episode state."""

    def __call__(self, obs: Mapping[str, Any], info: Mapping[str, Any]) -> int:
        """The action for this turn: ``robot * max_objects + obj``."""
        return int(self.timed_decision(lambda: self._decide(obs, info)))

    def _decide(self, obs: Mapping[str, Any], info: Mapping[str, Any]) -> int:
        turn = Turn.read(obs, info)
        action = self.choose(turn)
        if not turn.is_valid(action):
            action = turn.nearest_pair()
            action = fallback_action(turn) if action is None else action
        return action

    @abstractmethod
    def choose(self, turn: Turn) -> int:
        """The action for this turn (the base class repairs a masked one)."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"

"""Wall-clock planning time, kept out of every determinism comparison.

The env reports TAMP compute time in ``info["planning_time"]`` and the metrics.
It is measured, so it differs between two otherwise identical runs; it never
changes a decision or a reward. :class:`WallClock` is a ``float`` that compares
equal to any other ``WallClock``, so same-seed comparisons of whole infos (e.g.
Gymnasium's ``check_env``) see identical episodes, while the value stays the
measured number for arithmetic, printing and JSON.
"""

from __future__ import annotations

import time


class WallClock(float):
    """Seconds of wall-clock compute; equal to every other ``WallClock``."""

    def __eq__(self, other: object) -> bool:
        if isinstance(other, WallClock):
            return True
        return float(self) == other

    def __ne__(self, other: object) -> bool:
        return not self == other

    __hash__ = None  # equality is not value equality, so it must not be hashed


class Stopwatch:
    """Accumulates wall-clock seconds spent inside ``with stopwatch:`` blocks."""

    def __init__(self) -> None:
        self.total = 0.0
        self._t0 = 0.0

    def __enter__(self) -> Stopwatch:
        self._t0 = time.perf_counter()
        return self

    def __exit__(self, *exc) -> None:
        self.total += time.perf_counter() - self._t0

    @property
    def seconds(self) -> WallClock:
        """Total so far, as a :class:`WallClock`."""
        return WallClock(self.total)

"""(robot, object) pairs and the one action codec.

World layer: imports nothing from the package. A relocation task, a failed pair
and an allocation entry are all a :class:`Pair` ``(robot, obj)``, in that order.
The env's flat ``Discrete`` action is ``a = robot * max_objects + obj``; the public
contract (``docs/design.md``) keeps ``encode(obj, robot)`` and ``decode(a) -> (obj,
robot)``, so :class:`ActionCodec` offers both that form and the :class:`Pair` form.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np


class Pair(NamedTuple):
    """A (robot, object) pair: a relocation task, a failed motion, an allocation entry."""

    robot: int
    obj: int


def as_action(action: Any) -> int:
    """``action`` as a Python int; ``ValueError`` if it is not an integer value."""
    try:
        value = int(action)
    except (TypeError, ValueError):
        raise ValueError(f"action must be an integer, got {action!r}") from None
    if value != action:
        raise ValueError(f"action must be an integer, got {action!r}")
    return value


@dataclass(frozen=True)
class ActionCodec:
    """The flat action encoding ``a = robot * max_objects + obj``.

    Attributes:
        max_objects: Object slots M of the env.
        num_robots: Robots R; actions are ``0 .. R * M - 1``.
    """

    max_objects: int
    num_robots: int = 2

    @property
    def n(self) -> int:
        """Number of actions."""
        return self.max_objects * self.num_robots

    def encode(self, obj: int, robot: int) -> int:
        """The action relocating ``obj`` by ``robot``.

        Raises:
            ValueError: If the pair is outside the env's slots.
        """
        if not 0 <= obj < self.max_objects or not 0 <= robot < self.num_robots:
            self._outside(obj, robot)
        return int(robot) * self.max_objects + int(obj)

    def mask(self, objects: Sequence[Iterable[int]]) -> np.ndarray:
        """(n,) bool: the actions of robot r relocating each of ``objects[r]`` (one set per robot).

        Raises:
            ValueError: If an object is outside the env's slots, or the sets are not one per robot.
        """
        if len(objects) != self.num_robots:
            raise ValueError(f"{len(objects)} sets of objects for {self.num_robots} robots")
        out = np.zeros(self.n, dtype=bool)
        for robot, objs in enumerate(objects):
            if objs and not 0 <= min(objs) <= max(objs) < self.max_objects:
                self._outside(next(o for o in objs if not 0 <= o < self.max_objects), robot)
            first = robot * self.max_objects  # the action of (robot, object 0)
            for o in objs:
                out[first + o] = True
        return out

    def _outside(self, obj: int, robot: int) -> None:
        raise ValueError(f"(obj={obj}, robot={robot}) outside [0, {self.max_objects}) x [0, {self.num_robots})")

    def decode(self, action: Any) -> tuple[int, int]:
        """``(obj, robot)`` of an action (the public contract's order).

        Raises:
            ValueError: If ``action`` is not an integer in ``[0, n)``.
        """
        pair = self.pair(action)
        return pair.obj, pair.robot

    def pair(self, action: Any) -> Pair:
        """The :class:`Pair` of an action."""
        value = as_action(action)
        if not 0 <= value < self.n:
            raise ValueError(f"action {action!r} outside Discrete({self.n})")
        robot, obj = divmod(value, self.max_objects)
        return Pair(robot, obj)

    def action(self, pair: Pair) -> int:
        """The action of a :class:`Pair`."""
        return self.encode(pair.obj, pair.robot)

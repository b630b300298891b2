"""One decision turn as a policy sees it: the paper's quantities read from obs/info.

Every built-in policy reads only the env's ``obs`` and ``info``. :class:`Turn`
gathers what the allocation rules of the paper need from them: the immutable scene
snapshot, each robot's relocation plan O^r_R, which objects each robot can access
now (the action mask), the robot that relocated last, and the end-effector
positions. Actions are encoded by the env's one codec,
:class:`~dual_retrieval_env.world.pairs.ActionCodec` (``a = robot * max_objects + obj``).

Distances
---------
The paper compares "the Euclidean distance between objects and robots". Here it is
the 3-D distance from a robot's end-effector (``obs["ee_positions"]``, world frame,
the shelf floor is z = 0) to the object's grasp point: its centre (x, y) at the
grasp height of the T-graph's arm geometry.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from dual_retrieval_env import tgraph
from dual_retrieval_env.world.pairs import ActionCodec
from dual_retrieval_env.world.scene import Scene


@dataclass(frozen=True)
class Turn:
    """The decision state of one turn.

    Attributes:
        scene: The current scene snapshot (``info["scene"]``), failed pairs included.
        plans: Each robot's relocation plan O^r_R, target last (``info["plans"]``).
        mask: The flat action mask (``info["action_mask"]``).
        last_robot: The robot that relocated last, -1 before the first task.
        ee_positions: (R, 3) end-effector positions at decision time.
        max_objects: The env's object slots M (actions are ``r * M + o``).
    """

    scene: Scene
    plans: tuple[tuple[int, ...], ...]
    mask: np.ndarray
    last_robot: int
    ee_positions: np.ndarray
    max_objects: int

    @classmethod
    def read(cls, obs: Mapping[str, Any], info: Mapping[str, Any]) -> Turn:
        """Build the turn from an env observation and info dict."""
        scene = info["scene"]
        mask = np.asarray(info["action_mask"], dtype=bool).reshape(-1)
        num_robots = scene.num_robots
        if mask.size % num_robots:
            raise ValueError(f"action mask of length {mask.size} does not split over {num_robots} robots")
        plans = info.get("plans")
        if plans is None:
            plans = tgraph.plans(scene)
        last = info.get("last_robot")
        if last is None:
            last = _last_from_obs(obs)
        return cls(
            scene=scene,
            plans=tuple(tuple(int(o) for o in p) for p in plans),
            mask=mask,
            last_robot=int(last),
            ee_positions=np.asarray(obs["ee_positions"], dtype=float).reshape(num_robots, -1),
            max_objects=mask.size // num_robots,
        )

    # -- actions -----------------------------------------------------------------
    @property
    def num_robots(self) -> int:
        """Number of robots."""
        return self.scene.num_robots

    @property
    def codec(self) -> ActionCodec:
        """The env's action codec for this turn's slots."""
        return ActionCodec(self.max_objects, self.num_robots)

    def encode(self, obj: int, robot: int) -> int:
        """The env action relocating ``obj`` with ``robot``."""
        return self.codec.encode(int(obj), int(robot))

    def decode(self, action: int) -> tuple[int, int]:
        """(object, robot) of an env action."""
        return self.codec.decode(int(action))

    def is_valid(self, action: int) -> bool:
        """Whether the action is unmasked."""
        return 0 <= action < self.mask.size and bool(self.mask[action])

    @property
    def any_valid(self) -> bool:
        """Whether some action is unmasked."""
        return bool(self.mask.any())

    # -- access and distances ---------------------------------------------------------
    def can_access(self, robot: int, obj: int) -> bool:
        """Whether ``robot`` can pick ``obj`` now (the action mask)."""
        return obj < self.max_objects and bool(self.mask[self.encode(obj, robot)])

    def robots_with_access(self, obj: int) -> list[int]:
        """The robots that can pick ``obj`` now, in index order."""
        return [r for r in range(self.num_robots) if self.can_access(r, obj)]

    def distance(self, robot: int, obj: int) -> float:
        """End-effector distance from ``robot`` to the grasp point of ``obj`` (m)."""
        o = self.scene.objects[obj]
        z = float(tgraph.DEFAULT_GEOMETRY.grasp_height(o.height))
        point = np.array([o.x, o.y, z])[: self.ee_positions.shape[1]]
        return float(np.linalg.norm(self.ee_positions[robot] - point))

    def closest_robot(self, robots: list[int], obj: int) -> int:
        """The robot of ``robots`` whose end-effector is closest to ``obj`` (ties: lower index)."""
        return min(robots, key=lambda r: (self.distance(r, obj), r))

    def nearest_pair(self) -> int | None:
        """The unmasked (robot, object) pair with the shortest end-effector distance.

        The paper's rule when no robot can access the next object of O_R.

        Returns:
            Its action, or None when every action is masked.
        """
        valid = np.flatnonzero(self.mask)
        if valid.size == 0:
            return None
        scored = [(self.distance(r, o), int(a)) for a in valid for o, r in [self.decode(a)]]
        return min(scored)[1]

    # -- the relocation plan -------------------------------------------------------------
    def relocation_plan(self) -> tuple[int, ...]:
        """O_R: the shorter of the robots' current plans (ties: the lower robot index).

        Empty plans (no path to the target for that robot) are ignored; ``()`` when
        no robot has a plan.
        """
        candidates = [(len(p), r) for r, p in enumerate(self.plans) if p]
        if not candidates:
            return ()
        return self.plans[min(candidates)[1]]

    def next_object(self) -> int | None:
        """The first object of O_R, None when no robot has a plan."""
        plan = self.relocation_plan()
        return plan[0] if plan else None


def _last_from_obs(obs: Mapping[str, Any]) -> int:
    one_hot = np.asarray(obs.get("last_robot", ()), dtype=float).reshape(-1)
    return int(one_hot.argmax()) if one_hot.size and one_hot.max() > 0 else -1


def fallback_action(turn: Turn) -> int:
    """Any unmasked action (the lowest), or 0 when all are masked.

    Used only as the last resort so that a policy always returns an action.
    """
    valid = np.flatnonzero(turn.mask)
    return int(valid[0]) if valid.size else 0

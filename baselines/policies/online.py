"""The online allocation rules: Greedy (Sec. IV.B.2), Distance and Random (Sec. V).

All three take O_R as the shorter of the robots' current relocation plans (ties go to
robot 0's) and decide, each turn, which robot relocates O_R's first object. Plans
are recomputed by the env after every relocation and motion failure, so each turn
reads the current ones from ``info["plans"]``.

When no robot can access the first object of O_R -- which happens after motion
failures, or when the shorter plan's first object is reachable only through the
other robot's T-graph -- every rule falls back to the paper's Greedy rule: the
(robot, accessible object) pair with the shortest end-effector distance. For
Distance and Random the paper only says O_R "is updated for replanning"; using the
same fallback keeps the three rules comparable (a documented choice).
"""

from __future__ import annotations

from baselines.policies.base import AllocationPolicy
from baselines.policies.turn import Turn


class _OnlineRule(AllocationPolicy):
    """Shared skeleton: pick the robot for O_R's first object, else the nearest pair."""

    def choose(self, turn: Turn) -> int:
        obj = turn.next_object()
        robots = [] if obj is None else turn.robots_with_access(obj)
        if not robots:
            self.stats["fallbacks"] = self.stats.get("fallbacks", 0) + 1
            pair = turn.nearest_pair()
            return -1 if pair is None else pair
        return turn.encode(obj, self.pick_robot(turn, robots, obj))

    def pick_robot(self, turn: Turn, robots: list[int], obj: int) -> int:
        """The robot, among ``robots`` (all can access ``obj``), that relocates it."""
        raise NotImplementedError


class GreedyPolicy(_OnlineRule):
    """Greedy: take turns whenever the other robot can access the next object.

    The first task goes to the robot whose end-effector is closer to the object;
    afterwards to a robot that did not relocate in the previous turn (the closest
    such one if there are several); if only the last robot can access, to it.
    """

    name = "greedy"

    def pick_robot(self, turn: Turn, robots: list[int], obj: int) -> int:
        if turn.last_robot >= 0:
            others = [r for r in robots if r != turn.last_robot]
            robots = others or robots
        return turn.closest_robot(robots, obj)


class DistancePolicy(_OnlineRule):
    """Distance: the robot whose end-effector is closer to the next object."""

    name = "distance"

    def pick_robot(self, turn: Turn, robots: list[int], obj: int) -> int:
        return turn.closest_robot(robots, obj)


class RandomPolicy(_OnlineRule):
    """Random: a uniformly random robot among those that can access the next object.

    The choice is drawn from the generator seeded by ``reset(seed)``, so an episode
    repeats under the same seed.
    """

    name = "random"

    def pick_robot(self, turn: Turn, robots: list[int], obj: int) -> int:
        return int(robots[self.rng.integers(len(robots))])

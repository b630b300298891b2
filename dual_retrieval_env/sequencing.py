"""Minimum makespan action sequencing (MMAS), built online task by task.

Pure Python: no simulator. A relocation task (o, r) is the four action primitives
``pick(r, o)``, ``standby(r)``, ``place(r, o)``, ``standby(r)``. Following the paper
(section III.C and Fig. 4) actions run in synchronised parallel steps: all actions
of a step start together and the step lasts as long as its longest action; a robot
does at most one action per step; a standby separates every pick and place; the
next object may be picked only after the previous one has left the shelf (the
standby that follows its pick). Two actions of different robots on different
objects may share a step unless the motion layer's ``conflict`` predicate says
their motions collide, in which case the later one is pushed to a later step
(serialised). Makespan = sum of the step durations.

Each task is placed at the earliest steps these rules allow, so a robot's pick
overlaps the other robot's place, as in the paper's Fig. 4.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

#: The four primitives of one relocation task, in order.
TASK_ACTIONS = ("pick", "standby", "place", "standby")


@dataclass(frozen=True)
class Action:
    """One action primitive of one robot.

    Attributes:
        robot: Robot index.
        kind: "pick", "standby" or "place".
        obj: The object handled by the task this action belongs to.
        duration: Seconds, from the trajectory or the time model.
        task: Index of the task (in execution order) the action belongs to.
        motion: Optional payload of the motion layer (a trajectory), used by the
            conflict predicate; never inspected here.
    """

    robot: int
    kind: str
    obj: int
    duration: float
    task: int = -1
    motion: Any = field(default=None, compare=False, repr=False)


@dataclass
class Step:
    """A synchronised parallel step: robot -> action."""

    actions: dict[int, Action] = field(default_factory=dict)

    @property
    def duration(self) -> float:
        """The step lasts as long as its longest action."""
        return max((a.duration for a in self.actions.values()), default=0.0)


ConflictFn = Callable[[Action, Action], bool]


class Schedule:
    """An online MMAS schedule for any number of robots.

    Args:
        num_robots: Number of robots.
        conflict: ``conflict(a, b) -> bool``, True when actions a and b (of two
            different robots) cannot run in the same step. None: never.
    """

    def __init__(self, num_robots: int, conflict: ConflictFn | None = None) -> None:
        if num_robots < 1:
            raise ValueError(f"num_robots must be >= 1, got {num_robots}")
        self.num_robots = num_robots
        self.conflict = conflict
        self.steps: list[Step] = []
        self.tasks: list[tuple[int, int]] = []
        self._robot_free = [0] * num_robots  # first step a robot is free from
        self._shelf_free = 0  # first step at which the next pick may start

    def copy(self) -> "Schedule":
        """An independent copy that can be extended without touching this one.

        Actions are immutable, so only the steps' action dicts and the counters are
        copied (planners fork schedules once per search node).
        """
        new = Schedule(self.num_robots, self.conflict)
        new.steps = [Step(dict(s.actions)) for s in self.steps]
        new.tasks = list(self.tasks)
        new._robot_free = list(self._robot_free)
        new._shelf_free = self._shelf_free
        return new

    @property
    def makespan(self) -> float:
        """Total execution time so far (s)."""
        return sum(s.duration for s in self.steps)

    def add_task(self, obj: int, robot: int, durations: Sequence[float], motions: Sequence[Any] | None = None) -> float:
        """Append relocation task (obj, robot) and return the makespan increment.

        Args:
            obj: Object index.
            robot: Robot index.
            durations: Durations of pick, standby, place, standby (s).
            motions: Optional motion payloads of the four actions (for ``conflict``).

        Returns:
            How much the makespan grew (s); the increments add up to the makespan.
        """
        if not 0 <= robot < self.num_robots:
            raise ValueError(f"robot {robot} out of range [0, {self.num_robots})")
        if len(durations) != len(TASK_ACTIONS) or any(d < 0 for d in durations):
            raise ValueError(f"durations must be {len(TASK_ACTIONS)} non-negative numbers, got {durations}")
        motions = motions if motions is not None else [None] * len(TASK_ACTIONS)
        before = self.makespan
        task = len(self.tasks)
        step = max(self._robot_free[robot], self._shelf_free)
        for k, (kind, dur, mot) in enumerate(zip(TASK_ACTIONS, durations, motions)):
            action = Action(robot, kind, obj, float(dur), task, mot)
            step = self._first_fit(action, step)
            self._put(step, action)
            if k == 1:  # the object has left the shelf after the standby that follows its pick
                self._shelf_free = step + 1
            step += 1
        self._robot_free[robot] = step
        self.tasks.append((obj, robot))
        return self.makespan - before

    def _first_fit(self, action: Action, step: int) -> int:
        """Earliest step >= ``step`` where the robot is idle and nothing conflicts."""
        while step < len(self.steps):
            others = self.steps[step].actions
            if action.robot not in others and not any(
                self.conflict is not None and self.conflict(action, b) for b in others.values()
            ):
                return step
            step += 1
        return step

    def _put(self, step: int, action: Action) -> None:
        while len(self.steps) <= step:
            self.steps.append(Step())
        self.steps[step].actions[action.robot] = action

    def gantt(self) -> list[tuple[int, str, int, float, float]]:
        """Gantt rows (robot, kind, obj, start, end) in seconds, step by step."""
        rows, t = [], 0.0
        for s in self.steps:
            for a in sorted(s.actions.values(), key=lambda a: a.robot):
                rows.append((a.robot, a.kind, a.obj, t, t + a.duration))
            t += s.duration
        return rows

    def parallel_steps(self) -> int:
        """Number of steps in which more than one robot acts."""
        return sum(len(s.actions) > 1 for s in self.steps)

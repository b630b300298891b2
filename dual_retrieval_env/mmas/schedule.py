"""Minimum makespan action sequencing (MMAS), built online task by task.

Pure Python: no simulator. A relocation task (r, o) is the four action primitives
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

Waiting arms. When one of a task's actions is pushed back, its robot waits between
two of its actions, e.g. at the grasp pose inside the shelf, holding the object,
when the carry-out standby is pushed. Such a wait is an action of kind ``"wait"``
(duration 0) whose payload is a :class:`Hold`; the ``conflict`` predicate checks it
like any other action, as the robot's pose held through the step. A task is only
placed where its waits clear the other robots' actions, and an action is only put
in a step where it clears the other robots' waits; a wait that conflicts pushes the
whole task one step later (serialised, as other conflicts are). A robot idle
between tasks stands at its standby pose, which the sequencer assumes clear of the
other arms (the paper's rule); it is not checked.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from dual_retrieval_env.world.pairs import Pair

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


@dataclass(frozen=True)
class Hold:
    """Motion payload of a ``"wait"`` action: the robot stands still between two actions.

    The held pose is the last configuration of ``before`` (the first of ``after``);
    the robot carries what ``after`` carries at its start.

    Attributes:
        before: Payload of the action the robot has finished.
        after: Payload of the action the robot waits to start.
    """

    before: Any
    after: Any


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
        self.tasks: list[Pair] = []  # (robot, obj) in execution order
        self.abandoned: set[int] = set()  # tasks whose object was dropped (physics mode)
        self._durations: list[tuple[float, ...]] = []  # per task, its four durations
        self._robot_free = [0] * num_robots  # first step a robot is free from
        self._shelf_free = 0  # first step at which the next pick may start
        self._spans: list[float] = []  # per step, its duration (kept as actions are put)
        self._makespan: float | None = 0.0  # the sum of the step durations; None: to recompute
        # Whether ``conflict`` ever said yes: until it does, every action stands where it
        # would without it, so there is no conflict delay to replay (:meth:`conflict_delay`).
        self._conflicted = False

    def copy(self) -> Schedule:
        """An independent copy that can be extended without touching this one.

        Actions are immutable, so only the steps' action dicts and the counters are
        copied (planners fork schedules once per search node).
        """
        new = Schedule(self.num_robots, self.conflict)
        new.steps = [Step(dict(s.actions)) for s in self.steps]
        new.tasks = list(self.tasks)
        new.abandoned = set(self.abandoned)
        new._durations = list(self._durations)
        new._robot_free = list(self._robot_free)
        new._shelf_free = self._shelf_free
        new._spans = list(self._spans)
        new._makespan = self._makespan
        new._conflicted = self._conflicted
        return new

    @property
    def makespan(self) -> float:
        """Total execution time so far (s).

        Summed again only after the steps changed: the env, the executors and the
        planners ask for it many times per task.
        """
        if self._makespan is None:
            self._makespan = sum(self._spans)  # each step's duration, summed in step order
        return self._makespan

    def add_task(
        self,
        robot: int,
        obj: int,
        durations: Sequence[float],
        motions: Sequence[Any] | None = None,
        shelf_exit: float | None = None,
    ) -> float:
        """Append relocation task (robot, obj) and return the makespan increment.

        Args:
            robot: Robot index.
            obj: Object index.
            durations: Durations of pick, standby, place, standby (s).
            motions: Optional motion payloads of the four actions (for ``conflict``).
            shelf_exit: When the object leaves the shelf, in seconds into the carry-out.
                Unused: in steps the next pick waits for the carry-out's step to end
                (the paper's rule); the timeline's argument, taken here too.

        Returns:
            How much the makespan grew (s); the increments add up to the makespan.
        """
        durations = task_durations(self.num_robots, robot, durations)
        motions = motions if motions is not None else [None] * len(TASK_ACTIONS)
        before = self.makespan
        task = len(self.tasks)
        actions = [Action(robot, kind, obj, float(d), task, m) for kind, d, m in zip(TASK_ACTIONS, durations, motions)]
        steps = self._fit_task(actions, max(self._robot_free[robot], self._shelf_free))
        for step, action in zip(steps, actions):
            self._put(step, action)
        self._shelf_free = steps[1] + 1  # the object has left the shelf after the standby that follows its pick
        self._robot_free[robot] = steps[-1] + 1
        self.tasks.append(Pair(robot, obj))
        self._durations.append(durations)
        return self.makespan - before

    def _fit_task(self, actions: Sequence[Action], start: int) -> list[int]:
        """The earliest steps of a task's actions from ``start`` whose waits are clear.

        Each action takes its first fitting step after the previous one; if the robot
        would wait in a step where its held pose conflicts, the task starts a step
        later. This ends: past the last step nothing else moves.
        """
        while True:
            steps, step = [], start
            for action in actions:
                step = self._first_fit(action, step)
                steps.append(step)
                step += 1
            if self._waits_clear(actions, steps):
                return steps
            start = steps[0] + 1

    def _waits_clear(self, actions: Sequence[Action], steps: Sequence[int]) -> bool:
        """Whether the robot's waits between the task's actions clear the other robots."""
        if self.conflict is None:
            return True
        for k in range(1, len(actions)):
            if steps[k] == steps[k - 1] + 1:
                continue  # no wait between these two actions
            wait = hold_action(actions[k - 1], actions[k])
            for step in range(steps[k - 1] + 1, steps[k]):
                if any(self._conflicts(wait, b) for b in self._others(step, wait.robot)):
                    return False
        return True

    def _first_fit(self, action: Action, step: int) -> int:
        """Earliest step >= ``step`` where the robot is idle and nothing conflicts."""
        while step < len(self.steps):
            if action.robot not in self.steps[step].actions and not any(
                self.conflict is not None and self._conflicts(action, b) for b in self._others(step, action.robot)
            ):
                return step
            step += 1
        return step

    def _conflicts(self, a: Action, b: Action) -> bool:
        """``conflict(a, b)``, remembering that it once said yes."""
        if self.conflict(a, b):
            self._conflicted = True
            return True
        return False

    def _others(self, step: int, robot: int) -> list[Action]:
        """What the other robots do in ``step``: their actions, or their mid-task waits."""
        acts = self.steps[step].actions
        out = [a for r, a in acts.items() if r != robot]
        if self.conflict is not None:
            out += [w for r in range(self.num_robots) if r != robot and r not in acts and (w := self._wait_at(step, r))]
        return out

    def _wait_at(self, step: int, robot: int) -> Action | None:
        """The wait of ``robot`` in ``step`` if it is idle there between two actions of one task."""
        before = next((s.actions[robot] for s in reversed(self.steps[:step]) if robot in s.actions), None)
        after = next((s.actions[robot] for s in self.steps[step + 1 :] if robot in s.actions), None)
        if before is None or after is None or before.task != after.task:
            return None
        return hold_action(before, after)

    def _put(self, step: int, action: Action) -> None:
        self._makespan = None
        while len(self.steps) <= step:
            self.steps.append(Step())
            self._spans.append(0.0)
        self.steps[step].actions[action.robot] = action
        if action.duration > self._spans[step]:  # the step lasts as long as its longest action
            self._spans[step] = action.duration

    @property
    def fixed_steps(self) -> int:
        """How many leading steps no later task can change (they may be executed now).

        A later task starts no earlier than ``_shelf_free`` (the step after the last
        carry-out), so every step before it is final.
        """
        return self._shelf_free

    def abandon_last(self) -> None:
        """Forget the last task's actions after its carry-out (its object was dropped).

        Its pick and carry-out stay (they were executed); its place and return, the
        only actions in the steps from :attr:`fixed_steps` on, are removed, and the
        robot is free again from there. The task stays in :attr:`tasks`, its index in
        :attr:`abandoned`, so task indices are never reused.
        """
        task, robot = len(self.tasks) - 1, self.tasks[-1].robot
        del self.steps[self._shelf_free :]
        del self._spans[self._shelf_free :]
        self._makespan = None
        self._robot_free[robot] = self._shelf_free
        self.abandoned.add(task)

    def gantt(self) -> list[tuple[int, str, int, float, float]]:
        """Gantt rows (robot, kind, obj, start, end) in seconds, step by step."""
        rows, t = [], 0.0
        for s in self.steps:
            for a in sorted(s.actions.values(), key=lambda a: a.robot):
                rows.append((a.robot, a.kind, a.obj, t, t + a.duration))
            t += s.duration
        return rows

    def idle_fraction(self) -> float:
        """Arm time spent waiting: ``1 - (sum of action durations) / (num_robots * makespan)``.

        A robot whose action ends before its step does waits for the step to end; that
        wait is what the synchronised steps cost. 0 for an empty schedule.
        """
        return idle_fraction(self.num_robots, self.makespan, self._busy())

    def conflict_delay(self) -> float:
        """Seconds the conflicts added: the makespan minus that of the same tasks
        (durations, order, robots, abandoned ones) sequenced with ``conflict=None``.

        0 without replaying them when ``conflict`` never said yes: then each action
        already stands where it would without it.
        """
        if not self._conflicted:
            return 0.0
        return self.makespan - unchecked_makespan(self.num_robots, self.tasks, self._durations, self.abandoned)

    def lower_bound(self) -> float:
        """:func:`makespan_lower_bound` of these tasks: no schedule of them is shorter."""
        return makespan_lower_bound(self.num_robots, self.tasks, self._durations, self.abandoned)

    def _busy(self) -> float:
        return sum(a.duration for s in self.steps for a in s.actions.values())

    def parallel_steps(self) -> int:
        """Number of steps in which more than one robot acts."""
        return sum(len(s.actions) > 1 for s in self.steps)


def unchecked_makespan(
    num_robots: int, tasks: Sequence[Pair], durations: Sequence[Sequence[float]], abandoned: set[int]
) -> float:
    """The makespan of ``Schedule(num_robots)`` (no ``conflict``) after these tasks, in this order.

    Without a conflict predicate nothing pushes an action back: a robot is idle in every
    step from its ``_robot_free`` on, so each task's four actions take the four steps
    from where both its robot and the shelf are free. This is that placement, step
    durations only (the same floats, summed in step order as :attr:`Schedule.makespan`
    sums them); ``tests/test_schedule.py`` checks it against replaying the tasks in a
    :class:`Schedule`.

    Args:
        num_robots: Number of robots.
        tasks: (robot, obj) pairs in execution order.
        durations: Per task, the durations of pick, standby, place, standby (s).
        abandoned: Indices of tasks abandoned after their carry-out (:meth:`Schedule.abandon_last`).
    """
    spans: list[float] = []
    robot_free, shelf_free = [0] * num_robots, 0
    for k, ((robot, _), task) in enumerate(zip(tasks, durations)):
        start = max(robot_free[robot], shelf_free)
        if len(spans) < start + len(task):
            spans += [0.0] * (start + len(task) - len(spans))
        for step, d in enumerate(task, start):
            if d > spans[step]:  # the step lasts as long as its longest action
                spans[step] = d
        shelf_free, robot_free[robot] = start + 2, start + len(task)
        if k in abandoned:  # only its pick and carry-out stay
            del spans[shelf_free:]
            robot_free[robot] = shelf_free
    return sum(spans)


def makespan_lower_bound(
    num_robots: int,
    tasks: Sequence[Pair],
    durations: Sequence[Sequence[float]],
    abandoned: set[int],
    exits: Sequence[float | None] | None = None,
) -> float:
    """A lower bound on the makespan of any schedule of ``tasks`` in this order, sync or async.

    The larger of the shelf chain and every robot's busy time. Each pick starts after
    the previous object has left the shelf (the shelf rule: ``exits`` into its
    carry-out, or at the carry-out's end), and a task's carry-out, place and return
    follow its pick, so for every task k the makespan is at least the shelf time of
    the tasks before k plus k's whole task. A robot's actions never overlap, so it is
    also at least any robot's total action time. Abandoned tasks count their pick and
    carry-out only (the rest was never run).

    Args:
        num_robots: Number of robots.
        tasks: (robot, obj) pairs in execution order.
        durations: Per task, the durations of pick, standby, place, standby (s).
        abandoned: Indices of abandoned tasks.
        exits: Per task, when its object left the shelf, in seconds into its carry-out
            (None, or no list: at the carry-out's end).
    """
    shelf = bound = 0.0
    busy = [0.0] * num_robots
    for k, (pair, (pick, carry_out, place, ret)) in enumerate(zip(tasks, durations)):
        after = 0.0 if k in abandoned else place + ret
        bound = max(bound, shelf + pick + carry_out + after)
        out = None if exits is None else exits[k]
        shelf += pick + (carry_out if out is None else min(out, carry_out))
        busy[pair.robot] += pick + carry_out + after
    return max(bound, *busy)


def bound_gap(makespan: float, bound: float) -> float:
    """How far a makespan is above its lower bound: ``makespan / bound - 1`` (0 for no bound).

    A makespan within rounding of its bound (the two sum the same durations in another
    order) is on it: 0, not a negative gap of 1e-16.
    """
    excess = makespan - bound
    return excess / bound if bound > 0 and abs(excess) > 1e-9 * max(1.0, bound) else 0.0


def idle_fraction(num_robots: int, makespan: float, busy: float) -> float:
    """``1 - busy / (num_robots * makespan)``: the share of arm time spent not acting (0 if empty)."""
    return 0.0 if makespan <= 0 else 1.0 - busy / (num_robots * makespan)


def task_durations(num_robots: int, robot: int, durations: Sequence[float]) -> tuple[float, ...]:
    """A task's four durations as floats, after checking the robot and them.

    Raises:
        ValueError: If the robot is out of range or the durations are not four finite,
            non-negative numbers (an infinite one would never let a later action start).
    """
    if not 0 <= robot < num_robots:
        raise ValueError(f"robot {robot} out of range [0, {num_robots})")
    if len(durations) != len(TASK_ACTIONS) or not all(math.isfinite(d) and d >= 0 for d in durations):
        raise ValueError(f"durations must be {len(TASK_ACTIONS)} finite non-negative numbers, got {durations}")
    return tuple(float(d) for d in durations)


def hold_action(before: Action, after: Action, length: float = 0.0) -> Action:
    """A robot's wait between two actions of one task, holding the pose ``before`` ended in.

    A ``"wait"`` action with a :class:`Hold` payload (module docs); ``length`` is its
    duration: 0 in synchronised steps (the step's length decides), the hold's length in
    continuous time.
    """
    return Action(before.robot, "wait", before.obj, length, before.task, Hold(before.motion, after.motion))

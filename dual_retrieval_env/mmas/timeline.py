"""Asynchronous minimum makespan action sequencing (MMAS) in continuous time.

Pure Python: no simulator. :class:`~dual_retrieval_env.mmas.schedule.Schedule` is the
paper's synchronised MMAS: all actions of a step start together and the step lasts as
long as its longest action, so a short action beside a long one leaves its robot idle
and the makespan hardly depends on which robot does what. :class:`Timeline` is the
same sequencer without the steps, for any number of robots: every action starts at a
time of its own, as soon as its robot, the shelf and the other arms let it.

The model.

* A relocation task (robot r, object o) is ``pick``, ``standby`` (the carry-out),
  ``place``, ``standby`` (the return), with fixed durations (from the trajectory or
  the time model). Each robot's actions run in task order, each starting no earlier
  than the robot's previous action ended.
* Shelf rule: a pick starts only after the previous object has left the shelf,
  whichever robot carried it out: ``shelf_exit`` seconds into that task's carry-out
  (planned mode measures it on the trajectory, geometric mode estimates it), or at the
  carry-out's end when it is not given. The rest of that carry-out, outside the shelf,
  may then run beside the next pick; the conflict rule judges the two.
* An action may be delayed only at its start, never in the middle: once started it
  runs its planned motion, shifted in time, to the end.
* Collisions are what ``conflict(a, start_a, b, start_b)`` says about two intervals of
  different robots that overlap in time; nothing else is checked. An action starts at
  the earliest *candidate* time at or after its ready time where it clears every
  overlapping interval of the other robots. Candidates, ascending, are ``ready + k *
  resolution`` merged with the end times of the other robots' intervals (where the
  set of overlapping intervals changes); past the last of those ends nothing can
  conflict, so the scan ends. Zero-duration actions overlap nothing.
* A robot delayed between two actions of one task holds its pose (e.g. at the grasp
  pose inside the shelf, holding the object, when its carry-out is delayed). The hold
  is an interval of its own: a ``"wait"`` :class:`~dual_retrieval_env.mmas.schedule.Action`
  whose duration is the hold's length and whose payload is a
  :class:`~dual_retrieval_env.mmas.schedule.Hold`. It must clear the other robots'
  overlapping intervals, and every interval placed later must clear it. If a task's
  hold cannot clear, the whole task is placed again from the next candidate start of
  its pick (the continuous form of ``Schedule`` pushing a task one step later).
* A robot idle *between* tasks stands at its standby pose, which the sequencer
  assumes clear of the other arms (the paper's rule, as in ``Schedule``): not checked.
* Turn-taking coordination (``yields``): a pick collides with the other arm's empty
  return to standby almost always, and often with its place, because the standby
  poses sit at the shelf's opening, in the picking arm's way. Delays alone would then
  hold every pick until the other arm is back. So the last task's place and return
  are placed *provisionally*; when the next task is given to another robot, they may
  yield to it. Each way is tried on a copy of the timeline, and the one with the
  smallest makespan is kept (ties: the earliest end of the new carry-out, then the
  first tried):

  - delays alone: the new task is placed after everything, each action at its first
    clear start;
  - ``"return"`` yields: the new task's pick and carry-out are placed first while the
    returning arm holds its place-end pose at the slot (a hold both must clear; as far
    as they know, the arm is still there when they end), then the return again at its
    earliest clear start after the place, then the new task's place and return;
  - ``"place"`` yields: the same, but the arm holds its carry-out's end pose at
    standby, the object in hand, and its place and return are placed again after the
    new carry-out. The pick runs while the shelf is free, which is the bottleneck
    (``lower_bound``), and the arm outside waits instead.

  A way is tried only while the new pick can start before the yielding action would
  have ended (later, the arm would have been through anyway). A task by the same robot
  leaves the last task as placed. The yielding actions start after the last carry-out
  ended, so nothing before :attr:`Timeline.fixed_time` moves.

Makespan = the end of the last interval placed, the provisional return included, so
the increments :meth:`Timeline.add_task` returns add up to it. Without ``conflict``
the timeline is the event-driven (earliest-start) schedule of the precedence
constraints above, which ``Schedule``'s steps also satisfy; so its makespan is never
above ``Schedule``'s for the same tasks, and every start is the earliest any schedule
of those constraints allows (what :meth:`Timeline.conflict_delay` measures against).
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

from dual_retrieval_env.mmas.schedule import (
    TASK_ACTIONS,
    Action,
    ConflictFn,
    hold_action,
    idle_fraction,
    makespan_lower_bound,
    task_durations,
)
from dual_retrieval_env.world.pairs import Pair

#: ``conflict(a, start_a, b, start_b) -> bool``: True when action ``a`` run from
#: ``start_a`` and action ``b`` (of another robot) run from ``start_b`` collide during
#: the time both run. Either may be a ``"wait"`` action (a :class:`Hold` payload) whose
#: duration is the length of the hold.
OffsetConflictFn = Callable[[Action, float, Action, float], bool]


def overlap_conflict(conflict: ConflictFn) -> OffsetConflictFn:
    """A step predicate (``Schedule``'s ``conflict(a, b)``) in the timeline's form.

    The step predicate judges two actions started together; the timeline only asks about
    actions that overlap in time, at any offset. Taking the step verdict for every offset
    is exact for predicates that ignore timing (such as the time model's
    ``actions_conflict``, a rule of kinds and geometry) and an assumption otherwise.

    Args:
        conflict: ``conflict(a, b) -> bool`` of two actions of different robots.

    Returns:
        ``conflict(a, start_a, b, start_b)``, which ignores the start times.
    """
    return lambda a, start_a, b, start_b: conflict(a, b)


class Placed(NamedTuple):
    """One interval of the timeline: an action, or a robot's hold between two actions.

    Attributes:
        robot: Robot index.
        kind: "pick", "standby", "place", or "wait" for a hold.
        obj: The object of the task the interval belongs to.
        start: Start time (s).
        end: End time (s).
        task: Index of the task (in execution order).
        action: The :class:`~dual_retrieval_env.mmas.schedule.Action` run (a hold's has
            kind "wait", its length as duration and a :class:`Hold` payload).
    """

    robot: int
    kind: str
    obj: int
    start: float
    end: float
    task: int
    action: Action


class _OpenHold(NamedTuple):
    """A yielding robot's held pose while the new task goes first (its end is not known yet)."""

    before: Action
    after: Action
    start: float

    def until(self, end: float) -> Action:
        """The hold as long as needed to reach ``end`` (the end of what it is checked against)."""
        return hold_action(self.before, self.after, end - self.start)


class _Yield(NamedTuple):
    """One way for the last task's robot to make way for a new task of another robot.

    Attributes:
        robot: The yielding robot.
        keep: How many of its intervals stay placed.
        before: The action whose end pose it holds while the new task goes first.
        start: When that hold starts (the end of ``before``).
        until: Yielding is tried only for new picks starting before this (s).
        actions: Its actions placed again after the new carry-out.
    """

    robot: int
    keep: int
    before: Action
    start: float
    until: float
    actions: tuple[Action, ...]


#: The yielding orders :class:`Timeline` tries, in order (module docs).
YIELDS: tuple[str, ...] = ("return", "place")


class Timeline:
    """An online asynchronous MMAS timeline for any number of robots (module docs).

    Args:
        num_robots: Number of robots.
        conflict: ``conflict(a, start_a, b, start_b) -> bool`` (:data:`OffsetConflictFn`),
            True when two actions of different robots collide at those start times.
            None: never (the event-driven timeline of the precedence constraints).
        resolution: Spacing (s) of the candidate start times scanned after an action's
            ready time, besides the other robots' end times.
        yields: The yielding orders tried when a task follows another robot's
            (:data:`YIELDS`, module docs): ``"return"``, its return waits at the slot;
            ``"place"``, its place and return wait at standby. Empty: delays alone, every
            action placed once, in task order.

    Attributes:
        num_robots: Number of robots.
        conflict: The collision predicate, or None.
        resolution: Candidate spacing (s).
        yields: The yielding orders tried.
        tasks: ``(robot, obj)`` pairs in execution order.
        abandoned: Indices of tasks whose object was dropped during its carry-out.
    """

    def __init__(
        self,
        num_robots: int,
        conflict: OffsetConflictFn | None = None,
        *,
        resolution: float = 0.1,
        yields: Sequence[str] = YIELDS,
    ) -> None:
        if num_robots < 1:
            raise ValueError(f"num_robots must be >= 1, got {num_robots}")
        if not (math.isfinite(resolution) and resolution > 0):
            raise ValueError(f"resolution must be a positive number of seconds, got {resolution}")
        self.num_robots = num_robots
        self.conflict = conflict
        self.resolution = float(resolution)
        unknown = [w for w in yields if w not in YIELDS]
        if unknown or len(set(yields)) != len(yields):
            raise ValueError(f"yields must be distinct names from {YIELDS}, got {tuple(yields)}")
        self.yields = tuple(yields)
        # Conflict verdicts of the current add_task, by (id(a), start_a, id(b), start_b):
        # its ways re-check the same pairs. Values keep a and b alive, so ids stay theirs.
        self._memo: dict[tuple[int, float, int, float], tuple[bool, Action, Action]] = {}
        self.tasks: list[Pair] = []
        self.abandoned: set[int] = set()
        self._durations: list[tuple[float, ...]] = []  # per task, for the bounds and the unchecked replay
        self._exits: list[float | None] = []  # per task, its shelf_exit (same use)
        # Per robot, its intervals in time order (they never overlap, so starts and ends
        # are both sorted) and their end times, for bisecting to the overlapping ones.
        self._items: list[list[Placed]] = [[] for _ in range(num_robots)]
        self._ends: list[list[float]] = [[] for _ in range(num_robots)]
        self._shelf_free = 0.0  # when the last carried-out object left the shelf

    def copy(self) -> Timeline:
        """An independent copy that can be extended without touching this one.

        Intervals and actions are immutable, so only the per-robot lists and the task
        records are copied (planners fork a timeline once per search node).
        """
        new = Timeline.__new__(Timeline)
        new.num_robots, new.conflict = self.num_robots, self.conflict
        new.resolution, new.yields, new._memo = self.resolution, self.yields, {}
        new.tasks = list(self.tasks)
        new.abandoned = set(self.abandoned)
        new._durations = list(self._durations)
        new._exits = list(self._exits)
        new._items = [list(items) for items in self._items]
        new._ends = [list(ends) for ends in self._ends]
        new._shelf_free = self._shelf_free
        return new

    # -- building ------------------------------------------------------------------
    @property
    def makespan(self) -> float:
        """The end of the last action placed (s), the provisional return included."""
        return max((ends[-1] for ends in self._ends if ends), default=0.0)

    @property
    def fixed_time(self) -> float:
        """The time before which no later task places or moves anything (s).

        A later task's pick waits for the last object to have left the shelf, and what
        yields (the last task's place and return) starts after the end of that task's
        carry-out; so what starts before this time is final (it may be executed now), as
        ``Schedule.fixed_steps``.
        """
        return self._shelf_free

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
            shelf_exit: When the object has left the shelf, in seconds into the
                carry-out (module docs); None: at the carry-out's end.

        Returns:
            How much the makespan changed (s); the increments add up to the makespan. It
            is never negative without ``conflict`` or ``yields``. A yielding
            return may start earlier than it did (the new task's end times are new
            candidate starts), so with both an increment can in principle be negative.

        Raises:
            ValueError: If the robot is out of range, the durations are not four finite
                non-negative numbers, the motions are not four payloads, or
                ``shelf_exit`` is not a number in [0, the carry-out's duration].
        """
        durations = task_durations(self.num_robots, robot, durations)
        exit_after = _exit_after(durations, shelf_exit)
        if motions is None:
            motions = (None,) * len(TASK_ACTIONS)
        elif len(motions) != len(TASK_ACTIONS):
            raise ValueError(f"motions must be {len(TASK_ACTIONS)} payloads, got {len(motions)}")
        before = self.makespan
        task = len(self.tasks)
        actions = [Action(robot, kind, obj, d, task, m) for kind, d, m in zip(TASK_ACTIONS, durations, motions)]
        if self.conflict is None:
            self._place_unchecked(actions)
        else:
            self._place_coordinated(actions)
            self._memo.clear()
        carry_out = actions[1]
        start = next(p.start for p in reversed(self._items[robot]) if p.action is carry_out)
        self._shelf_free = start + exit_after
        self.tasks.append(Pair(robot, obj))
        self._durations.append(durations)
        self._exits.append(shelf_exit)
        return self.makespan - before

    def abandon_last(self) -> None:
        """Forget the last task's actions after its carry-out (its object was dropped).

        Its pick and carry-out stay (they were executed); its place and return, and the
        holds before them, are removed, and the robot is free again from the carry-out's
        end. The task stays in :attr:`tasks`, its index in :attr:`abandoned`, so task
        indices are never reused.

        Raises:
            ValueError: If there is no task, or the last one is already abandoned.
        """
        task = len(self.tasks) - 1
        if task < 0 or task in self.abandoned:
            raise ValueError("no task to abandon: the timeline is empty or its last task is already abandoned")
        robot = self.tasks[-1].robot
        items = self._items[robot]
        n = len(items)
        while items[n - 1].kind != "place":  # the return and the hold before it
            n -= 1
        n -= 1  # the place
        if items[n - 1].kind == "wait":  # the hold after the carry-out
            n -= 1
        self._truncate(robot, n)
        self.abandoned.add(task)

    # -- analysis ------------------------------------------------------------------
    def gantt(self) -> list[tuple[int, str, int, float, float]]:
        """Gantt rows (robot, kind, obj, start, end) of the actions (no holds), by start then robot."""
        rows = [(p.robot, p.kind, p.obj, p.start, p.end) for items in self._items for p in items if p.kind != "wait"]
        rows.sort(key=lambda row: (row[3], row[0]))  # stable: a robot's zero-length actions keep their order
        return rows

    @property
    def timeline(self) -> list[Placed]:
        """Every placed interval, the ``"wait"`` holds included, by start then robot."""
        placed = [p for items in self._items for p in items]
        placed.sort(key=lambda p: (p.start, p.robot))
        return placed

    def parallel_time(self) -> float:
        """Seconds during which more than one robot runs an action (holds do not count)."""
        events = [
            event
            for items in self._items
            for p in items
            if p.kind != "wait" and p.end > p.start
            for event in ((p.start, 1), (p.end, -1))
        ]
        events.sort()  # at equal times ends (-1) come first: touching actions do not overlap
        total, running, last = 0.0, 0, 0.0
        for t, change in events:
            if running > 1:
                total += t - last
            running += change
            last = t
        return total

    def idle_fraction(self) -> float:
        """Arm time spent waiting (holds and idle time between tasks), as in
        :meth:`Schedule.idle_fraction <dual_retrieval_env.mmas.schedule.Schedule.idle_fraction>`."""
        busy = sum(p.end - p.start for items in self._items for p in items if p.kind != "wait")
        return idle_fraction(self.num_robots, self.makespan, busy)

    def conflict_delay(self) -> float:
        """How much the conflicts cost: the makespan minus that of the same tasks unchecked.

        The same tasks (durations, order, robots, abandoned ones) placed with
        ``conflict=None``, whose starts are the earliest the precedence constraints
        allow; so the delay is never negative.
        """
        unchecked = Timeline(self.num_robots, resolution=self.resolution)
        for k, ((robot, obj), durations, out) in enumerate(zip(self.tasks, self._durations, self._exits)):
            unchecked.add_task(robot, obj, durations, shelf_exit=out)
            if k in self.abandoned:
                unchecked.abandon_last()
        return self.makespan - unchecked.makespan

    def lower_bound(self) -> float:
        """:func:`~dual_retrieval_env.mmas.schedule.makespan_lower_bound` of these tasks."""
        return makespan_lower_bound(self.num_robots, self.tasks, self._durations, self.abandoned, self._exits)

    # -- placement -----------------------------------------------------------------
    def _ready(self, robot: int) -> float:
        """When a new task's pick may start: the robot is free and the shelf rule holds."""
        ends = self._ends[robot]
        return max(ends[-1] if ends else 0.0, self._shelf_free)

    def _place_unchecked(self, actions: Sequence[Action]) -> None:
        """Without ``conflict`` every action starts as its robot and the shelf allow."""
        t = self._ready(actions[0].robot)
        for a in actions:
            t = self._append(a, t, t + a.duration)

    def _place_checked(self, actions: Sequence[Action]) -> None:
        """Place a task with delays alone; if a hold cannot clear, try the pick's next candidate."""
        robot = actions[0].robot
        ready = lo = self._ready(robot)
        while True:  # ends: once the pick starts past the other robots' intervals, nothing overlaps
            placed, pick_start = self._place_chain(actions, None, ready, lo, None)
            if placed:
                return
            lo = self._next_candidate(robot, ready, pick_start)

    def _place_coordinated(self, actions: Sequence[Action]) -> None:
        """Place a task by delays alone and by every yielding order open to it; keep the best.

        Each way is tried on a copy; the one with the smallest makespan is kept, ties to
        the earliest end of the new carry-out, then to the first tried (delays alone
        first). With nothing that may yield, delays alone are placed here directly.
        """
        ways = self._yields(actions[0].robot)
        if not ways:
            self._place_checked(actions)
            return
        best, best_score = None, None
        for way in (None, *ways):
            trial = self.copy()
            trial._memo = self._memo
            if way is None:
                trial._place_checked(actions)
            elif not trial._try_yield(actions, way):
                continue
            score = trial._score(actions)
            if best is None or score < best_score:
                best, best_score = trial, score
        self._items, self._ends = best._items, best._ends

    def _score(self, actions: Sequence[Action]) -> tuple[float, float]:
        """(makespan, end of the new task's carry-out): what :meth:`_place_coordinated` minimises."""
        carry_out = actions[1]
        return self.makespan, next(p.end for p in reversed(self._items[carry_out.robot]) if p.action is carry_out)

    def _yields(self, robot: int) -> list[_Yield]:
        """The ways the last task's robot can make way for a new task of ``robot`` (module docs)."""
        if not self.yields or not self.tasks:
            return []
        last = len(self.tasks) - 1
        other = self.tasks[-1].robot
        if other == robot or last in self.abandoned:
            return []
        items = self._items[other]
        # The last task's intervals, from its end: return, [hold], place, [hold], carry-out.
        k_ret = len(items) - 1
        k_place = k_ret - (2 if items[k_ret - 1].kind == "wait" else 1)
        k_carry = k_place - (2 if items[k_place - 1].kind == "wait" else 1)
        place, ret, carry = items[k_place], items[k_ret], items[k_carry]
        ways = {
            "return": _Yield(other, k_place + 1, place.action, place.end, ret.end, (ret.action,)),
            "place": _Yield(other, k_carry + 1, carry.action, carry.end, place.end, (place.action, ret.action)),
        }
        return [ways[w] for w in self.yields]

    def _try_yield(self, actions: Sequence[Action], way: _Yield) -> bool:
        """The yielding order from each candidate pick start before ``way.until``; False: none fits.

        The yielding robot's actions from ``way.actions`` on are taken off; the new task's
        pick and carry-out are placed while that robot holds the pose ``way.before``
        ended in (a hold both must clear), then the yielding actions again at their
        earliest clear starts, then the new task's place and return.
        """
        self._truncate(way.robot, way.keep)
        robot = actions[0].robot
        mark = len(self._items[robot])
        held = _OpenHold(way.before, way.actions[0], way.start)
        ready = lo = self._ready(robot)
        while True:
            placed, pick_start = self._place_chain(actions[:2], None, ready, lo, held)
            if pick_start >= way.until:  # the arm would have been through by then: yielding gains nothing
                self._truncate(robot, mark)
                return False
            if placed and self._place_after_yield(actions, way):
                return True
            self._truncate(robot, mark)
            lo = self._next_candidate(robot, ready, pick_start)

    def _place_after_yield(self, actions: Sequence[Action], way: _Yield) -> bool:
        """After the new pick and carry-out: the yielding actions again, then the new place and return."""
        placed, _ = self._place_chain(way.actions, way.before, way.start, way.start, None)
        if not placed:
            return False
        carry_out_end = self._ends[actions[0].robot][-1]
        placed, _ = self._place_chain(actions[2:], actions[1], carry_out_end, carry_out_end, None)
        if not placed:
            self._truncate(way.robot, way.keep)
        return placed

    def _place_chain(
        self, actions: Sequence[Action], prev: Action | None, ready: float, lo: float, held: _OpenHold | None
    ) -> tuple[bool, float]:
        """Place consecutive actions of one robot, each at its first clear start.

        The first action scans its candidates from ``ready`` (the robot's) on, starting at
        ``lo``; each later one from the end of the one before. A delay after ``prev`` or
        after an action of ``actions`` (same task) is a hold, placed only if it clears.

        Returns:
            (placed, the first action's start); if not placed, nothing is left placed
            and the start is that of the failed try (infinite if none was clear).
        """
        robot = actions[0].robot
        mark = len(self._items[robot])
        first = math.inf
        for k, a in enumerate(actions):
            t = self._first_clear(a, ready, lo if k == 0 else ready, held)
            if t is None:
                break
            if k == 0:
                first = t
            if t > ready and prev is not None:
                hold = hold_action(prev, a, t - ready)
                if not self._clear(hold, ready, held):
                    break
                self._append(hold, ready, t)
            prev, ready = a, self._append(a, t, t + a.duration)
        else:
            return True, first
        self._truncate(robot, mark)
        return False, first

    def _first_clear(self, action: Action, ready: float, lo: float, held: _OpenHold | None) -> float | None:
        """The first candidate start from ``lo`` (on ``ready``'s grid) where ``action`` clears.

        None only with ``held``: past the other robots' intervals only the open hold can
        still conflict, and it never ends.
        """
        t = lo
        if self._clear(action, t, held):
            return t
        horizon = max((ends[-1] for q, ends in enumerate(self._ends) if q != action.robot and ends), default=0.0)
        while t < horizon:  # the horizon is itself a candidate, where only ``held`` overlaps
            t = self._next_candidate(action.robot, ready, t)
            if self._clear(action, t, held):
                return t
        return None

    def _next_candidate(self, robot: int, ready: float, t: float) -> float:
        """The first candidate after ``t``: the next ``ready + k * resolution`` or other robot's end."""
        res = self.resolution
        k = math.floor((t - ready) / res) + 1
        while k > 1 and ready + (k - 1) * res > t:  # guard the rounding of the division
            k -= 1
        while ready + k * res <= t:
            k += 1
        c = ready + k * res
        for q, ends in enumerate(self._ends):
            if q != robot:
                i = bisect_right(ends, t)
                if i < len(ends) and ends[i] < c:
                    c = ends[i]
        return c

    def _clear(self, action: Action, start: float, held: _OpenHold | None) -> bool:
        """Whether ``action`` from ``start`` clears every overlapping interval of the other robots."""
        end = start + action.duration
        conflict = self.conflict
        if end <= start or conflict is None:
            return True
        for q in range(self.num_robots):
            if q == action.robot:
                continue
            items = self._items[q]
            # Bisect to the first interval ending after ``start``; only those starting
            # before ``end`` overlap (a robot's intervals are sorted and disjoint).
            for i in range(bisect_right(self._ends[q], start), len(items)):
                b = items[i]
                if b.start >= end:
                    break
                if b.end > b.start and self._conflict(action, start, b.action, b.start):
                    return False
        return held is None or end <= held.start or not conflict(action, start, held.until(end), held.start)

    def _conflict(self, a: Action, start_a: float, b: Action, start_b: float) -> bool:
        """``conflict``, remembered for the current :meth:`add_task` (module docs)."""
        key = (id(a), start_a, id(b), start_b)
        hit = self._memo.get(key)
        if hit is None:
            hit = self._memo[key] = (self.conflict(a, start_a, b, start_b), a, b)
        return hit[0]

    def _append(self, action: Action, start: float, end: float) -> float:
        """Put ``action`` at [start, end) after its robot's last interval; return ``end``."""
        self._items[action.robot].append(Placed(action.robot, action.kind, action.obj, start, end, action.task, action))
        self._ends[action.robot].append(end)
        return end

    def _truncate(self, robot: int, n: int) -> None:
        """Keep the robot's first ``n`` intervals."""
        del self._items[robot][n:]
        del self._ends[robot][n:]


def _exit_after(durations: Sequence[float], shelf_exit: float | None) -> float:
    """Seconds into the carry-out after which the shelf is free (checks ``shelf_exit``)."""
    carry_out = durations[1]
    if shelf_exit is None:
        return carry_out
    if not (isinstance(shelf_exit, (int, float)) and math.isfinite(shelf_exit) and shelf_exit >= 0.0):
        raise ValueError(f"shelf_exit must be a finite number of seconds >= 0, got {shelf_exit!r}")
    if shelf_exit > carry_out + 1e-9:
        raise ValueError(f"shelf_exit {shelf_exit} s is past the end of the carry-out ({carry_out} s)")
    return min(float(shelf_exit), carry_out)

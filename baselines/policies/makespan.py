"""Makespan search: uniform-cost search over allocations for the MMAS makespan.

The paper's Search (:mod:`baselines.policies.search`) maximises turn-taking as a proxy for
the makespan. :class:`MakespanSearchPolicy` searches the *same tree* -- two initial
nodes, one per robot's relocation plan; a child relocates the node's next planned
object, recomputed with :func:`~dual_retrieval_env.tgraph.relocation_plan` for the
node's initial robot, by each robot that can access it -- but its cost is the
makespan itself:

    g(n) = makespan of the MMAS schedule of the tasks executed so far followed by
           the node's tasks,

in the schedule the env runs (``info["schedule_mode"]``, or the policy's
``schedule``): the synchronised :class:`~dual_retrieval_env.mmas.schedule.Schedule`
(``"sync"``, ``DualRetrieval-v0``) or
the continuous-time :class:`~dual_retrieval_env.mmas.timeline.Timeline` (``"async"``,
``DualRetrieval-v1``, with geometric mode's conflict rule as a time window,
:func:`~dual_retrieval_env.mmas.time_model.actions_conflict_at`), with the durations
of the geometry-only :class:`~dual_retrieval_env.mmas.time_model.TimeModel` (the one
``motion="geometric"`` executes with), at ``speed`` (default 1.0), place slot =
the number of tasks that robot has already done. A task's durations depend only on
the node's scene (fixed by the initial robot and the depth), the robot and its
slot, so they are memoised per (initial robot, depth, robot, slot).

Optimality. An added task never shortens a synchronised schedule, so g never
decreases along a path; with the goal check on expansion (as in Search), the first
goal expanded has the minimal time-model makespan over every allocation of the tree.
Ties go to the node generated first. In ``motion="geometric"`` the env uses exactly
this time model and sequencer, so the episode makespan equals ``Allocation.cost``
when no replanning happens, and it is never larger than Search's (whose allocation
lies in the same tree). In ``motion="planned"`` the real trajectory durations differ
and the sequencer may serialise colliding actions, so the model's optimum is an
estimate. A timeline's increment can in principle be negative (a yielding return may
start earlier than it was placed, :meth:`Timeline.add_task`), and then the first goal
could miss a better one; on the 14 scenes of ``tests/test_makespan.py`` and 40 more
sampled at N = 12 and 20 it is the brute-force optimum of the tree under async too.

Search time under async (geometric mode, N = 20, 30 instances, seed 0; ``dual-retrieval
bench --policies makespan search --n-objects 20 --episodes 30 --motion geometric``):
22 ms of allocation time per episode on average, 46 ms at most, against 18 and 95 ms
under sync (``--schedule sync``), on a shared 2-core machine. Of the 0.9 s the 30
searches take under cProfile, 0.3 s go to the timelines' ``add_task`` and most of the
rest to the time model's durations and the T-graph's access queries. That is far
below a second per decision, so the search needs no bound on the remaining work (an
A* heuristic) to stay fast.

Node state. Each node stores its schedule; a child forks the parent's schedule
(:meth:`Schedule.copy`, copying only the steps and counters) and appends one task. Profiled
on the deepest of 400 sampled N = 16/20 scenes (7 tasks, 77 nodes): 25 ms per
search with forks against 36 ms when every node replays its task list; most of the
time goes to the time model's access paths (memoised) and the T-graph queries, so
the search costs about 1.5x Search's per-episode TAMP time in the benchmark.

The tree is the paper's (narrow) one: the next object always comes from the node's
initial robot's plan. A wider tree (the next object of *either* robot's current
plan) is not implemented: the state would depend on the whole set of removed
objects, not on (initial robot, depth), so the shared tree code and its memoisation
would not carry over. An exhaustive check on the 90 tgraph benchmark scenes
(N = 12/16/20, 30 each) found the wider tree shorter in only 2 of them (by 1.35 s
and 0.06 s), since the sampled plans are short (2-3 tasks on average).

Replanning mid-episode. The policy records the tasks it sees executed (the object
of its last action has left the shelf) with their time-model durations on the
scene they were executed in. A replan starts from a schedule replaying those tasks,
so g is the predicted makespan of the whole episode and the place slots continue
where they are. If the record does not explain the scene (e.g. the policy joined an
episode already under way), the executed prefix is unknown and the replan starts
from an empty schedule (slots 0).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from baselines.policies.search import DEFAULT_MAX_NODES, Allocation, PlanChain, PlannedPolicy, uniform_cost_search
from baselines.policies.turn import Turn
from dual_retrieval_env.env import SCHEDULES
from dual_retrieval_env.mmas.schedule import ConflictFn, Schedule, bound_gap
from dual_retrieval_env.mmas.time_model import TimeModel, actions_conflict, actions_conflict_at, task_motions
from dual_retrieval_env.mmas.timeline import OffsetConflictFn, Timeline
from dual_retrieval_env.world.pairs import ActionCodec
from dual_retrieval_env.world.scene import Scene

#: An executed task: (robot, object, durations of pick, standby, place, standby), and
#: optionally its motion payloads (:func:`~dual_retrieval_env.mmas.time_model.task_motions`) for the conflict rule
#: and its shelf exit (seconds into the carry-out, :meth:`TimeModel.shelf_exit`) for the timeline.
Task = tuple
#: What a makespan is predicted with: the synchronised :class:`Schedule` or the :class:`Timeline`.
Sequencer = Schedule | Timeline


def replay(
    num_robots: int,
    tasks: Sequence[Task],
    conflict: ConflictFn | OffsetConflictFn | None = None,
    schedule: str = "sync",
) -> Sequencer:
    """The MMAS schedule of ``tasks`` in order (no conflicts, or ``conflict``).

    Args:
        num_robots: Number of robots.
        tasks: The tasks, in order, with their durations (and motion payloads, shelf exits).
        conflict: ``conflict(a, b)`` for ``"sync"``, ``conflict(a, start_a, b, start_b)``
            for ``"async"``; None: no conflicts.
        schedule: ``"sync"`` (a :class:`Schedule`) or ``"async"`` (a :class:`Timeline`,
            as the env's: its default resolution and yielding orders).
    """
    sequencer = Schedule(num_robots, conflict) if schedule == "sync" else Timeline(num_robots, conflict)
    for robot, obj, durations, *rest in tasks:
        sequencer.add_task(robot, obj, durations, *rest[:2])
    return sequencer


def geometric_conflict(scene: Scene, schedule: str) -> ConflictFn | OffsetConflictFn:
    """Geometric mode's conflict rule on ``scene``'s bases in the form ``schedule`` asks for.

    ``"sync"``: :func:`~dual_retrieval_env.mmas.time_model.actions_conflict` of two
    actions in one step; ``"async"``: the same rule as a time window,
    :func:`~dual_retrieval_env.mmas.time_model.actions_conflict_at`.
    """
    if schedule == "sync":
        return lambda a, b: actions_conflict(scene, a, b)
    return lambda a, start_a, b, start_b: actions_conflict_at(scene, a, start_a, b, start_b)


def check_schedule(schedule: str | None) -> str | None:
    """``schedule`` if it is None or one of the env's schedules.

    Raises:
        ValueError: Otherwise, naming it and the valid values.
    """
    if schedule is not None and schedule not in SCHEDULES:
        raise ValueError(f"schedule must be one of {list(SCHEDULES)} or None, got {schedule!r}")
    return schedule


class MakespanCost:
    """The MMAS makespan under the time model, as a :class:`~baselines.policies.search.CostModel`.

    Args:
        num_robots: Number of robots.
        prefix: Tasks already executed, in order, with their durations.
        time_model: Durations of the tasks; the default :class:`TimeModel` if None.
        speed: The speed factor of the durations.
        scene: The episode's scene: its bases give geometric mode's conflict rule
            (:func:`geometric_conflict`), so the predicted makespan is the one geometric
            mode executes. None: no conflicts.
        schedule: The env's schedule: ``"sync"`` (a :class:`Schedule` per node) or
            ``"async"`` (a :class:`Timeline` per node).
    """

    def __init__(
        self,
        num_robots: int,
        prefix: Sequence[Task] = (),
        time_model: TimeModel | None = None,
        speed: float = 1.0,
        scene: Scene | None = None,
        schedule: str = "sync",
    ) -> None:
        self.time_model = time_model or TimeModel()
        self.speed = float(speed)
        self.conflict = None if scene is None else geometric_conflict(scene, schedule)
        self.start = replay(num_robots, prefix, self.conflict, schedule)
        self.slots = tuple(sum(1 for t in prefix if t[0] == k) for k in range(num_robots))
        self._durations: dict[tuple[int, int, int, int], tuple] = {}  # -> (durations, motions, shelf exit)

    def initial(self, chain: PlanChain, root: int) -> tuple[float, tuple[Sequencer, tuple[int, ...]]]:
        """The executed prefix's makespan; the state is (schedule, slots)."""
        return self.start.makespan, (self.start, self.slots)

    def child(
        self, chain: PlanChain, root: int, depth: int, g: float, state: tuple[Sequencer, tuple[int, ...]], robot: int
    ) -> tuple[float, tuple[Sequencer, tuple[int, ...]]]:
        """Fork the schedule and append the node's next object done by ``robot``."""
        schedule, slots = state
        obj = chain.next_object(root, depth)
        key = (root, depth, robot, slots[robot])
        if key not in self._durations:
            scene_at = chain.state(root, depth)
            durations, out = self.time_model.task_timing(scene_at, robot, obj, slots[robot], self.speed)
            self._durations[key] = (durations, task_motions(scene_at, robot, obj, slots[robot]), out)
        schedule = schedule.copy()
        schedule.add_task(robot, obj, *self._durations[key])
        slots = slots[:robot] + (slots[robot] + 1,) + slots[robot + 1 :]
        return schedule.makespan, (schedule, slots)

    def value(self, g: float) -> float:
        """The makespan itself."""
        return g


def makespan_allocation(
    scene: Scene,
    plans: Sequence[Sequence[int]] | None = None,
    prefix: Sequence[Task] = (),
    time_model: TimeModel | None = None,
    speed: float = 1.0,
    max_nodes: int = DEFAULT_MAX_NODES,
    schedule: str = "sync",
) -> tuple[Allocation | None, int, int]:
    """Uniform-cost search for the allocation of minimal time-model makespan.

    Args:
        scene: The current scene (removed objects and failed pairs included).
        plans: Each robot's relocation plan O^r_R; computed with the T-graph if None.
        prefix: Tasks already executed this episode, in order, with their durations.
        time_model: The duration model; the default :class:`TimeModel` if None.
        speed: The speed factor of the durations.
        max_nodes: Bound on generated nodes.
        schedule: The env's schedule, ``"sync"`` or ``"async"``.

    Returns:
        ``(allocation, nodes_generated, nodes_expanded)``; ``allocation.cost`` is the
        predicted makespan of the whole episode (prefix included) and
        ``allocation.state`` its (schedule, slots). None when no goal was found within
        ``max_nodes``.
    """
    cost = MakespanCost(scene.num_robots, prefix, time_model, speed, scene, check_schedule(schedule) or "sync")
    return uniform_cost_search(scene, cost, plans, max_nodes)


class MakespanSearchPolicy(PlannedPolicy):
    """Plan the makespan-minimal allocation up front, then emit it task by task.

    Replans like :class:`~baselines.policies.search.SearchPolicy` (after a motion failure, an
    unexpected scene, or a masked next action) and uses Greedy when the search fails
    or exceeds ``max_nodes``. Replans start from the executed tasks (module docs).

    The schedule it predicts makespans with is the env's: ``info["schedule_mode"]``
    (``"sync"`` when the info has no such key), unless ``schedule`` overrides it.

    Args:
        max_nodes: Bound on generated nodes per search.
        speed: Speed factor of the time-model durations.
        time_model: The duration model; the default :class:`TimeModel` if None.
        schedule: ``"sync"`` or ``"async"``; None: the env's (``info["schedule_mode"]``).

    Attributes:
        stats: As SearchPolicy's (``nodes_generated``, ``nodes_expanded``,
            ``searches``, ``replans``, ``search_time``, ``greedy_turns``), plus, of the
            last allocation found, ``predicted_makespan`` (its cost), ``lower_bound``
            (``lower_bound()`` of its schedule: no schedule of those tasks is shorter)
            and ``bound_gap`` (``predicted_makespan / lower_bound - 1``,
            :func:`~dual_retrieval_env.mmas.schedule.bound_gap`).
        allocation: The last allocation found; ``cost`` is its predicted makespan.
        executed: The executed tasks recorded so far, with their durations.
    """

    name = "makespan"

    def __init__(
        self,
        max_nodes: int = DEFAULT_MAX_NODES,
        speed: float = 1.0,
        time_model: TimeModel | None = None,
        schedule: str | None = None,
    ) -> None:
        if not speed > 0:
            raise ValueError(f"speed must be positive, got {speed!r}")
        self.speed = float(speed)
        self.time_model = time_model or TimeModel()
        self.schedule = check_schedule(schedule)
        self._mode = schedule or "sync"  # the schedule of the turn being decided
        super().__init__(max_nodes)

    def _reset_episode(self) -> None:
        super()._reset_episode()
        self.stats.update(predicted_makespan=0.0, lower_bound=0.0, bound_gap=0.0)
        self.executed: list[Task] = []
        self._known = True  # whether ``executed`` explains the scene's removed objects
        self._pending: tuple[Scene, int, int] | None = None

    def __call__(self, obs: Mapping[str, Any], info: Mapping[str, Any]) -> int:
        """The action for this turn, remembered to see next turn whether it was executed."""
        self._mode = self.schedule or info.get("schedule_mode") or "sync"
        action = super().__call__(obs, info)
        scene: Scene = info["scene"]
        codec = ActionCodec(len(info["action_mask"]) // scene.num_robots, scene.num_robots)
        obj, robot = codec.decode(action)
        self._pending = (scene, obj, robot)
        return action

    def choose(self, turn: Turn) -> int:
        self._record(turn.scene)
        return super().choose(turn)

    def _record(self, scene: Scene) -> None:
        """Append the last action's task to ``executed`` if it has been carried out."""
        pending, self._pending = self._pending, None
        if not scene.removed:  # a new episode (or nothing executed yet)
            self.executed, self._known, pending = [], True, None
        if pending is not None:
            before, obj, robot = pending
            if scene.removed == before.removed | {obj} and obj not in before.removed:
                slot = sum(1 for t in self.executed if t[0] == robot)
                try:
                    durations, out = self.time_model.task_timing(before, robot, obj, slot, self.speed)
                except ValueError:  # not accessible under the T-graph: unknown durations
                    self._known = False
                else:
                    self.executed.append((robot, obj, durations, task_motions(before, robot, obj, slot), out))
        if self._known and scene.removed != frozenset(t[1] for t in self.executed):
            self._known = False

    def _search(self, turn: Turn) -> tuple[Allocation | None, int, int]:
        prefix = self.executed if self._known else ()
        found = makespan_allocation(
            turn.scene, turn.plans, prefix, self.time_model, self.speed, self.max_nodes, self._mode
        )
        alloc = found[0]
        if alloc is not None:
            bound = alloc.state[0].lower_bound()
            self.stats.update(predicted_makespan=alloc.cost, lower_bound=bound, bound_gap=bound_gap(alloc.cost, bound))
        return found

    def __repr__(self) -> str:
        return f"MakespanSearchPolicy(max_nodes={self.max_nodes}, speed={self.speed}, schedule={self.schedule!r})"

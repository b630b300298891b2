"""Asynchronous MMAS (mmas/timeline.py): hand-derived timelines, then properties.

Times are derived by hand in the comments: a task's four durations are (pick, carry-out,
place, return); "r0: 0-2" means robot 0's action runs from 0 s to 2 s.
"""

from __future__ import annotations

import math
import zlib

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_schedule import _motions, _name  # payloads (robot, name) a fake predicate tells apart

from dual_retrieval_env.mmas.schedule import Hold, Schedule
from dual_retrieval_env.mmas.timeline import YIELDS, Placed, Timeline, overlap_conflict

UNIT = (1.0, 1.0, 1.0, 1.0)
LONG_PLACE = (2.0, 1.0, 3.0, 1.0)  # a place longer than the pick beside it: steps hide the difference


def build(allocation, durations=UNIT, conflict=None, num_robots=2, **kwargs):
    """A timeline of ``allocation`` [(robot, obj), ...] and the increments of its tasks."""
    t = Timeline(num_robots, conflict, **kwargs)
    incs = [t.add_task(r, o, durations, _motions(r)) for r, o in allocation]
    return t, incs


def schedule_makespan(allocation, durations, num_robots=2):
    """The synchronised Schedule's makespan of the same tasks."""
    s = Schedule(num_robots)
    for r, o in allocation:
        s.add_task(r, o, durations)
    return s.makespan


def rows(t, robot):
    """(kind, start, end) of every interval of ``robot``, holds included, in time order."""
    return [(p.kind, p.start, p.end) for p in t.timeline if p.robot == robot]


class Clashes:
    """A fake offset predicate: the named pairs collide whenever they overlap; records what it is asked."""

    def __init__(self, *clashes):
        self.clashes = {frozenset(c) for c in clashes}
        self.asked = []

    def __call__(self, a, start_a, b, start_b):
        pair = (_name(a), _name(b))
        self.asked.append(pair)
        return frozenset(pair) in self.clashes


# -- without conflicts: the event-driven timeline ----------------------------------------
def test_two_robots_alternating_give_the_event_driven_times():
    # LONG_PLACE = (2, 1, 3, 1), robots r0, r1, r0, r1. Each action starts when its robot is
    # free and (a pick) when the previous carry-out has ended:
    #   T0 r0: pick 0-2, carry 2-3, place 3-6, back 6-7           (shelf free at 3)
    #   T1 r1: pick 3-5 (waits for T0's carry-out), 5-6, 6-9, 9-10   (shelf free at 6)
    #   T2 r0: pick max(r0 free 7, shelf 6) = 7: 7-9, 9-10, 10-13, 13-14
    #   T3 r1: pick max(10, 10) = 10: 10-12, 12-13, 13-16, 16-17
    # Increments 7, 3, 4, 3. In steady state each robot is the bottleneck (its own 7 s task
    # every other task, 3.5 s a task), where the steps cost max(pick, place) + max(carry,
    # back) = 4 s a task: Schedule needs 2+1 + 3+1 + 3+1 + 3+1 + 3+1 = 19 s.
    allocation = [(0, 1), (1, 2), (0, 3), (1, 4)]
    t, incs = build(allocation, LONG_PLACE)
    starts = [[p.start for p in t.timeline if p.robot == r] for r in (0, 1)]
    assert starts == [[0, 2, 3, 6, 7, 9, 10, 13], [3, 5, 6, 9, 10, 12, 13, 16]]
    assert all(p.kind != "wait" for p in t.timeline)
    assert incs == [7.0, 3.0, 4.0, 3.0] and t.makespan == 17.0
    assert schedule_makespan(allocation, LONG_PLACE) == 19.0


@pytest.mark.parametrize(
    ("allocation", "unit", "long_place", "steps_long_place"),
    [
        # Fig. 4a, X_R = (r1, r2, r1). Unit actions: the same 8 s as the steps (tests/test_schedule.py).
        # LONG_PLACE: T0 r0 0-2, 2-3, 3-6, 6-7; T1 r1 3-5, 5-6, 6-9, 9-10; T2 r0 from max(7, 6):
        # 7-9, 9-10, 10-13, 13-14 -> 14 s. Steps: 2 + 1 + 3 + 1 + 3 + 1 + 3 + 1 = 15 s.
        ([(0, 1), (1, 3), (0, 9)], 8.0, 14.0, 15.0),
        # Fig. 4b, X_R = (r1, r2, r2). Unit: 10 s as the steps. LONG_PLACE: T2 r1 from max(10, 6):
        # 10-12, 12-13, 13-16, 16-17 -> 17 s. Steps: 2 + 1 + 3 + 1 + 3 + 1 + 2 + 1 + 3 + 1 = 18 s.
        ([(0, 1), (1, 3), (1, 9)], 10.0, 17.0, 18.0),
    ],
)
def test_fig4_retimed_asynchronously(allocation, unit, long_place, steps_long_place):
    assert build(allocation)[0].makespan == unit == schedule_makespan(allocation, UNIT)
    t, incs = build(allocation, LONG_PLACE)
    assert t.makespan == long_place and math.isclose(sum(incs), long_place)
    assert schedule_makespan(allocation, LONG_PLACE) == steps_long_place


def test_three_robots_reach_the_shelf_chain():
    # (1, 1, 2, 2), robots r0, r1, r2, r0: every pick waits only for the shelf.
    #   T0 r0 0-1, 1-2, 2-4, 4-6; T1 r1 2-3, 3-4, 4-6, 6-8; T2 r2 4-5, 5-6, 6-8, 8-10;
    #   T3 r0 from max(6, 6): 6-7, 7-8, 8-10, 10-12 -> 12 s = 4 x (1 + 1) + 2 + 2, the lower bound.
    t, _ = build([(0, 1), (1, 2), (2, 3), (0, 4)], (1.0, 1.0, 2.0, 2.0), num_robots=3)
    assert rows(t, 2) == [("pick", 4, 5), ("standby", 5, 6), ("place", 6, 8), ("standby", 8, 10)]
    assert t.makespan == 12.0 == t.lower_bound()


def test_single_robot_is_fully_serial():
    t, _ = build([(0, 1), (0, 3), (0, 9)])
    assert t.makespan == 12.0 and t.parallel_time() == 0.0 and t.idle_fraction() == 0.5


def test_parallel_time_and_idle_fraction():
    # LONG_PLACE, r0 then r1: r0 acts 0-7, r1 3-10, both 3-7 -> 4 s in parallel; 14 s of
    # actions in 2 x 10 robot-seconds -> idle 0.3.
    t, _ = build([(0, 1), (1, 2)], LONG_PLACE)
    assert t.parallel_time() == 4.0 and math.isclose(t.idle_fraction(), 0.3)
    empty = Timeline(2)
    assert empty.makespan == 0.0 and empty.idle_fraction() == 0.0 and empty.parallel_time() == 0.0


def test_gantt_and_timeline_rows():
    t, _ = build([(0, 1), (1, 2)], LONG_PLACE)
    gantt = t.gantt()
    assert gantt[:4] == [(0, "pick", 1, 0, 2), (0, "standby", 1, 2, 3), (0, "place", 1, 3, 6), (1, "pick", 2, 3, 5)]
    assert len(gantt) == 8 and max(end for *_, end in gantt) == t.makespan
    first = t.timeline[0]
    assert isinstance(first, Placed) and first.task == 0 and first.action.kind == "pick" and first.action.duration == 2


# -- conflicts: delays at the start, holds, the candidates (delays alone) ----------------
def test_the_first_clear_candidate_wins_grid_or_end_time():
    # UNIT: r0 places 2-3; r1's pick, ready at 2, collides with that place while they overlap.
    def pick_beside_place(a, start_a, b, start_b):
        return {a.kind, b.kind} == {"pick", "place"}

    # Resolution 0.7: candidates 2, 2.7 (grid, still overlapping), 3 (the place's end) -> 3.
    t, _ = build([(0, 1), (1, 2)], conflict=pick_beside_place, resolution=0.7, yields=())
    assert rows(t, 1)[0] == ("pick", 3.0, 4.0)

    # An offset rule: the pick only collides if it starts within 0.6 s of the place's start.
    def close_start(a, start_a, b, start_b):
        return pick_beside_place(a, start_a, b, start_b) and abs(start_a - start_b) < 0.6

    # Candidates 2 (offset 0), 2.7 (offset 0.7, clear) -> 2.7, before the place has ended.
    t, _ = build([(0, 1), (1, 2)], conflict=close_start, resolution=0.7, yields=())
    assert rows(t, 1)[0] == ("pick", 2.7, 3.7)


def test_delayed_carry_out_holds_the_grasp_pose_and_is_checked():
    # UNIT, no yielding: r1 picks 2-3; its carry-out collides with r0's back (3-4), so it
    # starts at 4 and r1 holds its grasp pose 3-4: a "wait" interval, checked against the back.
    fake = Clashes(("carry_out", "back"))
    t, _ = build([(0, 1), (1, 2)], conflict=fake, resolution=0.5, yields=())
    assert rows(t, 1) == [("pick", 2, 3), ("wait", 3, 4), ("standby", 4, 5), ("place", 5, 6), ("standby", 6, 7)]
    assert (("wait", "pick", "carry_out"), "back") in fake.asked
    hold = next(p.action for p in t.timeline if p.kind == "wait")
    assert hold.duration == 1.0 and hold.motion == Hold((1, "pick"), (1, "carry_out")) and hold.task == 1
    assert t.makespan == 7.0 and t.conflict_delay() == 1.0


def test_conflicting_hold_restarts_the_task_from_the_next_pick_candidate():
    # The held grasp pose collides with r0's back too. Picks at 2 and 2.5 would each hold
    # inside the shelf while r0 returns (3-4), so the task restarts until the pick starts
    # at 3 and the carry-out follows it without a hold.
    fake = Clashes(("carry_out", "back"), (("wait", "pick", "carry_out"), "back"))
    t, _ = build([(0, 1), (1, 2)], conflict=fake, resolution=0.5, yields=())
    assert rows(t, 1) == [("pick", 3, 4), ("standby", 4, 5), ("place", 5, 6), ("standby", 6, 7)]


def test_everything_conflicting_serialises():
    t, _ = build([(0, 1), (1, 3), (0, 9)], conflict=lambda *_: True)
    assert t.parallel_time() == 0.0 and t.makespan == 12.0
    # Unchecked the same tasks take 8 s (Fig. 4a); the shelf chain 3 x 2 + 2 = 8 s bounds both.
    assert t.conflict_delay() == 4.0 and t.lower_bound() == 8.0


def test_zero_duration_actions_overlap_nothing():
    # Even beside r0's place (2-3) under an always-colliding rule, r1's empty task runs at 2.
    t, _ = build([(0, 1)], conflict=lambda *_: True)
    t.add_task(1, 2, (0.0, 0.0, 0.0, 0.0))
    assert rows(t, 1) == [("pick", 2, 2), ("standby", 2, 2), ("place", 2, 2), ("standby", 2, 2)]


# -- turn-taking: the return yields to the next pick -------------------------------------
PICK_VS_BACK = (("pick", "back"),)
SHORT_PLACE = (1.0, 1.0, 0.5, 1.0)


def test_return_yields_to_the_next_pick():
    # T0 r0 (1, 1, 0.5, 1): 0-1, 1-2, place 2-2.5, back 2.5-3.5. r1's pick collides with the back.
    # Delays alone: the pick (ready at 2) waits for the back to end: 3.5-4.5, 4.5-5.5,
    # 5.5-6.5, 6.5-7.5 -> 7.5 s.
    delays, _ = build([(0, 1)], SHORT_PLACE, Clashes(*PICK_VS_BACK), resolution=0.5, yields=())
    delays.add_task(1, 2, UNIT, _motions(1))
    assert rows(delays, 1)[0] == ("pick", 3.5, 4.5) and delays.makespan == 7.5
    # Yielding: r1 picks 2-3 and carries out 3-4 while r0 holds at its slot from 2.5; the
    # back, scanned from 2.5, clears the pick at 3 (3-4); r1 places 4-5, returns 5-6 -> 6 s.
    fake = Clashes(*PICK_VS_BACK)
    t, _ = build([(0, 1)], SHORT_PLACE, fake, resolution=0.5, yields=("return",))
    inc = t.add_task(1, 2, UNIT, _motions(1))
    assert rows(t, 0)[2:] == [("place", 2, 2.5), ("wait", 2.5, 3), ("standby", 3, 4)]
    assert rows(t, 1) == [("pick", 2, 3), ("standby", 3, 4), ("place", 4, 5), ("standby", 5, 6)]
    assert t.makespan == 6.0 and inc == 2.5
    # The held slot pose was checked against the pick, as the pick ran beside it.
    assert ("pick", ("wait", "place", "back")) in fake.asked
    assert (("wait", "place", "back"), "pick") in fake.asked


def test_return_keeps_its_place_when_the_held_pose_blocks_the_pick():
    # The arm held at the slot blocks the pick as well: yielding cannot help, and the task is
    # placed with delays alone, as with yields=().
    clashes = (*PICK_VS_BACK, ("pick", ("wait", "place", "back")))
    timelines = []
    for yields in (("return",), ()):
        t, _ = build([(0, 1)], SHORT_PLACE, Clashes(*clashes), resolution=0.5, yields=yields)
        t.add_task(1, 2, UNIT, _motions(1))
        timelines.append(t.timeline)
    assert timelines[0] == timelines[1]
    assert [p.kind for p in timelines[0] if p.robot == 0] == ["pick", "standby", "place", "standby"]


def test_place_and_return_yield_to_the_next_pick():
    # UNIT by r0: pick 0-1, carry-out 1-2, place 2-3, back 3-4. r1's pick collides with r0's
    # place and back. Delays alone: the pick waits for the back: 4-5, 5-6, 6-7, 7-8 -> 8 s.
    # The return yields: the pick waits for the place (3-4), r1 carries out 4-5, r0's back
    # clears the pick at 4 (4-5), r1 places 5-6 and returns 6-7 -> 7 s.
    # The place yields: r0 holds at standby with its object from 2; r1 picks 2-3 and carries
    # out 3-4; r0 places 3-4 (after the pick) and returns 4-5; r1 places 4-5, returns 5-6 -> 6 s.
    clashes = (("pick", "place"), *PICK_VS_BACK)
    makespans = {}
    for yields in ((), ("return",), YIELDS):
        t, _ = build([(0, 1)], UNIT, Clashes(*clashes), resolution=0.5, yields=yields)
        t.add_task(1, 2, UNIT, _motions(1))
        makespans[yields] = t.makespan
    assert makespans == {(): 8.0, ("return",): 7.0, YIELDS: 6.0}
    assert rows(t, 0) == [
        ("pick", 0, 1),
        ("standby", 1, 2),
        ("wait", 2, 3),
        ("place", 3, 4),
        ("standby", 4, 5),
    ]
    assert rows(t, 1) == [("pick", 2, 3), ("standby", 3, 4), ("place", 4, 5), ("standby", 5, 6)]
    hold = next(p.action for p in t.timeline if p.kind == "wait")
    assert hold.motion == Hold((0, "carry_out"), (0, "place"))  # at standby, the object in hand


def test_the_best_way_is_kept():
    # Yielding is kept only where it ends sooner: with no clash the delays alone are as
    # good, and the timeline is the unchecked one whatever the yields.
    for yields in ((), YIELDS):
        t, _ = build([(0, 1), (1, 2), (0, 3)], LONG_PLACE, Clashes(), resolution=0.5, yields=yields)
        assert t.timeline == build([(0, 1), (1, 2), (0, 3)], LONG_PLACE)[0].timeline


@pytest.mark.parametrize("yields", [("back",), ("return", "return"), "place"])
def test_unknown_yields_are_refused(yields):
    with pytest.raises(ValueError, match="yields"):
        Timeline(2, yields=yields)


def test_return_stays_for_a_task_of_the_same_robot():
    for yields in (YIELDS, ()):
        t, _ = build([(0, 1), (0, 2)], SHORT_PLACE, Clashes(*PICK_VS_BACK), yields=yields)
        assert rows(t, 0)[3] == ("standby", 2.5, 3.5) and rows(t, 0)[4] == ("pick", 3.5, 4.5)


# -- the shelf is free once the object has left it ---------------------------------------
def test_next_pick_starts_when_the_object_has_left_the_shelf():
    # UNIT by r0 with its object out 0.4 s into the carry-out (1-2): r1's pick may start at
    # 1.4, not 2; the rest runs as the robots allow: r1 1.4-2.4, 2.4-3.4, 3.4-4.4, 4.4-5.4.
    t = Timeline(2)
    t.add_task(0, 1, UNIT, shelf_exit=0.4)
    assert t.fixed_time == pytest.approx(1.4)
    t.add_task(1, 2, UNIT)
    assert [(k, pytest.approx(s), pytest.approx(e)) for k, s, e in rows(t, 1)][0] == ("pick", 1.4, 2.4)
    assert t.makespan == pytest.approx(5.4) and t.fixed_time == pytest.approx(3.4)
    # The bound counts the shelf up to the exit: 1 + 0.4, then r1's whole task.
    assert t.lower_bound() == pytest.approx(5.4)


def test_a_pick_beside_the_carry_out_is_checked():
    # The pick may now overlap the rest of the carry-out (1.4-2), so the rule is asked; a
    # clash there delays the pick to the carry-out's end, as without the exit.
    fake = Clashes(("pick", "carry_out"))
    t = Timeline(2, fake, resolution=0.5, yields=())
    t.add_task(0, 1, UNIT, _motions(0), shelf_exit=0.4)
    t.add_task(1, 2, UNIT, _motions(1))
    assert ("pick", "carry_out") in fake.asked and rows(t, 1)[0] == ("pick", 2.0, 3.0)


@pytest.mark.parametrize("shelf_exit", [-0.1, 1.5, math.nan, "0.5"])
def test_bad_shelf_exits_are_refused(shelf_exit):
    with pytest.raises(ValueError, match="shelf_exit"):
        Timeline(2).add_task(0, 1, UNIT, shelf_exit=shelf_exit)


# -- abandon (physics mode: the object was dropped during its carry-out) ---------------
def test_abandon_last_frees_the_robot_from_its_carry_out():
    # (1, 1, 3, 1) by r0: 0-1, 1-2, place 2-5, back 5-6. r1 UNIT: pick 2-3, carry 3-4; its
    # place collides with r0's place, so it waits 4-5 (a hold) and places 5-6, back 6-7.
    fake = Clashes(("place", "place"))
    t, _ = build([(0, 1)], (1.0, 1.0, 3.0, 1.0), fake, resolution=0.5, yields=())
    t.add_task(1, 2, UNIT, _motions(1))
    assert rows(t, 1) == [("pick", 2, 3), ("standby", 3, 4), ("wait", 4, 5), ("place", 5, 6), ("standby", 6, 7)]
    t.abandon_last()
    assert rows(t, 1) == [("pick", 2, 3), ("standby", 3, 4)] and t.abandoned == {1}
    assert t.tasks[1] == (1, 2) and t.makespan == 6.0
    assert t.lower_bound() == 6.0  # r0's 6 s; the chain is 2 + 2 and r1's task only 2 s
    t.add_task(1, 3, UNIT, _motions(1))  # r1 is free from 4, the shelf too
    assert rows(t, 1)[2] == ("pick", 4, 5)
    assert t.conflict_delay() >= 0.0
    with pytest.raises(ValueError):
        Timeline(2).abandon_last()


def test_abandon_twice_is_an_error():
    t, _ = build([(0, 1)])
    t.abandon_last()
    with pytest.raises(ValueError):
        t.abandon_last()
    assert t.makespan == 2.0 and t.fixed_time == 2.0


# -- the online interface ------------------------------------------------------------------
def test_copy_is_independent_and_continues_like_the_original():
    t, _ = build([(0, 1), (1, 3)], LONG_PLACE, Clashes(*PICK_VS_BACK))
    c = t.copy()
    c.add_task(0, 9, LONG_PLACE, _motions(0))
    assert len(t.tasks) == 2 and len(c.tasks) == 3 and c.makespan > t.makespan
    d = t.copy()
    d.add_task(0, 9, LONG_PLACE, _motions(0))
    assert d.timeline == c.timeline


@pytest.mark.parametrize(
    ("args", "kwargs"),
    [
        ((2, 0, UNIT), {}),  # robot out of range
        ((0, 0, (1.0, 1.0, 1.0)), {}),
        ((0, 0, (1.0, -1.0, 1.0, 1.0)), {}),
        ((0, 0, (1.0, math.nan, 1.0, 1.0)), {}),
        ((0, 0, (1.0, math.inf, 1.0, 1.0)), {}),
        ((0, 0, UNIT), {"motions": [None]}),
    ],
)
def test_bad_tasks_are_rejected(args, kwargs):
    with pytest.raises(ValueError):
        Timeline(2).add_task(*args, **kwargs)


@pytest.mark.parametrize("kwargs", [{"num_robots": 0}, {"num_robots": 2, "resolution": 0.0}])
def test_bad_timelines_are_rejected(kwargs):
    with pytest.raises(ValueError):
        Timeline(**kwargs)


def test_overlap_conflict_lifts_a_step_predicate():
    step = Clashes(*PICK_VS_BACK)
    lifted, _ = build([(0, 1), (1, 2)], SHORT_PLACE, overlap_conflict(lambda a, b: step(a, 0.0, b, 0.0)))
    direct, _ = build([(0, 1), (1, 2)], SHORT_PLACE, Clashes(*PICK_VS_BACK))
    assert lifted.timeline == direct.timeline


# -- properties --------------------------------------------------------------------------
def random_conflict(seed, rate=3):
    """A deterministic pseudo-random symmetric offset predicate: by kinds, objects, durations and offset."""

    def conflict(a, start_a, b, start_b):
        sides = sorted([(a.kind, a.obj, round(a.duration, 6)), (b.kind, b.obj, round(b.duration, 6))])
        key = repr((seed, sides, round(abs(start_a - start_b), 6)))
        return zlib.crc32(key.encode()) % rate == 0

    return conflict


DURATION = st.one_of(st.just(0.0), st.floats(0.05, 3.0))
#: When the object leaves the shelf, as a share of the carry-out (None: at its end).
EXIT = st.one_of(st.none(), st.just(0.0), st.floats(0.0, 1.0))
TASKS = st.lists(st.tuples(st.integers(0, 2), st.tuples(*[DURATION] * 4), st.booleans(), EXIT), min_size=1, max_size=7)


def play(num_robots, tasks, conflict=None, abandon=True, **kwargs):
    """Timeline of ``tasks`` [(robot, durations, abandon?, exit share), ...]; also the summed increments."""
    t = Timeline(num_robots, conflict, **kwargs)
    total = 0.0
    for k, (robot, durations, dropped, share) in enumerate(tasks):
        out = None if share is None else share * durations[1]
        total += t.add_task(robot % num_robots, k, durations, _motions(robot % num_robots), out)
        if abandon and dropped:
            before = t.makespan
            t.abandon_last()
            total += t.makespan - before  # abandoning shortens the timeline by what it removes
    return t, total


def check_robot_order(t):
    """Each robot's intervals run in order without overlap; inside a task it acts or holds, never pauses."""
    for r in range(t.num_robots):
        items = [p for p in t.timeline if p.robot == r]
        for p in items:  # an action runs its whole duration from its start
            assert p.end - p.start == pytest.approx(p.action.duration, abs=1e-9) and p.end >= p.start
        for p, q in zip(items, items[1:]):
            assert q.start >= p.end - 1e-12 and q.task >= p.task
            assert q.task != p.task or q.start == p.end, "inside a task the robot is always acting or holding"
        for i, p in enumerate(items):
            if p.kind == "wait":  # a hold only between two actions of its own task
                assert 0 < i < len(items) - 1 and items[i - 1].task == items[i + 1].task == p.task


def check_tasks_and_shelf(t):
    """Every task has its four actions (two if abandoned); a pick waits for the previous object's exit."""
    actions = {}
    for p in t.timeline:
        if p.kind != "wait":
            actions.setdefault(p.task, []).append(p)
    for k, acts in actions.items():
        expected = ["pick", "standby"] if k in t.abandoned else ["pick", "standby", "place", "standby"]
        assert [p.kind for p in acts] == expected
        if k:
            carry_out, out = actions[k - 1][1], t._exits[k - 1]
            exit_time = carry_out.end if out is None else carry_out.start + out
            assert acts[0].start >= exit_time - 1e-12, "shelf rule"


def check_no_conflict(t, conflict):
    """No two overlapping intervals of different robots (holds included) collide."""
    placed = t.timeline
    for i, p in enumerate(placed):
        for q in placed[i + 1 :]:
            if p.robot != q.robot and max(p.start, q.start) < min(p.end, q.end):
                assert not conflict(p.action, p.start, q.action, q.start), (p, q)


#: Every subset of the yielding orders, in their order.
WAYS = st.sampled_from([(), ("return",), ("place",), YIELDS])


def check_invariants(t, conflict):
    """Order, holds, the shelf rule, no conflicting overlap, the bound and the measures."""
    check_robot_order(t)
    check_tasks_and_shelf(t)
    if conflict is not None:
        check_no_conflict(t, conflict)
    assert t.lower_bound() <= t.makespan + 1e-9
    assert t.conflict_delay() >= -1e-9
    assert 0.0 <= t.idle_fraction() <= 1.0 and t.parallel_time() <= t.makespan + 1e-9


@settings(max_examples=80, deadline=None)
@given(st.integers(1, 3), TASKS, WAYS)
def test_unchecked_timeline_is_never_slower_than_the_steps(num_robots, tasks, yields):
    t, total = play(num_robots, tasks, abandon=False, yields=yields)
    steps = Schedule(num_robots)
    for k, (robot, durations, *_) in enumerate(tasks):
        steps.add_task(robot % num_robots, k, durations)
    assert t.makespan <= steps.makespan + 1e-9
    assert math.isclose(total, t.makespan, abs_tol=1e-9)
    assert t.conflict_delay() == 0.0
    check_invariants(t, None)
    # A predicate that never fires gives the same timeline, yielding or not.
    never, _ = play(num_robots, tasks, lambda *_: False, abandon=False, yields=yields)
    assert never.timeline == t.timeline


@settings(max_examples=80, deadline=None)
@given(
    st.integers(1, 3),
    TASKS,
    st.integers(0, 10_000),
    st.sampled_from([0.1, 0.25, 0.5, 1.0]),
    WAYS,
)
def test_invariants_under_a_random_conflict_rule(num_robots, tasks, seed, resolution, yields):
    conflict = random_conflict(seed)
    t, total = play(num_robots, tasks, conflict, resolution=resolution, yields=yields)
    assert math.isclose(total, t.makespan, abs_tol=1e-9)
    check_invariants(t, conflict)
    again, _ = play(num_robots, tasks, conflict, resolution=resolution, yields=yields)
    assert again.timeline == t.timeline, "deterministic"


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 3), TASKS, st.integers(0, 10_000))
def test_copies_are_independent(num_robots, tasks, seed):
    conflict = random_conflict(seed)
    head, tail = tasks[:-1], tasks[-1]
    t, _ = play(num_robots, head, conflict, abandon=False)
    before = t.timeline
    c = t.copy()
    robot, durations, *_ = tail
    c.add_task(robot % num_robots, 99, durations, _motions(robot % num_robots))
    assert t.timeline == before and len(c.tasks) == len(t.tasks) + 1
    whole, _ = play(num_robots, head, conflict, abandon=False)
    whole.add_task(robot % num_robots, 99, durations, _motions(robot % num_robots))
    assert whole.timeline == c.timeline


def test_coordination_benchmark_adds_each_rule(capsys):
    """``benchmarks/coordination.py`` on two small instances: every rule has its row, and
    the unchecked timeline is never slower than the checked one."""
    from benchmarks import coordination

    coordination.main(["--episodes", "2", "--n-objects", "8", "--seed", "3"])
    out = capsys.readouterr().out
    rows = {line.split("|")[1].strip(): line for line in out.splitlines() if line.startswith("| ")}
    assert all(name in rows for name, *_ in coordination.VARIANTS[1:])
    mean = {name: float(rows[name].split("|")[3]) for name, *_ in coordination.VARIANTS[1:]}
    assert mean["no conflicts"] <= mean["+ shelf exit (v1)"] + 1e-9

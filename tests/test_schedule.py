"""MMAS sequencing: the paper's Fig. 4 cases derived by hand, and properties."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from dual_retrieval_env.mmas.schedule import Hold, Schedule

UNIT = (1.0, 1.0, 1.0, 1.0)


def build(allocation, durations=UNIT, conflict=None):
    s = Schedule(2, conflict)
    incs = [s.add_task(r, o, durations) for o, r in allocation]
    return s, incs


def layout(s):
    return [{r: a.kind for r, a in step.actions.items()} for step in s.steps]


def test_fig4a_alternating():
    # O_R = (o1, o3, ot), X_R = (r1, r2, r1): r2 picks o3 while r1 places o1, and
    # r1 picks ot while r2 places o3 -> 8 unit steps.
    s, incs = build([(1, 0), (3, 1), (9, 0)])
    assert layout(s) == [
        {0: "pick"},
        {0: "standby"},
        {0: "place", 1: "pick"},
        {0: "standby", 1: "standby"},
        {0: "pick", 1: "place"},
        {0: "standby", 1: "standby"},
        {0: "place"},
        {0: "standby"},
    ]
    assert s.makespan == 8.0 and incs == [4.0, 2.0, 2.0]


def test_fig4b_final_task_by_same_robot():
    # X_R = (r1, r2, r2): r2 must finish placing o3 before picking ot -> 10 steps.
    s, incs = build([(1, 0), (3, 1), (9, 1)])
    assert layout(s) == [
        {0: "pick"},
        {0: "standby"},
        {0: "place", 1: "pick"},
        {0: "standby", 1: "standby"},
        {1: "place"},
        {1: "standby"},
        {1: "pick"},
        {1: "standby"},
        {1: "place"},
        {1: "standby"},
    ]
    assert s.makespan == 10.0 and sum(incs) == 10.0


def test_single_robot_is_fully_serial():
    s, _ = build([(1, 0), (3, 0), (9, 0)])
    assert s.makespan == 12.0 and s.parallel_steps() == 0


def test_step_lasts_as_long_as_its_longest_action():
    s = Schedule(2)
    s.add_task(0, 1, (2.0, 1.0, 3.0, 1.0))
    s.add_task(1, 2, (5.0, 1.0, 1.0, 1.0))  # pick (5 s) runs beside place (3 s)
    assert s.steps[2].duration == 5.0
    assert s.makespan == 2 + 1 + 5 + 1 + 1 + 1


def test_conflict_serialises():
    # Everything conflicts: no step may hold two robots, so alternation gains nothing.
    s, _ = build([(1, 0), (3, 1), (9, 0)], conflict=lambda a, b: True)
    assert s.parallel_steps() == 0 and s.makespan == 12.0


def test_gantt_rows_cover_the_makespan():
    s, _ = build([(1, 0), (3, 1), (9, 0)])
    rows = s.gantt()
    assert len(rows) == 12 and max(end for *_, end in rows) == s.makespan


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 8), st.lists(st.floats(0.1, 5.0), min_size=4, max_size=4))
def test_alternating_never_slower_than_single(k, durations):
    alternating = [(i, i % 2) for i in range(k)]
    single = [(i, 0) for i in range(k)]
    a, incs = build(alternating, tuple(durations))
    b, _ = build(single, tuple(durations))
    assert a.makespan <= b.makespan + 1e-9
    assert abs(sum(incs) - a.makespan) < 1e-9


def test_copy_is_independent():
    s, _ = build([(1, 0), (3, 1)])
    c = s.copy()
    c.add_task(0, 9, UNIT)
    assert len(s.tasks) == 2 and len(c.tasks) == 3 and c.makespan > s.makespan
    d = s.copy()
    d.add_task(0, 9, UNIT)
    assert layout(d) == layout(c), "a copy continues exactly like the original would"


# -- the waiting arm ---------------------------------------------------------------------
# Motion payloads name the actions: (robot, name), so a fake predicate can tell them apart.
def _motions(robot):
    return [(robot, name) for name in ("pick", "carry_out", "place", "back")]


def _name(action):
    """The payload name of an action; a wait is named by the two actions around it."""
    m = action.motion
    return ("wait", m.before[1], m.after[1]) if isinstance(m, Hold) else m[1]


class RecordingConflict:
    """A fake ``conflict`` that records every pair it is asked about."""

    def __init__(self, clashes):
        self.clashes = {frozenset(c) for c in clashes}
        self.asked = []

    def __call__(self, a, b):
        pair = (_name(a), _name(b))
        self.asked.append(pair)
        return frozenset(pair) in self.clashes


def _two_tasks(conflict):
    # Robot 0 relocates o1 (steps 0-3); robot 1 picks o2 at step 2, beside robot 0's place.
    s = Schedule(2, conflict)
    s.add_task(0, 1, UNIT, _motions(0))
    s.add_task(1, 2, UNIT, _motions(1))
    return s


def _steps_of(s, robot):
    return [k for k, step in enumerate(s.steps) if robot in step.actions]


def test_waiting_arm_is_checked_against_the_other_arm():
    # Robot 1's carry-out collides with robot 0's return to standby, so it is pushed
    # from step 3 to 4: robot 1 waits at its grasp pose through step 3, holding o2.
    fake = RecordingConflict([("carry_out", "back")])
    s = _two_tasks(fake)
    assert _steps_of(s, 1) == [2, 4, 5, 6]
    # The held pose was checked against what robot 0 does in that step.
    assert (("wait", "pick", "carry_out"), "back") in fake.asked


def test_conflicting_wait_serialises_the_task():
    # The held grasp pose itself collides with robot 0's return: robot 1 must not pick
    # before robot 0 is back, so the task starts a step later and never waits inside.
    fake = RecordingConflict([("carry_out", "back"), (("wait", "pick", "carry_out"), "back")])
    s = _two_tasks(fake)
    assert _steps_of(s, 1) == [3, 4, 5, 6]
    assert s.steps[3].actions[1].kind == "pick" and s.steps[3].actions[0].kind == "standby"


def test_wait_carries_the_actions_around_it():
    fake = RecordingConflict([("carry_out", "back")])
    _two_tasks(fake)
    waits = [a for a, _ in fake.asked if isinstance(a, tuple)]
    assert waits == [("wait", "pick", "carry_out")]  # only the real gap is a wait


def test_makespan_is_the_sum_of_the_step_durations_through_copies_and_abandons() -> None:
    rng = np.random.default_rng(4)
    s = Schedule(2, conflict=lambda a, b: a.kind == "pick" and b.kind == "place")
    for k in range(12):
        s.add_task(k % 2, k, rng.uniform(0.5, 3.0, size=4))
        if k == 5:
            s.abandon_last()
        if k == 8:
            s = s.copy()
        assert s.makespan == sum(step.duration for step in s.steps)


def test_conflict_delay_is_the_replay_with_or_without_a_conflict():
    """Without a yes from ``conflict`` there is nothing to replay (0); with one, the replay's difference."""
    from dual_retrieval_env.mmas.schedule import Schedule

    tasks = [(k % 2, k, (1.0 + 0.1 * k, 1.5, 2.0 - 0.1 * k, 1.2)) for k in range(7)]

    def replayed(schedule: Schedule) -> float:
        unchecked = Schedule(2)
        for robot, obj, durations in tasks:
            unchecked.add_task(robot, obj, durations)
        return schedule.makespan - unchecked.makespan

    never = Schedule(2, lambda a, b: False)
    picks = Schedule(2, lambda a, b: a.kind == "pick" and b.kind == "place")
    for schedule in (never, picks):
        for robot, obj, durations in tasks:
            schedule.add_task(robot, obj, durations)
    assert never.conflict_delay() == replayed(never) == 0.0
    assert picks.conflict_delay() == replayed(picks) > 0.0
    assert picks.copy().conflict_delay() == picks.conflict_delay()


def test_unchecked_makespan_is_the_replay_in_a_schedule_without_conflicts():
    """The closed-form placement gives, float for float, the makespan of the same tasks
    (robots, durations, abandoned ones) added to ``Schedule(num_robots)``."""
    from dual_retrieval_env.mmas.schedule import Schedule, unchecked_makespan

    rng = np.random.default_rng(11)
    for case in range(300):
        num_robots = int(rng.integers(1, 4))
        replay, abandoned = Schedule(num_robots), set()
        for k in range(int(rng.integers(0, 14))):
            replay.add_task(int(rng.integers(num_robots)), k, rng.uniform(0.0, 3.0, size=4) * (rng.random(4) > 0.1))
            if rng.random() < 0.15:
                replay.abandon_last()
                abandoned.add(k)
        got = unchecked_makespan(num_robots, replay.tasks, replay._durations, abandoned)
        assert got == replay.makespan, case

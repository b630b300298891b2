"""MMAS sequencing: the paper's Fig. 4 cases derived by hand, and properties."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from dual_retrieval_env.sequencing import Schedule

UNIT = (1.0, 1.0, 1.0, 1.0)


def build(allocation, durations=UNIT, conflict=None):
    s = Schedule(2, conflict)
    incs = [s.add_task(o, r, durations) for o, r in allocation]
    return s, incs


def layout(s):
    return [{r: a.kind for r, a in step.actions.items()} for step in s.steps]


def test_fig4a_alternating():
    # O_R = (o1, o3, ot), X_R = (r1, r2, r1): r2 picks o3 while r1 places o1, and
    # r1 picks ot while r2 places o3 -> 8 unit steps.
    s, incs = build([(1, 0), (3, 1), (9, 0)])
    assert layout(s) == [
        {0: "pick"}, {0: "standby"},
        {0: "place", 1: "pick"}, {0: "standby", 1: "standby"},
        {0: "pick", 1: "place"}, {0: "standby", 1: "standby"},
        {0: "place"}, {0: "standby"},
    ]
    assert s.makespan == 8.0 and incs == [4.0, 2.0, 2.0]


def test_fig4b_final_task_by_same_robot():
    # X_R = (r1, r2, r2): r2 must finish placing o3 before picking ot -> 10 steps.
    s, incs = build([(1, 0), (3, 1), (9, 1)])
    assert layout(s) == [
        {0: "pick"}, {0: "standby"},
        {0: "place", 1: "pick"}, {0: "standby", 1: "standby"},
        {1: "place"}, {1: "standby"},
        {1: "pick"}, {1: "standby"}, {1: "place"}, {1: "standby"},
    ]
    assert s.makespan == 10.0 and sum(incs) == 10.0


def test_single_robot_is_fully_serial():
    s, _ = build([(1, 0), (3, 0), (9, 0)])
    assert s.makespan == 12.0 and s.parallel_steps() == 0


def test_step_lasts_as_long_as_its_longest_action():
    s = Schedule(2)
    s.add_task(1, 0, (2.0, 1.0, 3.0, 1.0))
    s.add_task(2, 1, (5.0, 1.0, 1.0, 1.0))  # pick (5 s) runs beside place (3 s)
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
    c.add_task(9, 0, UNIT)
    assert len(s.tasks) == 2 and len(c.tasks) == 3 and c.makespan > s.makespan
    d = s.copy()
    d.add_task(9, 0, UNIT)
    assert layout(d) == layout(c), "a copy continues exactly like the original would"

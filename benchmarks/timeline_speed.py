"""What one ``add_task`` costs: the synchronised Schedule against the asynchronous Timeline.

The makespan policy forks and extends a sequencer at every search node, so the cost of
``add_task`` (and of the fork before it) bounds the search. Each repetition builds one
episode of N tasks with seeded random durations (pick 2-4 s, standby 1-2 s, place 2-3 s)
and a random robot sequence that takes turns two times in three, three ways:

* ``None``: no conflict predicate;
* ``pick-return``: a pick collides with the other robot's standby whenever they overlap
  (the rule the Timeline's yielding returns are for; the Schedule gets its step form);
* ``fork``: the ``pick-return`` build where every task is added to a copy of the
  sequencer so far, as a search node does.

Rows: microseconds per ``add_task`` (per copy + ``add_task`` for ``fork``) and the mean
makespan of the episodes. Wall-clock timing; read ratios, not absolutes.

    python benchmarks/timeline_speed.py --tasks 20 --reps 1000
"""

from __future__ import annotations

import argparse
import random
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # `python benchmarks/timeline_speed.py` from anywhere
    sys.path.insert(0, str(ROOT))

from benchmarks.common import table  # noqa: E402
from dual_retrieval_env.mmas.schedule import Schedule  # noqa: E402
from dual_retrieval_env.mmas.timeline import Timeline, overlap_conflict  # noqa: E402


def pick_return(a, b) -> bool:
    """A pick beside the other robot's standby collides (a step predicate)."""
    return {a.kind, b.kind} == {"pick", "standby"}


def episodes(n_tasks: int, reps: int, seed: int) -> list[list[tuple[int, tuple[float, ...]]]]:
    """``reps`` episodes of (robot, durations) with seeded random durations and turn-taking."""
    rng = random.Random(seed)
    out = []
    for _ in range(reps):
        robot, tasks = 0, []
        for _ in range(n_tasks):
            robot = 1 - robot if rng.random() < 2 / 3 else robot
            durations = (rng.uniform(2, 4), rng.uniform(1, 2), rng.uniform(2, 3), rng.uniform(1, 2))
            tasks.append((robot, durations))
        out.append(tasks)
    return out


def run(make, add, runs, fork: bool = False) -> tuple[float, float]:
    """(µs per add_task, mean makespan) of building every episode with ``make`` and ``add``."""
    spent, makespans, calls = 0.0, [], 0
    for tasks in runs:
        seq = make()
        start = time.perf_counter()
        for k, (robot, durations) in enumerate(tasks):
            if fork:
                seq = seq.copy()
            add(seq, robot, k, durations)
        spent += time.perf_counter() - start
        calls += len(tasks)
        makespans.append(seq.makespan)
    return 1e6 * spent / calls, sum(makespans) / len(makespans)


def main(argv: list[str] | None = None) -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tasks", type=int, default=20, help="tasks per episode (N)")
    parser.add_argument("--reps", type=int, default=1000, help="episodes per row")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    runs = episodes(args.tasks, args.reps, args.seed)

    def schedule_add(s, robot, obj, durations):
        s.add_task(robot, obj, durations)

    def timeline_add(t, robot, obj, durations):
        t.add_task(robot, obj, durations)

    offset = overlap_conflict(pick_return)
    cases = [
        ("Schedule", "None", lambda: Schedule(2), schedule_add, False),
        ("Timeline", "None", lambda: Timeline(2), timeline_add, False),
        ("Schedule", "pick-return", lambda: Schedule(2, pick_return), schedule_add, False),
        ("Timeline", "pick-return", lambda: Timeline(2, offset), timeline_add, False),
        ("Timeline (no yield)", "pick-return", lambda: Timeline(2, offset, yields=()), timeline_add, False),
        ("Schedule", "fork", lambda: Schedule(2, pick_return), schedule_add, True),
        ("Timeline", "fork", lambda: Timeline(2, offset), timeline_add, True),
    ]
    rows = [(name, conflict, *run(make, add, runs, fork)) for name, conflict, make, add, fork in cases]
    print(f"N = {args.tasks} tasks, {args.reps} repetitions, seed {args.seed}")
    print(table(["sequencer", "conflict", "µs / add_task", "mean makespan (s)"], rows))


if __name__ == "__main__":
    main()

"""Does the tgraph time model rank robot assignments like the planned motions do?

For sampled instances (seeds from ``--seed``, disjoint from the calibration's), the
object sequence of Search (``make_policy("search")`` played in geometric mode) is
fixed, and EVERY robot assignment of it that the T-graph allows (each object
accessible to its robot at its turn) is scored twice:

* tgraph: the MMAS makespan (:class:`~dual_retrieval_env.mmas.schedule.Schedule`, no
  conflicts) of the :class:`~dual_retrieval_env.mmas.time_model.TimeModel` durations, as
  ``baselines/policies/makespan.py`` scores an allocation;
* planned: every task planned by a :class:`~dual_retrieval_env.mmas.executors.PlannedExecutor`
  on the same state (the scene without the earlier objects; place slot = the
  robot's count of earlier tasks, as in the env), sequenced with the arm-vs-arm
  conflict predicate as the env does in planned mode.

An assignment with a failed motion is dropped from both sides. Per instance the
Kendall tau (tau-b) between the two makespan orderings is reported, for the fitted
model and for the old distance model, plus how much planned makespan the model's
best assignment loses to the planned best (regret).

The disagreement is then taken apart: the planned durations are also sequenced
without the conflict predicate ("unchecked"), so tau(fitted, unchecked) measures the
model's durations alone and tau(unchecked, planned) what arm-vs-arm serialisation
reorders, with the makespan it adds per assignment ("serialised"). Last, geometric mode
as the env runs it: the fitted durations sequenced with the tgraph executor's
conflict rule (:func:`dual_retrieval_env.mmas.time_model.pick_conflict`), whose precision and
recall against the planned conflict checks of the same assignments are printed too.

Both again on the asynchronous schedule (:class:`~dual_retrieval_env.mmas.timeline.Timeline`):
planned, the same planned tasks timed with the executor's ``conflict_at`` (memoised on
the two actions and their offset); geometric, the fitted durations with the time
model's window rule (``GeometricExecutor.conflict_at``,
:func:`dual_retrieval_env.mmas.time_model.actions_conflict_at`), beside the whole-overlap
rule it replaced and no conflicts at all. The Kendall tau of both schedules is printed.

    python benchmarks/time_model_ranking.py --instances 10 --n-objects 20 --workers 2

Tasks are planned once per (position in the sequence, robot, slot) and shared by
the assignments; objects in place slots are ignored by the motion layer's validity
check anyway, so planning on a fresh executor is exact.
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from multiprocessing import Pool
from pathlib import Path

import numpy as np
from scipy.stats import kendalltau

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # `python benchmarks/<script>.py` from anywhere; workers import benchmarks
    sys.path.insert(0, str(ROOT))

from dual_retrieval_env import tgraph  # noqa: E402
from dual_retrieval_env.mmas.schedule import Hold, Schedule  # noqa: E402
from dual_retrieval_env.mmas.time_model import TimeModel, actions_conflict, pick_conflict, pick_entry_x  # noqa: E402
from dual_retrieval_env.mmas.timeline import Timeline  # noqa: E402
from dual_retrieval_env.world import places  # noqa: E402
from dual_retrieval_env.world.scene import Scene  # noqa: E402


def search_sequence(n_objects: int, seed: int) -> tuple[Scene, list[int]]:
    """The sampled scene of ``seed`` and Search's object sequence on it (geometric mode)."""
    import gymnasium as gym

    import dual_retrieval_env  # noqa: F401
    from baselines import make_policy

    env = gym.make("DualRetrieval-v0", n_objects=n_objects, motion="geometric")
    obs, info = env.reset(seed=seed)
    scene = info["scene"]
    policy = make_policy("search")
    policy.reset(seed=seed)
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(policy(obs, info))
        done = terminated or truncated
    env.close()
    return scene, [o for o, _ in info["metrics"]["allocation"]]


def feasible_assignments(scene: Scene, seq: list[int]) -> list[tuple[int, ...]]:
    """Robot tuples for ``seq`` with every object accessible to its robot at its turn."""
    states = [scene]
    for o in seq[:-1]:
        states.append(states[-1].without(o))
    access = [[o in tgraph.accessible(s, r) for r in range(scene.num_robots)] for s, o in zip(states, seq)]
    return [
        rs
        for rs in itertools.product(range(scene.num_robots), repeat=len(seq))
        if all(access[k][r] for k, r in enumerate(rs))
    ]


def _slots(robots: tuple[int, ...]) -> list[int]:
    count, out = [0, 0], []
    for r in robots:
        out.append(count[r])
        count[r] += 1
    return out


def model_makespan(model: TimeModel, scene: Scene, seq: list[int], robots: tuple[int, ...]) -> float:
    """Time-model MMAS makespan (no conflicts)."""
    schedule, s = Schedule(scene.num_robots), scene
    for o, r, k in zip(seq, robots, _slots(robots)):
        schedule.add_task(r, o, model.task_durations(s, r, o, k, 1.0))
        s = s.without(o)
    return schedule.makespan


def tgraph_makespan(scene: Scene, seq: list[int], robots: tuple[int, ...], schedule: str = "sync", rule=None) -> float:
    """The makespan geometric mode gives: its executor's durations and conflict rule, as the env sequences.

    ``schedule`` "sync" is the synchronised schedule with ``GeometricExecutor.conflict``,
    "async" the timeline with ``GeometricExecutor.conflict_at`` (or ``rule(scene, a,
    start_a, b, start_b)``, e.g. another window rule, in its place).
    """
    from dual_retrieval_env.mmas.executors import GeometricExecutor

    ex, s = GeometricExecutor(1.0), scene
    ex.reset(scene)
    if schedule == "sync":
        schedule = Schedule(scene.num_robots, ex.conflict)
    else:
        at = ex.conflict_at if rule is None else (lambda a, sa, b, sb: rule(scene, a, sa, b, sb))
        schedule = Timeline(scene.num_robots, at)
    for o, r in zip(seq, robots):
        out = ex.plan(s, r, o)
        schedule.add_task(r, o, out.durations, out.motions, out.shelf_exit)
        ex.execute(schedule, s, r, o, out)
        s = s.without(o)
    return schedule.makespan


class ConflictLog:
    """The planned conflict predicate, memoised, with a log of its checks.

    ``checks`` counts (checked, conflicting) per pair of action kinds; ``rule`` lists
    (:func:`~dual_retrieval_env.mmas.time_model.pick_conflict`'s verdict, the planned verdict) for every pick
    checked against the other robot's place or return from its slot.
    """

    def __init__(self, executor, scene: Scene, states: list[Scene]) -> None:
        self.executor, self.scene, self.states = executor, scene, states
        self.memo: dict[tuple[int, int], bool] = {}
        self.checks: dict[tuple[str, str], list[int]] = {}
        self.rule: list[tuple[bool, bool]] = []

    def __call__(self, a, b) -> bool:
        key = (id(a.motion), id(b.motion))
        if key not in self.memo:
            hit = self.memo[key] = bool(self.executor.conflict(a, b))
            tally = self.checks.setdefault(tuple(sorted((a.kind, b.kind))), [0, 0])
            tally[0], tally[1] = tally[0] + 1, tally[1] + int(hit)
            pick, other = (a, b) if a.kind == "pick" else (b, a)
            if pick.kind == "pick" and other.kind in ("place", "standby"):
                x = pick_entry_x(self.states[pick.task], pick.robot, pick.obj)
                self.rule.append((pick_conflict(self.scene, pick.robot, other.robot, x), hit))
        return self.memo[key]


class TimedConflictLog:
    """The planned timeline predicate (``conflict_at``), memoised on the two actions and their offset.

    A hold is made again for every check, so it is known by its two neighbours' motions
    and its length.
    """

    def __init__(self, executor) -> None:
        self.executor = executor
        self.memo: dict[tuple, bool] = {}

    @staticmethod
    def _key(a) -> tuple:
        m = a.motion
        return (id(m.before), id(m.after), round(a.duration, 9)) if isinstance(m, Hold) else (id(m),)

    def __call__(self, a, start_a: float, b, start_b: float) -> bool:
        key = (self._key(a), self._key(b), round(start_b - start_a, 9))
        if key not in self.memo:
            self.memo[key] = bool(self.executor.conflict_at(a, start_a, b, start_b))
        return self.memo[key]


def instance(job: tuple[int, int, int, int, int]) -> dict | None:
    """Score every feasible assignment of one instance; None if its sequence is unfit."""
    from benchmarks.common import quiet_stdout
    from dual_retrieval_env.mmas.executors import PlannedExecutor

    n_objects, seed, max_len, max_assign, min_assign = job
    t0 = time.perf_counter()
    scene, seq = search_sequence(n_objects, seed)
    if not 2 <= len(seq) <= max_len:
        return None
    assigns = feasible_assignments(scene, seq)
    if len(assigns) < min_assign:
        return None
    assigns = assigns[:max_assign]
    states = [scene]
    for o in seq[:-1]:
        states.append(states[-1].without(o))
    with quiet_stdout():
        ex = PlannedExecutor(scene, 1.0)
        try:
            ex.reset(scene)
            plans: dict[tuple[int, int, int], object] = {}
            for rs in assigns:
                for k, (r, sl) in enumerate(zip(rs, _slots(rs))):
                    key = (k, r, sl % places.N_SLOTS)
                    if key not in plans:
                        ex.planner.placed = [sl if i == r else 0 for i in range(scene.num_robots)]
                        plans[key] = ex.plan(states[k], r, seq[k])
            ex.sim.set_scene(scene, keep=())  # every body exists, as when the env sequences a task
            conflict = ConflictLog(ex, scene, states)
            timed = TimedConflictLog(ex)
            planned, free, kept, planned_async, free_async = [], [], [], [], []
            for rs in assigns:
                outs = [plans[(k, r, sl % places.N_SLOTS)] for k, (r, sl) in enumerate(zip(rs, _slots(rs)))]
                if not all(o.ok for o in outs):
                    continue
                sched, unchecked = Schedule(scene.num_robots, conflict), Schedule(scene.num_robots)
                line, line_free = Timeline(scene.num_robots, timed), Timeline(scene.num_robots)
                for o, r, out in zip(seq, rs, outs):
                    sched.add_task(r, o, out.durations, out.motions)
                    unchecked.add_task(r, o, out.durations)
                    line.add_task(r, o, out.durations, out.motions, out.shelf_exit)
                    line_free.add_task(r, o, out.durations, shelf_exit=out.shelf_exit)
                planned.append(sched.makespan)
                free.append(unchecked.makespan)
                planned_async.append(line.makespan)
                free_async.append(line_free.makespan)
                kept.append(rs)
        finally:
            ex.close()
    fitted = [model_makespan(TimeModel(), scene, seq, rs) for rs in kept]
    old = [model_makespan(TimeModel(coefficients=None), scene, seq, rs) for rs in kept]
    with_rule = [tgraph_makespan(scene, seq, rs) for rs in kept]
    with_rule_async = [tgraph_makespan(scene, seq, rs, "async") for rs in kept]
    whole_async = [tgraph_makespan(scene, seq, rs, "async", whole_overlap) for rs in kept]
    unchecked_async = [tgraph_makespan(scene, seq, rs, "async", lambda *_: False) for rs in kept]
    return {
        "n_objects": n_objects,
        "seed": seed,
        "seq": seq,
        "assignments": kept,
        "feasible": len(assigns),
        "planned": planned,
        "free": free,
        "fitted": fitted,
        "checks": conflict.checks,
        "rule": conflict.rule,
        "with_rule": with_rule,
        "planned_async": planned_async,
        "free_async": free_async,
        "with_rule_async": with_rule_async,
        "whole_async": whole_async,
        "unchecked_async": unchecked_async,
        "timed_checks": len(timed.memo),
        "old": old,
        "seconds": time.perf_counter() - t0,
        "plans": len(plans),
        "failed_plans": sum(not p.ok for p in plans.values()),
    }


def whole_overlap(scene: Scene, a, start_a: float, b, start_b: float) -> bool:
    """The timeline rule before the windows: ``actions_conflict`` over the whole overlap of the two intervals."""
    lo, hi = max(start_a, start_b), min(start_a + a.duration, start_b + b.duration)
    return hi > lo and actions_conflict(scene, a, b)


def print_async(results: list[dict], t_sync: list[float]) -> None:
    """The asynchronous schedule's part: geometric against planned timelines of the same assignments."""
    print(
        "\n| seed | scored | planned async best (s) | planned async mean (s) | tau window / planned async "
        "| tau whole overlap / planned async | tau unchecked / planned async | tau sync rule / planned sync "
        "| regret window (s) | regret whole (s) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    t_win, t_whole, t_free, reg_win, reg_whole = [], [], [], [], []
    for r, ts in zip(results, t_sync):
        p = np.array(r["planned_async"])
        t_win.append(tau(r["with_rule_async"], p)), t_whole.append(tau(r["whole_async"], p))
        t_free.append(tau(r["unchecked_async"], p))
        reg_win.append(p[int(np.argmin(r["with_rule_async"]))] - p.min())
        reg_whole.append(p[int(np.argmin(r["whole_async"]))] - p.min())
        print(
            f"| {r['seed']} | {len(p)} | {p.min():.2f} | {p.mean():.2f} | {t_win[-1]:.3f} | {t_whole[-1]:.3f} | "
            f"{t_free[-1]:.3f} | {ts:.3f} | {reg_win[-1]:.2f} | {reg_whole[-1]:.2f} |"
        )
    print(
        f"\nKendall tau, geometric mode against planned motions over the same assignments: "
        f"sync (steps, the sync rule) mean {np.nanmean(t_sync):.3f}, median {np.nanmedian(t_sync):.3f}; "
        f"async (timeline, time_model.actions_conflict_at) mean {np.nanmean(t_win):.3f}, median {np.nanmedian(t_win):.3f}"
    )
    print(
        f"async with the whole-overlap rule: tau mean {np.nanmean(t_whole):.3f}; without conflicts: "
        f"tau mean {np.nanmean(t_free):.3f}; regret (planned async s) window {np.mean(reg_win):.2f}, "
        f"whole overlap {np.mean(reg_whole):.2f}"
    )
    planned = np.concatenate([r["planned_async"] for r in results])
    sync = np.concatenate([r["planned"] for r in results])
    print(
        f"planned makespan over every scored assignment: sync mean {sync.mean():.2f} s, async mean "
        f"{planned.mean():.2f} s ({100 * (1 - planned.mean() / sync.mean()):.1f} % lower)"
    )


def tau(a, b) -> float:
    if len(a) < 3:
        return float("nan")
    return float(kendalltau(a, b).statistic)


def main(argv: list[str] | None = None) -> None:
    from tqdm import tqdm

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--instances", type=int, default=10)
    parser.add_argument("--n-objects", type=int, default=20)
    parser.add_argument("--seed", type=int, default=10_000, help="first candidate seed (disjoint from calibration)")
    parser.add_argument("--max-len", type=int, default=6, help="longest Search sequence used")
    parser.add_argument("--max-assignments", type=int, default=64)
    parser.add_argument("--min-assignments", type=int, default=8, help="skip instances with fewer feasible ones")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    results, seed = [], args.seed
    bar = tqdm(total=args.instances, desc="instances")
    with Pool(max(1, args.workers)) as pool:
        while len(results) < args.instances:
            jobs = [
                (args.n_objects, seed + i, args.max_len, args.max_assignments, args.min_assignments)
                for i in range(2 * args.workers)
            ]
            seed += len(jobs)
            for res in pool.imap(instance, jobs):
                if res is not None and len(results) < args.instances and len(res["planned"]) >= 4:
                    results.append(res)
                    bar.update()
    bar.close()
    print(
        "\n| seed | objects | feasible | scored | planned best (s) | tau fitted | tau old | regret fitted (s) "
        "| regret old (s) | tau fitted / unchecked | tau unchecked / planned | serialised (s) | s |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    taus, taus_old, reg, reg_old, t_dur, t_conf, waits, t_rule, reg_rule = [], [], [], [], [], [], [], [], []
    for r in results:
        p, f = np.array(r["planned"]), np.array(r["free"])
        t, to = tau(r["fitted"], p), tau(r["old"], p)
        rf, ro = p[int(np.argmin(r["fitted"]))] - p.min(), p[int(np.argmin(r["old"]))] - p.min()
        taus.append(t), taus_old.append(to), reg.append(rf), reg_old.append(ro)
        # The two sources of disagreement apart: the model's durations against the
        # planned ones (both unchecked), and arm-vs-arm serialisation (planned with and
        # without the conflict predicate).
        t_dur.append(tau(r["fitted"], f)), t_conf.append(tau(f, p)), waits.append(float(np.mean(p - f)))
        t_rule.append(tau(r["with_rule"], p)), reg_rule.append(p[int(np.argmin(r["with_rule"]))] - p.min())
        print(
            f"| {r['seed']} | {len(r['seq'])} | {r['feasible']} | {len(p)} | {p.min():.2f} | {t:.3f} | {to:.3f} | "
            f"{rf:.2f} | {ro:.2f} | {t_dur[-1]:.3f} | {t_conf[-1]:.3f} | {waits[-1]:.2f} | {r['seconds']:.0f} |"
        )
    print(
        f"\nKendall tau fitted: mean {np.nanmean(taus):.3f}, median {np.nanmedian(taus):.3f}; "
        f"old: mean {np.nanmean(taus_old):.3f}, median {np.nanmedian(taus_old):.3f}"
    )
    print(
        f"apart: model vs planned durations without conflict checks, tau mean {np.nanmean(t_dur):.3f}; "
        f"planned without vs with conflict checks, tau mean {np.nanmean(t_conf):.3f}; "
        f"conflicts add {np.mean(waits):.2f} s of planned makespan per assignment on average"
    )
    tallies: dict[tuple[str, str], list[int]] = {}
    for r in results:
        for kinds, (n, c) in r["checks"].items():
            t = tallies.setdefault(kinds, [0, 0])
            t[0], t[1] = t[0] + n, t[1] + c
    print(
        "conflict checks by action kinds (conflicting / checked): "
        + ", ".join(f"{a}-{b} {c}/{n}" for (a, b), (n, c) in sorted(tallies.items()))
    )
    pairs = [v for r in results for v in r["rule"]]
    tp = sum(a and b for a, b in pairs)
    pred, real = sum(a for a, _ in pairs), sum(b for _, b in pairs)
    print(
        f"conflict rule (time_model.pick_conflict) on the planned pick-place / pick-return checks: "
        f"precision {tp}/{pred} ({100 * tp / max(pred, 1):.1f} %), recall {tp}/{real} ({100 * tp / max(real, 1):.1f} %)"
    )
    print(
        f"geometric mode as the env runs it (fitted durations + the conflict rule): tau mean {np.nanmean(t_rule):.3f}, "
        f"median {np.nanmedian(t_rule):.3f}; regret mean {np.mean(reg_rule):.2f} s"
    )
    print(f"regret of the model's best (planned s): fitted mean {np.mean(reg):.2f}, old mean {np.mean(reg_old):.2f}")
    print_async(results, t_rule)
    print(f"wall time {time.perf_counter() - t0:.0f} s ({args.workers} workers)")


if __name__ == "__main__":
    main()

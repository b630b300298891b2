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
from dual_retrieval_env.mmas.schedule import Schedule  # noqa: E402
from dual_retrieval_env.mmas.time_model import TimeModel, pick_conflict, pick_entry_x  # noqa: E402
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


def tgraph_makespan(scene: Scene, seq: list[int], robots: tuple[int, ...]) -> float:
    """The makespan geometric mode gives: its executor's durations and conflict rule, as the env sequences."""
    from dual_retrieval_env.mmas.executors import GeometricExecutor

    ex, s = GeometricExecutor(1.0), scene
    ex.reset(scene)
    schedule = Schedule(scene.num_robots, ex.conflict)
    for o, r in zip(seq, robots):
        out = ex.plan(s, r, o)
        schedule.add_task(r, o, out.durations, out.motions)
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
            planned, free, kept = [], [], []
            for rs in assigns:
                outs = [plans[(k, r, sl % places.N_SLOTS)] for k, (r, sl) in enumerate(zip(rs, _slots(rs)))]
                if not all(o.ok for o in outs):
                    continue
                sched, unchecked = Schedule(scene.num_robots, conflict), Schedule(scene.num_robots)
                for o, r, out in zip(seq, rs, outs):
                    sched.add_task(r, o, out.durations, out.motions)
                    unchecked.add_task(r, o, out.durations)
                planned.append(sched.makespan)
                free.append(unchecked.makespan)
                kept.append(rs)
        finally:
            ex.close()
    fitted = [model_makespan(TimeModel(), scene, seq, rs) for rs in kept]
    old = [model_makespan(TimeModel(coefficients=None), scene, seq, rs) for rs in kept]
    with_rule = [tgraph_makespan(scene, seq, rs) for rs in kept]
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
        "old": old,
        "seconds": time.perf_counter() - t0,
        "plans": len(plans),
        "failed_plans": sum(not p.ok for p in plans.values()),
    }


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
    print(f"wall time {time.perf_counter() - t0:.0f} s ({args.workers} workers)")


if __name__ == "__main__":
    main()

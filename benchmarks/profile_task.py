"""Where a planned task's time goes: cProfile of ``MotionPlanner.plan_task``.

The profile is split into pybullet IK (``calculateInverseKinematics``), pybullet
collision queries (``performCollisionDetection`` + ``getContactPoints`` +
``getClosestPoints``), other pybullet calls (joint resets, link states: the
kinematic posing around each query), OMPL's own C++ time (``solve`` /
``simplifySolution`` minus the Python callbacks they make), ``BulletClient``'s
per-call attribute lookup, and the rest (Python: numpy, loops, the validity and
IK wrappers). Attribution is by own time (see the note on ``IK`` below).

    python -m benchmarks.profile_task --n-objects 12 --seed 0
"""

from __future__ import annotations

import argparse
import cProfile
import pstats

import gymnasium as gym

import dual_retrieval_env  # noqa: F401
from baselines import make_policy
from benchmarks.common import quiet_stdout, sample_scene

#: pybullet is called through ``BulletClient`` (functools.partial), which cProfile
#: cannot see, so a C call's time shows up as the own time of the thin ``sim/client.py``
#: wrapper that makes it; OMPL's C++ ``solve`` likewise shows up in ``rrt.rrt_connect``.
IK = {("client.py", "inverse_kinematics")}
COLLISION = {("client.py", "contacts_fast"), ("client.py", "contacts"), ("client.py", "closest")}
OMPL = {("rrt.py", "rrt_connect")}
#: The separation certificates (motion/separation.py and its kernel, shapes, the arm's hull model).
SEPARATION = {"separation.py", "separation_kernel.py", "shapes.py", "hulls.py"}
CATEGORIES = (
    "separation certificates (numba kernel, numpy around it)",
    "pybullet IK",
    "pybullet collision queries",
    "other pybullet calls (joint resets, FK, poses)",
    "OMPL (C++ own time)",
    "BulletClient attribute lookup",
    "Python (numpy, wrappers, loops)",
)


def _classify(stats: pstats.Stats) -> dict[str, float]:
    """Seconds per category from the functions' own (tottime) times."""
    out = dict.fromkeys(CATEGORIES, 0.0)
    for (filename, _line, name), (_cc, _nc, tottime, _ct, _callers) in stats.stats.items():
        key = (filename.rsplit("/", 1)[-1], name)
        if key in IK:
            out["pybullet IK"] += tottime
        elif key in COLLISION:
            out["pybullet collision queries"] += tottime
        elif key in OMPL:
            out["OMPL (C++ own time)"] += tottime
        elif key[0] in SEPARATION:
            out["separation certificates (numba kernel, numpy around it)"] += tottime
        elif filename.endswith("dual_retrieval_env/sim/client.py") or (filename == "~" and "pybullet" in name):
            out["other pybullet calls (joint resets, FK, poses)"] += tottime
        elif filename.endswith("bullet_client.py") or (filename.endswith("inspect.py") and name == "isbuiltin"):
            out["BulletClient attribute lookup"] += tottime
        else:
            out["Python (numpy, wrappers, loops)"] += tottime
    return out


def profile(n_objects: int = 12, seed: int = 0, tasks: int = 1, policy_name: str = "search"):
    """Profile the first ``tasks`` plan_task calls of an episode of ``policy_name``.

    Returns ``(shares, total_seconds, task_motions, stats)``; the env runs unprofiled
    except inside ``plan_task``, and the separation certificates' one-time costs (the
    hull model, loading numba's compiled kernel) are paid before the first profiled task.
    """
    scene, reason = sample_scene(n_objects, seed)
    if scene is None:
        raise ValueError(reason)
    with quiet_stdout():
        env = gym.make("DualRetrieval-v0", n_objects=n_objects, motion="planned")
        obs, info = env.reset(seed=seed, options={"scene": scene})
    planner = env.unwrapped._executor.planner
    if planner._separation is not None:  # one-time costs (the hull model, numba's load) before profiling
        arm = planner.robots[0]
        planner._separation.surplus(arm, arm.standby_q[None], frozenset(), None)
        planner._separation.reset()
    prof = cProfile.Profile()
    original, motions = planner.plan_task, []

    def profiled(*a, **kw):
        if len(motions) >= tasks:
            return original(*a, **kw)
        prof.enable()
        try:
            tm = original(*a, **kw)
        finally:
            prof.disable()
        motions.append(tm)
        return tm

    planner.plan_task = profiled
    policy = make_policy(policy_name)
    policy.reset(seed=seed)
    try:
        for _ in range(4 * n_objects):
            if len(motions) >= tasks:
                break
            obs, _, term, trunc, info = env.step(policy(obs, info))
            if term or trunc:
                break
    finally:
        env.close()
    stats = pstats.Stats(prof)
    shares = _classify(stats)
    return shares, sum(shares.values()), motions, stats


def profile_table(shares: dict[str, float], total: float) -> tuple[list[str], list[list[str]]]:
    from benchmarks.common import fmt

    header = ["part", "time (s)", "share"]
    rows = [[k, fmt(v), f"{100 * v / total:.0f} %"] for k, v in sorted(shares.items(), key=lambda kv: -kv[1])]
    rows.append(["total (profiled)", fmt(total), "100 %"])
    return header, rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-objects", type=int, default=12)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tasks", type=int, default=1, help="plan_task calls to profile")
    ap.add_argument("--policy", default="search", help="the episode's policy (search; random meets more failures)")
    ap.add_argument("--top", type=int, default=15, help="also print the top functions by own time")
    args = ap.parse_args()
    from benchmarks.common import table

    shares, total, motions, stats = profile(args.n_objects, args.seed, args.tasks, args.policy)
    for tm in motions:
        print(
            f"task (obj {tm.obj}, robot {tm.robot}): ok={tm.ok} rrt={tm.used_rrt} ik={tm.ik_calls} "
            f"collision={tm.collision_checks} planning_time={tm.planning_time:.3f} s"
        )
    print(
        f"{len(motions)} plan_task calls: {sum(tm.collision_checks for tm in motions):,} collision queries, "
        f"{sum(tm.ik_calls for tm in motions):,} IK calls, {sum(tm.used_rrt for tm in motions)} with RRT"
    )
    print(table(*profile_table(shares, total)))
    if args.top:
        stats.sort_stats("tottime").print_stats(args.top)


if __name__ == "__main__":
    main()

"""Real-time factor of ``motion="physics"``: simulated seconds per wall-clock second of stepping.

    python benchmarks/physics_speed.py --n-objects 20 --episodes 2

One Distance-policy episode per seed (the policy costs nothing, so the episode is
planning plus physics). The real-time factor counts the executed MMAS steps'
simulated time (``info["metrics"]["execution_time"]``) over the wall time spent
stepping them, objects' settling and the reading back included
(``PhysicsExecutor.wall_time``); planning is not part of it (the planned mode's
benchmarks time it).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import gymnasium as gym  # noqa: E402

import dual_retrieval_env  # noqa: E402, F401
from baselines import make_policy  # noqa: E402
from dual_retrieval_env.episode import play_episode  # noqa: E402


def measure(n: int, seed: int) -> dict:
    """One physics episode at N = ``n``: its simulated and wall times."""
    env = gym.make("DualRetrieval-v0", n_objects=n, motion="physics")
    try:
        start = time.perf_counter()
        log = play_episode(env, make_policy("distance"), seed)
        ex = env.unwrapped._executor
        m = log.metrics
        return {
            "n": n,
            "seed": seed,
            "tasks": m["relocated"],
            "makespan": m["makespan"],
            "execution_time": m["execution_time"],
            "stepping_wall": ex.wall_time,
            "rtf": m["execution_time"] / ex.wall_time if ex.wall_time else float("nan"),
            "episode_wall": time.perf_counter() - start,
            "drops": m["drops"],
            "displaced": m["displaced"],
            "toppled": m["toppled"],
        }
    finally:
        env.close()


def rtf_table(rows: list[dict]) -> tuple[list[str], list[list[str]]]:
    """(header, rows) for ``benchmarks.common.table``."""
    header = [
        "N",
        "seed",
        "tasks",
        "makespan (s)",
        "execution (s, sim)",
        "stepping (s, wall)",
        "RTF",
        "episode (s, wall)",
    ]
    body = [
        [
            str(r["n"]),
            str(r["seed"]),
            str(r["tasks"]),
            f"{r['makespan']:.1f}",
            f"{r['execution_time']:.1f}",
            f"{r['stepping_wall']:.1f}",
            f"{r['rtf']:.1f}",
            f"{r['episode_wall']:.1f}",
        ]
        for r in rows
    ]
    return header, body


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-objects", type=int, default=20)
    ap.add_argument("--episodes", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    from benchmarks.common import table

    rows = [measure(args.n_objects, args.seed + k) for k in range(args.episodes)]
    print(table(*rtf_table(rows)))
    return 0


if __name__ == "__main__":
    sys.exit(main())

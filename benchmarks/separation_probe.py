"""Separating-axis certificates against the plain contact check, on a real planned episode.

Every straight segment the planner checks (``first_hit``) is also given to
:class:`~dual_retrieval_env.motion.separation.Separation`; every sample is then checked
plainly as well, so the probe counts certified samples, false certificates (certified
but rejected by the plain check: must be 0) and the certifier's time per sample.
The planner's own verdicts and episodes are untouched (the certifier is not wired in).

    python -m benchmarks.separation_probe --n-objects 20 --steps 3 --seeds 1
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import dual_retrieval_env  # noqa: F401
from dual_retrieval_env.motion import planner as planner_module
from dual_retrieval_env.motion import segments
from dual_retrieval_env.motion.separation import Separation


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-objects", type=int, default=20)
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--seeds", type=int, default=1)
    args = ap.parse_args()
    stats = {"samples": 0, "certified": 0, "false": 0, "carried": 0, "certified_carried": 0, "seconds": 0.0}
    sep: dict[int, Separation] = {}
    plan_task, first_hit = planner_module.MotionPlanner.plan_task, segments.first_hit

    def probed_plan_task(self, *a, **k):
        if 0 not in sep or sep[0].sim is not self.sim:
            sep[0] = Separation(self.sim, self.robots)
        sep[0].reset()
        return plan_task(self, *a, **k)

    def probed_first_hit(check, pts, stride=segments.COARSE_STRIDE):
        arm = check.arm
        excluded = frozenset(check._skip) | ({check._ignore} if check._ignore is not None else frozenset())
        t = time.perf_counter()
        ok = sep[0].clear(arm, pts, excluded, check._carry_free)
        stats["seconds"] += time.perf_counter() - t
        for q, c in zip(pts, ok):
            valid = check(q)
            stats["samples"] += 1
            stats["certified"] += bool(c)
            stats["false"] += bool(c and not valid)
            if arm.attached is not None:
                stats["carried"] += 1
                stats["certified_carried"] += bool(c)
        return first_hit(check, pts, stride)

    planner_module.MotionPlanner.plan_task = probed_plan_task
    segments.first_hit = probed_first_hit
    for seed in range(args.seeds):
        env = gym.make("DualRetrieval-v0", n_objects=args.n_objects, motion="planned")
        env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        for _ in range(args.steps):
            mask = env.unwrapped.action_masks()
            _, _, term, trunc, _ = env.step(int(rng.choice(np.flatnonzero(mask))))
            if term or trunc:
                break
        env.close()
    n = max(stats["samples"], 1)
    print(
        f"samples {stats['samples']}, certified {stats['certified']} ({100 * stats['certified'] / n:.1f} %), "
        f"false certificates {stats['false']}, carrying {stats['carried']} (certified {stats['certified_carried']}), "
        f"certifier {1e6 * stats['seconds'] / n:.1f} us per sample"
    )


if __name__ == "__main__":
    main()

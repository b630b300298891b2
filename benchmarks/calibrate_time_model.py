"""Calibrate the tgraph-mode time model against planned joint trajectories.

Plans every accessible task of a few sampled scenes with the motion layer and
prices the same tasks with :class:`~dual_retrieval_env.timing.TimeModel`; prints
mean durations per action, their ratio, and the end-effector speed that makes the
model's mean task duration equal the planned one.

    python benchmarks/calibrate_time_model.py --scenes 6 --n-objects 12
"""

from __future__ import annotations

import argparse

import numpy as np

from dual_retrieval_env import tgraph
from dual_retrieval_env.execution import PlannedExecutor, TGraphExecutor
from dual_retrieval_env.scene import Scene


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=6)
    parser.add_argument("--n-objects", type=int, default=12)
    parser.add_argument("--seed", type=int, default=100)
    args = parser.parse_args(argv)
    planned, model = [], []
    executor = None
    try:
        for k in range(args.scenes):
            scene = Scene.sample(args.n_objects, np.random.default_rng(args.seed + k))
            executor = executor or PlannedExecutor(scene, 1.0)
            executor.reset(scene)
            timing = TGraphExecutor(1.0)
            timing.reset(scene)
            for r in range(scene.num_robots):
                for o in sorted(tgraph.accessible(scene, r)):
                    out = executor.plan(scene, o, r)
                    if out.ok:
                        planned.append(out.durations)
                        model.append(timing.plan(scene, o, r).durations)
    finally:
        if executor is not None:
            executor.close()
    p, m = np.array(planned), np.array(model)
    tm = TGraphExecutor(1.0).time_model
    grasp = np.array([tm.grasp_time, 0.0, tm.grasp_time, 0.0])
    moving_p, moving_m = (p - grasp).sum(1).mean(), (m - grasp).sum(1).mean()
    print(f"tasks: {len(p)}")
    print("mean durations (pick, standby, place, standby):")
    print("  planned:", p.mean(0).round(2), " model:", m.mean(0).round(2), " ratio:", (p.mean(0) / m.mean(0)).round(2))
    print(f"correlation of task totals: {np.corrcoef(p.sum(1), m.sum(1))[0, 1]:.2f}")
    print(f"ee_speed matching the planned mean: {tm.ee_speed * moving_m / moving_p:.3f} m/s (now {tm.ee_speed})")


if __name__ == "__main__":
    main()

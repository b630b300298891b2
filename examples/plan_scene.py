"""Plan one sampled scene: T-graph plans, access, the first task's arm motion.

python examples/plan_scene.py --seed 0 --n-objects 20 --out scene.png
"""

from __future__ import annotations

import argparse

import numpy as np

from dual_retrieval_env import tgraph
from dual_retrieval_env.plots import plot_scene
from dual_retrieval_env.world.scene import Scene


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n-objects", type=int, default=20)
    parser.add_argument("--out", default="scene.png", help="PNG file for the top view")
    parser.add_argument("--no-motion", action="store_true", help="skip the PyBullet motion of the first task")
    args = parser.parse_args(argv)

    scene = Scene.sample(args.n_objects, np.random.default_rng(args.seed))
    print(f"scene: {scene.n_objects} objects, target {scene.target}")
    plans = tgraph.plans(scene)
    for r in range(scene.num_robots):
        print(f"robot {r}: plan {plans[r]}  accessible {sorted(tgraph.accessible(scene, r))}")
    plot_scene(scene, args.out)
    print(f"saved top view to {args.out}")
    if args.no_motion:
        return

    from dual_retrieval_env.mmas.executors import PlannedExecutor

    robot = min((r for r in range(scene.num_robots) if plans[r]), key=lambda r: len(plans[r]))
    obj = plans[robot][0]
    if obj not in tgraph.accessible(scene, robot):
        robot = 1 - robot
    executor = PlannedExecutor(scene, speed=1.0)
    try:
        executor.reset(scene)
        outcome = executor.plan(scene, robot, obj)
    finally:
        executor.close()
    print(f"first task: object {obj} by robot {robot}")
    if outcome.ok:
        kinds = ("pick", "standby", "place", "standby")
        parts = ", ".join(f"{k} {d:.2f} s" for k, d in zip(kinds, outcome.durations))
        print(f"  motion found: duration {sum(outcome.durations):.2f} s ({parts})")
    else:
        print(f"  motion failed: {outcome.reason}")
    print(f"  collision checks: {outcome.collision_checks}, RRTConnect needed: {outcome.used_rrt}")


if __name__ == "__main__":
    main()

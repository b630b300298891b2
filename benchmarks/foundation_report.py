"""Scene, T-graph and motion figures over sampled instances.

Over ``--scenes`` sampled scenes: the mean relocation-plan length per robot, the
resample rate of the instance sampler, the share of first tasks whose arm motion
was found, and the time per T-graph build and per task motion.

    python benchmarks/foundation_report.py --scenes 100 --n-objects 20
    python benchmarks/foundation_report.py --forced 30 --n-objects 20 --no-motion

``--forced K`` also plays K geometric-mode episodes of the Distance policy and prints
the share of its decisions where only one arm could take the object it chose (a
forced allocation, whatever the policy) and its turn-taking rate.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from tqdm import tqdm

from dual_retrieval_env import tgraph
from dual_retrieval_env.mmas.executors import PlannedExecutor
from dual_retrieval_env.sampling import sample_scene_with_attempts
from dual_retrieval_env.world.scene import (
    DEFAULT_HEIGHT_RANGE,
    DEFAULT_MIN_GAP,
    DEFAULT_RADIUS_RANGE,
    DEFAULT_ROBOTS,
    Shelf,
)


def first_task(scene) -> tuple[int, int] | None:
    """(robot, object): the first object of the shorter plan, by a robot that can access it."""
    plans = [p for p in tgraph.plans(scene)]
    order = sorted((r for r in range(scene.num_robots) if plans[r]), key=lambda r: len(plans[r]))
    for r in order:
        obj = plans[r][0]
        for robot in [r] + [k for k in range(scene.num_robots) if k != r]:
            if obj in tgraph.accessible(scene, robot):
                return robot, obj
    return None


def forced_decisions(episodes: int, n_objects: int, seed: int) -> tuple[float, int, float]:
    """(share of forced decisions, decisions, mean turn-taking rate) of Distance in geometric mode."""
    import gymnasium as gym

    import dual_retrieval_env  # noqa: F401  (registers the id)
    from baselines import make_policy

    env = gym.make("DualRetrieval-v0", n_objects=n_objects, motion="geometric")
    policy = make_policy("distance")
    forced, decisions, rates = 0, 0, []
    try:
        for k in tqdm(range(episodes), desc="distance episodes"):
            obs, info = env.reset(seed=seed + k)
            policy.reset(seed=seed + k)
            done = False
            while not done:
                action = policy(obs, info)
                obj, _ = env.unwrapped.decode(action)
                mask = np.asarray(info["action_mask"]).reshape(env.unwrapped.num_robots, -1)
                forced += int(mask[:, obj].sum() == 1)
                decisions += 1
                obs, _, terminated, truncated, info = env.step(action)
                done = terminated or truncated
            rates.append(info["metrics"]["turn_taking_rate"])
    finally:
        env.close()
    return forced / max(decisions, 1), decisions, float(np.nanmean(rates))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=100)
    parser.add_argument("--n-objects", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-motion", action="store_true")
    parser.add_argument("--forced", type=int, default=0, metavar="K", help="also play K Distance episodes")
    args = parser.parse_args(argv)
    if args.forced:
        share, n, rate = forced_decisions(args.forced, args.n_objects, args.seed)
        print(f"| Distance: forced decisions (one arm only) | {share:.1%} of {n} |")
        print(f"| Distance: turn-taking rate | {rate:.1%} |")
    lengths, attempts, builds, motions, found, rrt = [], [], [], [], [], []
    executor = None
    try:
        for k in tqdm(range(args.scenes), desc="scenes"):
            scene, a = sample_scene_with_attempts(
                args.n_objects,
                np.random.default_rng(args.seed + k),
                shelf=Shelf(),
                robots=DEFAULT_ROBOTS,
                radius_range=DEFAULT_RADIUS_RANGE,
                height_range=DEFAULT_HEIGHT_RANGE,
                min_gap=DEFAULT_MIN_GAP,
                max_attempts=1000,
            )
            attempts.append(a)
            tgraph.clear_caches()
            t0 = time.perf_counter()
            tgraph.build(scene)
            builds.append(time.perf_counter() - t0)
            lengths.append([len(p) or np.nan for p in tgraph.plans(scene)])
            task = first_task(scene)
            if args.no_motion or task is None:
                continue
            executor = executor or PlannedExecutor(scene, 1.0)
            executor.reset(scene)
            t0 = time.perf_counter()
            out = executor.plan(scene, *task)
            motions.append(time.perf_counter() - t0)
            found.append(out.ok)
            rrt.append(out.used_rrt)
    finally:
        if executor is not None:
            executor.close()
    if not lengths:
        return
    L = np.array(lengths, dtype=float)
    att = np.array(attempts)
    print(f"N = {args.n_objects}, {args.scenes} scenes")
    print("| measure | value |\n|---|---|")
    for r in range(L.shape[1]):
        print(
            f"| mean plan length, robot {r} (target incl.; robots with a plan) | {np.nanmean(L[:, r]):.2f} ({np.isnan(L[:, r]).mean():.0%} without a plan) |"
        )
    print(f"| mean of the shorter plan | {np.nanmean(np.nanmin(L, axis=1)):.2f} |")
    print(
        f"| resample rate (rejected draws / draws) | {1 - len(att) / att.sum():.1%} (mean {att.mean():.2f} draws per scene) |"
    )
    print(
        f"| T-graph build (cold) | mean {1e3 * np.mean(builds):.2f} ms, p95 {1e3 * np.percentile(builds, 95):.2f} ms |"
    )
    if motions:
        print(f"| first task's motion found | {np.mean(found):.0%} ({np.mean(rrt):.0%} needed RRTConnect) |")
        print(f"| motion planning per task | mean {np.mean(motions):.2f} s, p95 {np.percentile(motions, 95):.2f} s |")


if __name__ == "__main__":
    main()

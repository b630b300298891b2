"""Validate the T-graph corridor surrogate against the motion planner.

For sampled scenes, every (robot, present object) pair is classified by the T-graph
(accessible or blocked) and planned by the PyBullet motion layer (approaching along
the access path's last segment, or straight from the robot's side when blocked).
Prints the two error rates of issue #2:

* false access: the T-graph calls the pair accessible but no motion is found;
* false block: the T-graph blocks the pair but the planner finds a motion.

    python benchmarks/validate_tgraph.py --scenes 10 --n-objects 20
    python benchmarks/validate_tgraph.py --scenes 10 --n-objects 20 --relocated 2

``--relocated K`` first takes out the first K objects of the shorter relocation plan
(never the target), so the pairs are classified mid-episode, with vacated spots the
access paths may pass through.
"""

from __future__ import annotations

import argparse
import collections

import numpy as np
from tqdm import tqdm

from dual_retrieval_env import tgraph
from dual_retrieval_env.execution import PlannedExecutor
from dual_retrieval_env.scene import Scene


def mid_episode(scene: Scene, relocated: int) -> Scene:
    """``scene`` after the first ``relocated`` objects of its shorter plan are out."""
    plan = min((p for p in tgraph.plans(scene) if p), key=len, default=[])
    for o in [k for k in plan if k != scene.target][:relocated]:
        scene = scene.without(o)
    return scene


def classify(n_scenes: int, n_objects: int, seed: int, relocated: int = 0) -> tuple[collections.Counter, collections.Counter]:
    """Counts of (tgraph says accessible, motion ok) and of failure reasons."""
    counts: collections.Counter = collections.Counter()
    reasons: collections.Counter = collections.Counter()
    executor = None
    try:
        for k in tqdm(range(n_scenes), desc="scenes"):
            scene = mid_episode(Scene.sample(n_objects, np.random.default_rng(seed + k)), relocated)
            if executor is None:
                executor = PlannedExecutor(scene, speed=1.0)
            executor.reset(scene)
            for r in range(scene.num_robots):
                access = tgraph.accessible(scene, r)
                for o in sorted(scene.present):
                    out = executor.plan(scene, o, r)
                    counts[(o in access, out.ok)] += 1
                    if o in access and not out.ok:
                        reasons[out.reason.split(":")[0] + ": " + out.reason.split(":")[-1].strip()] += 1
    finally:
        if executor is not None:
            executor.close()
    return counts, reasons


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=10)
    parser.add_argument("--n-objects", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--relocated", type=int, default=0, help="objects of the plan taken out first")
    args = parser.parse_args(argv)
    c, reasons = classify(args.scenes, args.n_objects, args.seed, args.relocated)
    acc, blk = c[(True, True)] + c[(True, False)], c[(False, True)] + c[(False, False)]
    print(f"| pairs | accessible | motion ok when accessible | false access | blocked | false block |")
    print(f"|---|---|---|---|---|---|")
    print(
        f"| {acc + blk} | {acc} | {c[(True, True)]} | {c[(True, False)] / max(acc, 1):.1%} "
        f"| {blk} | {c[(False, True)] / max(blk, 1):.1%} |"
    )
    print("false-access reasons:", dict(reasons.most_common()))


if __name__ == "__main__":
    main()

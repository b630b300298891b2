"""One episode in ``motion="physics"``: the planned schedule executed with PyBullet dynamics.

    python examples/physics_episode.py --n-objects 12 --seed 0 --out physics.gif

Prints the planned makespan beside the simulated execution time and what the
simulation did (drops, displaced and toppled objects), and saves a GIF of the
execution (a frame every 0.5 simulated seconds).
"""

from __future__ import annotations

import argparse

import gymnasium as gym

import dual_retrieval_env  # noqa: F401
from baselines import make_policy
from dual_retrieval_env.render import record_physics_gif


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-objects", type=int, default=12)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--policy", default="search")
    ap.add_argument("--camera", default="front", choices=["front", "top", "side"])
    ap.add_argument("--size", type=int, nargs=2, default=(320, 240), metavar=("W", "H"))
    ap.add_argument("--out", default="physics.gif")
    args = ap.parse_args(argv)
    env = gym.make(
        "DualRetrieval-v0",
        n_objects=args.n_objects,
        motion="physics",
        render_mode="rgb_array",
        render_size=tuple(args.size),
        camera=args.camera,
    )
    try:
        m = record_physics_gif(env, make_policy(args.policy), args.out, seed=args.seed)
    finally:
        env.close()
    print(f"success: {m['success']}, tasks: {m['relocated']}, allocation (object, robot): {m['allocation']}")
    print(f"makespan (planned): {m['makespan']:.2f} s, execution time (simulated): {m['execution_time']:.2f} s")
    print(f"drops: {m['drops']}, displaced: {m['displaced']}, toppled: {m['toppled']}, fell: {m['fell']}")
    print(f"GIF: {args.out}")
    return m


if __name__ == "__main__":
    main()

"""Train a MaskablePPO allocator, then compare it with the baselines on held-out scenes.

    pip install torch==2.13.0 && pip install -e ".[rl]"
    python examples/train_allocator.py --timesteps 200000 --out runs/ppo_n12
    tensorboard --logdir runs/ppo_n12/tb

Training uses the fast geometry-only motion model (``motion="geometric"``); the same
model can be evaluated with ``--eval-motion planned`` (PyBullet motions), as the
spaces do not depend on the motion mode.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from agents import MissingExtraError, train
from agents.evaluate import BASELINE_NAMES, TEST_SEED, compare, default_policies, markdown_table


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-objects", type=int, default=12)
    parser.add_argument("--timesteps", type=int, default=200_000)
    parser.add_argument("--n-envs", type=int, default=2)
    parser.add_argument("--n-steps", type=int, default=256, help="rollout steps per env")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("runs/ppo"))
    parser.add_argument("--episodes", type=int, default=100, help="held-out test scenes")
    parser.add_argument("--eval-motion", choices=("geometric", "planned"), default="geometric")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)

    try:
        model = train(
            n_objects=args.n_objects,
            timesteps=args.timesteps,
            n_envs=args.n_envs,
            n_steps=args.n_steps,
            seed=args.seed,
            out=args.out,
            eval_freq=max(args.timesteps // 10, 1),
            eval_episodes=20,
            checkpoint_freq=max(args.timesteps // 4, 1),
            progress_bar=not args.no_progress,
        )
    except MissingExtraError as e:
        print(e, file=sys.stderr)
        return 2
    print(f"trained model: {model}")
    seeds = range(TEST_SEED, TEST_SEED + args.episodes)
    results = compare(default_policies(model, BASELINE_NAMES), seeds, args.n_objects, args.eval_motion)
    print(
        f"\nN = {args.n_objects}, motion {args.eval_motion}, {args.episodes} held-out scenes (seeds {seeds.start}...)\n"
    )
    print(markdown_table(results, "ppo"))
    return 0


if __name__ == "__main__":
    sys.exit(main())

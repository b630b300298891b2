"""A full random masked episode at N = 12: metrics, a rendered frame, a Gantt chart.

python examples/quickstart.py [--motion planned|tgraph] [--seed 0] [--out-dir .]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np

import dual_retrieval_env  # noqa: F401  (registers DualRetrieval-v0)
from dual_retrieval_env.plots import plot_gantt
from dual_retrieval_env.render import save_png


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--motion", default="planned", choices=["planned", "geometric"])
    parser.add_argument("--n-objects", type=int, default=12)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out-dir", default=".")
    args = parser.parse_args(argv)
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)

    env = gym.make("DualRetrieval-v0", n_objects=args.n_objects, motion=args.motion, render_mode="rgb_array")
    rng = np.random.default_rng(args.seed)
    obs, info = env.reset(seed=args.seed)
    save_png(env.render(), out / "frame_start.png")
    done = False
    while not done:
        action = int(rng.choice(np.flatnonzero(info["action_mask"])))
        obj, robot = env.unwrapped.decode(action)
        obs, reward, terminated, truncated, info = env.step(action)
        status = "motion failed" if info["motion_failed"] else f"reward {reward:7.2f}"
        print(f"object {obj:2d} by robot {robot}: {status}  makespan {info['makespan']:6.2f} s")
        done = terminated or truncated
    save_png(env.render(), out / "frame_end.png")
    plot_gantt(env.unwrapped.schedule, out / "gantt.png")
    metrics = info["metrics"]
    for key, value in metrics.items():
        print(f"{key:>24}: {value}")
    print(f"saved {out / 'frame_start.png'}, {out / 'frame_end.png'} and {out / 'gantt.png'}")
    env.close()
    return metrics


if __name__ == "__main__":
    main()

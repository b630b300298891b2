"""Search's makespan against the velocity/acceleration scaling of the Panda's limits.

Runs the Search policy in ``motion="planned"`` on the same seeds for each scaling
factor and prints the mean makespan beside the paper's Search makespan at N = 20
(72.4 s, Table II: a Unity dynamic simulation with MoveIt-planned motions), and the
scaling whose mean is closest. Every duration comes from the planned trajectories
(datasheet joint limits times the scaling factors, plus the gripper's finger-travel
times); no wall clock enters a makespan.

MoveIt's ``panda_moveit_config`` (config/joint_limits.yaml) ships
``default_velocity_scaling_factor: 0.1`` and ``default_acceleration_scaling_factor:
0.1``, and its acceleration limits are a quarter of the datasheet's (3.75, 1.875,
2.5, 3.125, 3.75, 5, 5 rad/s^2), so an unmodified MoveIt Panda moves at speed 0.1
and acceleration 0.025 of the datasheet limits here.

    python benchmarks/time_scaling.py --n-objects 20 --episodes 3 --speeds 1.0 0.3 0.1
    python benchmarks/time_scaling.py --speeds 0.1 --accel-scalings 0.025   # MoveIt defaults
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import dual_retrieval_env  # noqa: F401 - registers DualRetrieval-v0
from baselines import make_policy
from dual_retrieval_env.episode import play_episode

PAPER_SEARCH_MAKESPAN_N20 = 72.4  #: s, the paper's Table II (Search, N = 20)
MOVEIT_DEFAULT = (0.1, 0.1 / 4)  #: panda_moveit_config: velocity, acceleration vs the datasheet


def makespans(n_objects: int, seeds: list[int], speed: float, accel_scaling: float) -> list[float]:
    """Search's makespan (s) on each seed at the given scaling factors."""
    env = gym.make("DualRetrieval-v0", n_objects=n_objects, motion="planned", speed=speed, accel_scaling=accel_scaling)
    policy = make_policy("search")
    try:
        return [float(play_episode(env, policy, seed).metrics["makespan"]) for seed in seeds]
    finally:
        env.close()


def main(argv: list[str] | None = None) -> None:
    """Parse arguments, run every scaling, print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-objects", type=int, default=20)
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0, help="first seed; episodes use seed, seed + 1, ...")
    parser.add_argument("--speeds", type=float, nargs="+", default=[1.0, 0.5, 0.3, 0.2, 0.1])
    parser.add_argument(
        "--accel-scalings", type=float, nargs="+", default=None, help="one per speed (default: equal to the speed)"
    )
    args = parser.parse_args(argv)
    accels = args.accel_scalings or args.speeds
    if len(accels) != len(args.speeds):
        parser.error("--accel-scalings needs one value per speed")
    seeds = list(range(args.seed, args.seed + args.episodes))
    print(f"Search, motion=planned, N = {args.n_objects}, seeds {seeds[0]}..{seeds[-1]}")
    print(f"{'speed':>6} {'accel':>6} {'mean makespan (s)':>18} {'std':>6}  per seed")
    means = {}
    for vs, acs in zip(args.speeds, accels):
        ms = makespans(args.n_objects, seeds, vs, acs)
        means[(vs, acs)] = float(np.mean(ms))
        print(f"{vs:>6.3g} {acs:>6.3g} {np.mean(ms):>18.1f} {np.std(ms):>6.1f}  " + " ".join(f"{m:.1f}" for m in ms))
    best = min(means, key=lambda k: abs(means[k] - PAPER_SEARCH_MAKESPAN_N20))
    print(f"paper (Table II, Search, N = 20, Unity + MoveIt): {PAPER_SEARCH_MAKESPAN_N20} s")
    print(f"closest: speed {best[0]:g}, accel_scaling {best[1]:g} -> {means[best]:.1f} s")
    print(
        f"note: MoveIt's panda_moveit_config defaults to velocity/acceleration scaling 0.1 with acceleration "
        f"limits at 1/4 of the datasheet, i.e. speed={MOVEIT_DEFAULT[0]:g}, accel_scaling={MOVEIT_DEFAULT[1]:g} here"
    )


if __name__ == "__main__":
    main()

"""Evaluating allocators on held-out scenes: a trained model against the baselines.

Every policy plays the same scenes: episode k is ``env.reset(seed=seeds_start + k)``
(held out from training, whose envs are seeded 0, 1, ... and from the evaluation
during training, seeds 10_000...). Reported per policy: mean and std of the
makespan (s), the turn-taking rate, the success rate, tasks per episode and the
policy's own compute per decision. The makespan, turn-taking and task means are
over the solved episodes only (a failed episode stops early, so its makespan would
flatter the policy that failed); the paired win rate compares the seeds both
policies solved. ``random-masked`` picks uniformly among the
unmasked (object, robot) pairs, the floor any learner must beat; the built-in
``random`` baseline is stronger (it follows the T-graph plans and only draws the
robot at random).

``python -m agents.evaluate runs/x/model.zip --episodes 100`` prints a Markdown
table (and writes JSON with ``--json``).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from baselines.bench.report import comparison_table, summarize_episodes
from dual_retrieval_env.episode import play_episode

#: The one reporting module's (:mod:`baselines.bench.report`) names, where callers found them.
summarize, markdown_table = summarize_episodes, comparison_table

#: First reset seed of the held-out test scenes.
TEST_SEED = 20_000
BASELINE_NAMES: tuple[str, ...] = ("search", "greedy", "distance", "random")


class RandomMaskedPolicy:
    """Uniform choice among the unmasked actions (seeded by :meth:`reset`)."""

    name = "random-masked"

    def __init__(self) -> None:
        self.rng = np.random.default_rng()

    def reset(self, seed: int | None = None) -> None:
        """Reseed the generator."""
        self.rng = np.random.default_rng(seed)

    def __call__(self, obs: Mapping[str, Any], info: Mapping[str, Any]) -> int:
        """A uniformly random unmasked action (0 when all are masked)."""
        valid = np.flatnonzero(info["action_mask"])
        return int(self.rng.choice(valid)) if valid.size else 0


def make_env(n_objects: int = 12, motion: str = "geometric", max_objects: int | None = None, **kwargs: Any) -> gym.Env:
    """A ``DualRetrieval-v0`` env for evaluation."""
    import dual_retrieval_env  # noqa: F401 - registers the id

    return gym.make("DualRetrieval-v0", n_objects=n_objects, max_objects=max_objects, motion=motion, **kwargs)


def run_episodes(policy: Callable, env: gym.Env, seeds: Sequence[int]) -> list[dict[str, Any]]:
    """Play one episode per seed; one row of metrics per episode.

    ``policy.reset(seed)`` (if present) is called with the episode's seed.
    """
    rows = []
    for seed in seeds:
        log = play_episode(env, policy, int(seed))
        m = log.metrics
        rows.append(
            {
                "seed": int(seed),
                "makespan": float(m["makespan"]),
                "turn_taking_rate": float(m["turn_taking_rate"]),
                "success": bool(m["success"]),
                "relocated": int(m["relocated"]),
                "steps": log.steps,
                "invalid_actions": log.invalid,
                "decision_time": log.decision_time / max(log.steps, 1),
            }
        )
    return rows


def compare(
    policies: Mapping[str, Callable],
    seeds: Sequence[int],
    n_objects: int = 12,
    motion: str = "geometric",
    max_objects: int | None = None,
) -> dict[str, dict[str, Any]]:
    """Every policy on the same seeds: ``{name: {"summary": ..., "rows": [...]}}``."""
    env = make_env(n_objects, motion, max_objects)
    try:
        out = {}
        for name, policy in policies.items():
            rows = run_episodes(policy, env, seeds)
            out[name] = {"summary": summarize_episodes(rows), "rows": rows}
        return out
    finally:
        env.close()


def default_policies(model: str | Path | None, baselines: Sequence[str] = BASELINE_NAMES) -> dict[str, Callable]:
    """The trained model (if given), ``random-masked`` and the available built-in baselines."""
    policies: dict[str, Callable] = {}
    if model is not None:
        from agents.policy import load_policy

        policies["ppo"] = load_policy(model)
    policies["random-masked"] = RandomMaskedPolicy()
    if baselines:
        try:
            from baselines import make_policy
        except ImportError:
            return policies
        for name in baselines:
            policies[name] = make_policy(name)
    return policies


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m agents.evaluate MODEL``: the comparison table on held-out seeds."""
    p = argparse.ArgumentParser(prog="python -m agents.evaluate", description=__doc__.splitlines()[0])
    p.add_argument("model", nargs="?", default=None, help="model.zip or training directory (omit: baselines only)")
    p.add_argument("--n-objects", type=int, default=12)
    p.add_argument("--max-objects", type=int, default=None)
    p.add_argument("--motion", choices=("geometric", "planned"), default="geometric")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seeds-start", type=int, default=TEST_SEED)
    p.add_argument("--baselines", nargs="*", default=list(BASELINE_NAMES), help="built-in policies to compare")
    p.add_argument("--json", type=Path, default=None, help="write summaries and rows here")
    args = p.parse_args(argv)
    from agents.extra import MissingExtraError

    try:
        policies = default_policies(args.model, args.baselines)
    except (MissingExtraError, FileNotFoundError, ValueError) as e:
        print(f"{p.prog}: error: {e}", file=sys.stderr)
        return 2
    seeds = range(args.seeds_start, args.seeds_start + args.episodes)
    results = compare(policies, seeds, args.n_objects, args.motion, args.max_objects)
    print(f"N = {args.n_objects}, motion {args.motion}, seeds {seeds.start}..{seeds.stop - 1}\n")
    print(comparison_table(results, "ppo" if args.model else None))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

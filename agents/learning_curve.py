"""The learning curve of a training run: held-out makespan against steps, beside the planners' levels.

``python -m agents.learning_curve RUN_DIR`` (also ``dual-retrieval train --plot RUN_DIR``)
reads the held-out evaluations of a run (``RUN_DIR/eval/evaluations.npz``, written by
the training's evaluation callback: the return of every episode of every evaluation)
and draws the mean makespan of each evaluation against the training steps, with a 95 %
confidence band of the mean, into ``RUN_DIR/learning_curve.png``.

The horizontal lines are the built-in planners on the same held-out scenes: each of
``--baselines`` (default ``search`` and ``makespan``) plays the env of the run's
``config.json`` (its id and ``env_kwargs``, the evaluation's) from the same reset
seeds (``eval_seeds_start`` on), and its level is its mean makespan over all of
those episodes, as the curve's points are. The levels are kept in
``RUN_DIR/eval/baselines.json`` and computed again only when the env, the seeds or
the policy list change. The curve needs the makespan reward (the return is then minus
the makespan); the run needs no rl extra to be plotted.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.config import EVAL_SEED

__all__ = ["BASELINES", "baseline_levels", "plot_curve", "plot_main", "read_curve"]

#: The planners drawn as levels unless told otherwise.
BASELINES: tuple[str, ...] = ("search", "makespan")
CURVE_NAME = "learning_curve.png"
#: Colours of the levels, in turn (the curve is blue).
LEVEL_COLOURS = ("tab:red", "tab:green", "tab:purple", "tab:orange", "tab:brown", "tab:pink", "tab:gray", "tab:olive")


def _record(run: Path) -> dict[str, Any]:
    path = run / "config.json"
    if not path.is_file():
        raise ValueError(f"{run} holds no config.json: not a training run directory")
    return json.loads(path.read_text())


def read_curve(run: str | Path) -> dict[str, np.ndarray]:
    """A run's held-out evaluations as makespans.

    Returns:
        ``timesteps`` (E,), ``makespan`` (E,) means, ``ci`` (E,) half-widths of their
        95 % confidence intervals, ``episodes`` (E, K) every episode's makespan.

    Raises:
        ValueError: If the run has no evaluations or was not trained on the makespan reward.
    """
    run = Path(run)
    reward = _record(run).get("env_kwargs", {}).get("reward", "makespan")
    if reward != "makespan":
        raise ValueError(f"{run} was trained on reward={reward!r}; the curve needs the makespan reward")
    path = run / "eval" / "evaluations.npz"
    if not path.is_file():
        raise ValueError(f"no held-out evaluations in {run} (eval/evaluations.npz; was --eval-freq 0?)")
    with np.load(path) as data:
        steps, returns = np.asarray(data["timesteps"]), np.asarray(data["results"], dtype=float)
    makespans = -returns
    k = makespans.shape[1]
    ci = 1.96 * makespans.std(axis=1, ddof=1) / np.sqrt(k) if k > 1 else np.zeros(len(steps))
    return {"timesteps": steps, "makespan": makespans.mean(axis=1), "ci": ci, "episodes": makespans}


def baseline_levels(run: str | Path, policies: Sequence[str] = BASELINES) -> dict[str, float]:
    """Each policy's mean makespan on the run's held-out scenes (cached in ``eval/baselines.json``).

    Raises:
        ValueError: For an unknown policy, or a run without its evaluation settings.
    """
    import gymnasium as gym

    import dual_retrieval_env  # noqa: F401 - registers the ids
    from baselines.policies.registry import resolve_policy
    from dual_retrieval_env.episode import play_episode

    run = Path(run)
    record = _record(run)
    key = {
        "env_id": record.get("env_id", "DualRetrieval-v0"),
        "env_kwargs": record["env_kwargs"],
        "seeds_start": record.get("eval_seeds_start", EVAL_SEED),
        "episodes": record["eval_episodes"],
    }
    cache = run / "eval" / "baselines.json"
    levels = json.loads(cache.read_text()) if cache.is_file() else {}
    if levels.get("evaluation") != key:
        levels = {"evaluation": key, "makespan": {}}
    todo = [p for p in policies if p not in levels["makespan"]]
    if todo:
        env = gym.make(key["env_id"], **key["env_kwargs"])
        try:
            seeds = range(key["seeds_start"], key["seeds_start"] + key["episodes"])
            for name in todo:
                policy = resolve_policy(name)
                spans = [float(play_episode(env, policy, seed).metrics["makespan"]) for seed in seeds]
                levels["makespan"][name] = float(np.mean(spans))
        finally:
            env.close()
        cache.parent.mkdir(parents=True, exist_ok=True)
        cache.write_text(json.dumps(levels, indent=2) + "\n")
    return {p: levels["makespan"][p] for p in policies}


def plot_curve(run: str | Path, policies: Sequence[str] = BASELINES, out: str | Path | None = None) -> Path:
    """Draw the run's learning curve with the policies' levels; the PNG's path (default ``RUN/learning_curve.png``)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    run = Path(run)
    record, curve = _record(run), read_curve(run)
    levels = baseline_levels(run, policies)
    fig, ax = plt.subplots(figsize=(7, 4.2))
    x, y, ci = curve["timesteps"], curve["makespan"], curve["ci"]
    label = f"ppo ({record.get('policy', 'mlp')}), deterministic"
    ax.plot(x, y, marker="o", ms=3, color="tab:blue", label=label)
    ax.fill_between(x, y - ci, y + ci, color="tab:blue", alpha=0.2, lw=0)
    for (name, level), colour in zip(levels.items(), itertools.cycle(LEVEL_COLOURS)):
        ax.axhline(level, color=colour, ls="--", lw=1.2, label=f"{name}: {level:.2f} s")
    kwargs = record["env_kwargs"]
    ax.set_title(
        f"{record.get('env_id', 'DualRetrieval-v0')}, {kwargs.get('motion')}, N = {kwargs['n_objects']}: "
        f"{curve['episodes'].shape[1]} held-out scenes"
    )
    ax.set_xlabel("training steps")
    ax.set_ylabel("mean makespan (s)")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    path = Path(out) if out is not None else run / CURVE_NAME
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_main(run: str | Path, policies: Sequence[str] = BASELINES, out: str | Path | None = None) -> int:
    """Draw the curve, print its points and levels; 0, or 2 (with a message) for a bad run directory."""
    try:
        path = plot_curve(run, policies, out)
    except (ValueError, KeyError) as e:
        print(f"learning curve: error: {e}", file=sys.stderr)
        return 2
    curve = read_curve(run)
    levels = baseline_levels(run, policies)
    print("| steps | makespan (s) | 95 % CI |\n|---|---|---|")
    for t, m, c in zip(curve["timesteps"], curve["makespan"], curve["ci"]):
        print(f"| {int(t)} | {m:.2f} | ±{c:.2f} |")
    print("\n" + ", ".join(f"{name}: {level:.2f} s" for name, level in levels.items()))
    print(f"learning curve written to {path}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m agents.learning_curve RUN_DIR``."""
    p = argparse.ArgumentParser(prog="python -m agents.learning_curve", description=__doc__.splitlines()[0])
    p.add_argument("run", type=Path, metavar="RUN_DIR", help="a training run's --out")
    p.add_argument("--baselines", nargs="*", default=list(BASELINES), help="built-in policies drawn as levels")
    p.add_argument("--out", type=Path, default=None, help=f"the PNG (default: RUN_DIR/{CURVE_NAME})")
    args = p.parse_args(argv)
    return plot_main(args.run, args.baselines, args.out)


if __name__ == "__main__":
    sys.exit(main())

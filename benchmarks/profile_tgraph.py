"""Where geometric-mode time goes: cProfile of ``env.reset`` and ``env.step``.

A random masked policy plays whole episodes in ``motion="geometric"``; one profiler
records the resets and another the steps, so each table shows only its own calls.
Rows are the top functions by cumulative time, with the share of the profiled total
(the profiler's own overhead inflates the absolute times by about 2x; read shares).

    python -m benchmarks.profile_tgraph --n-objects 12 --episodes 40
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # `python benchmarks/profile_tgraph.py` from anywhere
    sys.path.insert(0, str(ROOT))

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import dual_retrieval_env  # noqa: E402, F401
from benchmarks.common import table  # noqa: E402


def profile(n: int, episodes: int, seed: int = 0) -> tuple[pstats.Stats, pstats.Stats, int]:
    """Profiles of the resets and of the steps of ``episodes`` random episodes; also the step count."""
    env = gym.make("DualRetrieval-v0", n_objects=n, motion="geometric")
    env.reset(seed=seed)  # imports and capability maps outside the profile
    rng = np.random.default_rng(seed)
    on_reset, on_step = cProfile.Profile(), cProfile.Profile()
    steps = 0
    for e in range(episodes):
        on_reset.enable()
        _, info = env.reset(seed=seed + e + 1)
        on_reset.disable()
        done = False
        while not done:
            a = int(rng.choice(np.flatnonzero(info["action_mask"])))
            on_step.enable()
            _, _, term, trunc, info = env.step(a)
            on_step.disable()
            steps += 1
            done = term or trunc
    env.close()
    return pstats.Stats(on_reset), pstats.Stats(on_step), steps


def _name(key: tuple) -> str:
    filename, line, name = key
    if filename == "~":
        return name  # a C builtin
    parts = Path(filename).parts
    for top in ("dual_retrieval_env", "networkx", "numpy", "gymnasium", "baselines"):
        if top in parts:
            filename = "/".join(parts[parts.index(top) :])
            break
    else:
        filename = parts[-1]
    return f"{filename}:{line}({name})"


def top_table(stats: pstats.Stats, calls: int, rows: int = 15) -> tuple[list[str], list[list]]:
    """Header and rows: the top ``rows`` functions by cumulative time, per call of the profiled entry."""
    total = stats.total_tt
    entries = sorted(stats.stats.items(), key=lambda kv: kv[1][3], reverse=True)
    header = ["function", "calls / profiled call", "cumulative (ms / profiled call)", "share of total", "own (ms)"]
    body = []
    for key, (_cc, nc, tt, ct, _callers) in entries:
        name = _name(key)
        if "cProfile" in name or name.startswith(("gymnasium/", "<built-in method builtins.exec")):
            continue  # the wrappers around env.reset / env.step repeat its row
        body.append(
            [
                f"`{name}`",
                f"{nc / calls:.1f}",
                f"{1000 * ct / calls:.3f}",
                f"{100 * ct / total:.0f} %",
                f"{1000 * tt / calls:.3f}",
            ]
        )
        if len(body) == rows:
            break
    return header, body


def main(argv: list[str] | None = None) -> int:
    """Print both tables as Markdown."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-objects", type=int, default=12)
    ap.add_argument("--episodes", type=int, default=40)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rows", type=int, default=15)
    args = ap.parse_args(argv)
    resets, steps_stats, steps = profile(args.n_objects, args.episodes, args.seed)
    for title, stats, calls in (("reset", resets, args.episodes), ("step", steps_stats, steps)):
        print(
            f"\n{title}: {calls} calls, {1000 * stats.total_tt / calls:.2f} ms per call under the profiler "
            f"(N = {args.n_objects}, {args.episodes} episodes, seed {args.seed})\n"
        )
        print(table(*top_table(stats, calls, args.rows)))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Speed of the working tree against a baseline commit, measured side by side.

    python benchmarks/compare.py                      # against 8a2372f (~6 min)
    python benchmarks/compare.py --baseline d707f78 --quick   # (< 3 min)

The baseline is checked out into a temporary ``git worktree`` (removed at the end).
Both sides run the same measurement script (:data:`CHILD`, below) in a fresh
subprocess with ``PYTHONPATH=<that tree>``, so each imports its own package (the
table's first rows print each side's ``dual_retrieval_env.__file__``). The script
uses only the public API both commits share (``gym.make("DualRetrieval-v0",
n_objects=..., motion=...)``, ``reset(seed=)``, ``step``, ``info["action_mask"]``,
``info["metrics"]``), so one script measures both and a ratio reflects the package
alone. Repetitions alternate (baseline, working tree, baseline, ...), so a change in
the machine's load hits both sides alike; each figure is the median over repetitions.

Figures, per side:

* geometric mode, N = 12 and 20: a random masked policy (seeded) plays whole episodes
  for ``--seconds``; steps/s counts resets in the time; reset (ms) is one
  ``env.reset(seed=)`` (sampling included), step (ms) one ``env.step``;
* Search, N = 20 (``--search-n``): ``baselines.search_allocation`` on the initial
  scene of ``--search-scenes`` sampled scenes, each with a cold T-graph cache
  (``tgraph.clear_caches()``), so the T-graphs of the states it visits count (the
  "Search" figure, as ``benchmarks/planning.py`` measures it), mean ms;
* planned mode, N = 12 and 20 (``--planned-n``): ``info["metrics"]["planning_time_per_task"]``
  (the TAMP time per task) of ``--tamp-episodes`` random-policy episodes, and their
  env steps/s (wall time of the episodes, resets included; on commits
  before the sequencer's checks counted as TAMP time, they count only here).

Ratios are new / old speed: for times, old time / new time (above 1: faster).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_BASELINE = "8a2372f"

#: The measurement script both sides run (public API only; argument: a JSON job).
CHILD = r"""
import contextlib, json, os, sys, time
import numpy as np
import gymnasium as gym
import dual_retrieval_env

job = json.loads(sys.argv[1])

@contextlib.contextmanager
def quiet():  # pybullet prints on connect (C-level stdout)
    sys.stdout.flush(); saved = os.dup(1)
    with open(os.devnull, "w") as null:
        os.dup2(null.fileno(), 1)
        try:
            yield
        finally:
            sys.stdout.flush(); os.dup2(saved, 1); os.close(saved)

def geometry_only_env(n):  # the mode's name changed ("tgraph" before): each side gets its own
    try:
        return gym.make("DualRetrieval-v0", n_objects=n, motion="geometric")
    except ValueError:
        return gym.make("DualRetrieval-v0", n_objects=n, motion="tgraph")

def tgraph(n, seconds, seed):
    env = geometry_only_env(n)
    env.reset(seed=seed)  # imports, maps and caches warm outside the timer
    rng = np.random.default_rng(seed)
    t_reset = t_step = 0.0
    steps = episodes = 0
    while t_reset + t_step < seconds or episodes < 2:
        t0 = time.perf_counter()
        _, info = env.reset(seed=seed + 1 + episodes)
        t_reset += time.perf_counter() - t0
        done = False
        while not done:
            a = int(rng.choice(np.flatnonzero(info["action_mask"])))
            t0 = time.perf_counter()
            _, _, term, trunc, info = env.step(a)
            t_step += time.perf_counter() - t0
            steps += 1
            done = term or trunc
        episodes += 1
    env.close()
    return {"steps_per_s": steps / (t_reset + t_step), "reset_ms": 1e3 * t_reset / episodes,
            "step_ms": 1e3 * t_step / steps, "episodes": episodes, "steps": steps}

def planned(n, episodes, seed):
    with quiet():
        env = gym.make("DualRetrieval-v0", n_objects=n, motion="planned")
    rng = np.random.default_rng(seed)
    per_task, tasks, steps, wall = [], 0, 0, 0.0
    for e in range(episodes):
        t0 = time.perf_counter()
        with quiet():
            _, info = env.reset(seed=seed + e)
        for _ in range(4 * n + 4):
            a = int(rng.choice(np.flatnonzero(info["action_mask"])))
            with quiet():
                _, _, term, trunc, info = env.step(a)
            steps += 1
            if term or trunc:
                break
        wall += time.perf_counter() - t0
        m = info.get("metrics")
        if m:
            per_task.append(float(m["planning_time_per_task"]))
            tasks += int(m["relocated"])
    env.close()
    return {"tamp_per_task_s": float(np.mean(per_task)) if per_task else None, "tasks": tasks,
            "steps_per_s": steps / wall if wall else None}

def search(n, scenes, seed):
    from baselines import search_allocation
    from dual_retrieval_env import tgraph as tg
    from dual_retrieval_env import Scene
    states = [Scene.sample(n, np.random.default_rng(seed + k)) for k in range(scenes)]
    search_allocation(states[0])  # imports and maps warm outside the timer
    total = 0.0
    for s in states:
        tg.clear_caches()  # cold: the T-graphs of the states it visits are built inside
        t0 = time.perf_counter()
        search_allocation(s)
        total += time.perf_counter() - t0
    return {"ms": 1e3 * total / scenes}

out = {"file": dual_retrieval_env.__file__}
for n in job["n"]:
    out[f"tgraph_{n}"] = tgraph(n, job["seconds"], job["seed"])
for n in job.get("search_n", []):
    out[f"search_{n}"] = search(n, job["search_scenes"], job["seed"])
if job["tamp_episodes"]:
    for n in job.get("planned_n", [12]):
        out[f"planned_{n}"] = planned(n, job["tamp_episodes"], job["seed"])
print("@@" + json.dumps(out))
"""


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    """The command line."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--baseline", default=DEFAULT_BASELINE, help=f"commit to compare against (default {DEFAULT_BASELINE})"
    )
    ap.add_argument("--quick", action="store_true", help="2 repetitions, 3 s per tgraph figure, 1 planned episode")
    ap.add_argument("--reps", type=int, default=None, help="repetitions per side (3; quick 2)")
    ap.add_argument("--seconds", type=float, default=None, help="timed seconds per tgraph figure (10; quick 3)")
    ap.add_argument("--n-objects", type=int, nargs="+", default=[12, 20], help="geometric-mode N values")
    ap.add_argument("--tamp-episodes", type=int, default=None, help="planned episodes per N (2; quick 1; 0 skips)")
    ap.add_argument("--planned-n", type=int, nargs="+", default=[12, 20], help="planned-mode N values")
    ap.add_argument("--search-n", type=int, nargs="*", default=[20], help="N values of the cold Search figure")
    ap.add_argument("--search-scenes", type=int, default=10, help="scenes per Search figure")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    args.reps = args.reps or (2 if args.quick else 3)
    args.seconds = args.seconds or (3.0 if args.quick else 10.0)
    if args.tamp_episodes is None:
        args.tamp_episodes = 1 if args.quick else 2
    return args


def run_side(tree: Path, job: dict, timeout: float = 1800) -> dict:
    """Run :data:`CHILD` with ``tree`` first on the path; its JSON result."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    proc = subprocess.run(
        [sys.executable, "-c", CHILD, json.dumps(job)],
        cwd=tree,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("@@")]
    if proc.returncode != 0 or not lines:
        raise RuntimeError(f"measurement in {tree} failed:\n{proc.stderr[-2000:]}")
    return json.loads(lines[-1][2:])


def figures(result: dict) -> dict[str, float | None]:
    """The flat figures of one side's result: name -> value (None if not measured)."""
    out: dict[str, float | None] = {}
    for key, val in result.items():
        if key.startswith("tgraph_"):
            n = key.split("_")[1]
            out[f"tgraph N={n} steps/s (resets incl.)"] = val["steps_per_s"]
            out[f"tgraph N={n} reset (ms)"] = val["reset_ms"]
            out[f"tgraph N={n} step (ms)"] = val["step_ms"]
        elif key.startswith("search_"):
            out[f"Search N={key.split('_')[1]} cold (ms)"] = val["ms"]
        elif key.startswith("planned_"):
            n = key.split("_")[1]
            out[f"planned N={n} TAMP / task (s)"] = val["tamp_per_task_s"]
            if "steps_per_s" in val:
                out[f"planned N={n} steps/s (resets incl.)"] = val["steps_per_s"]
    return out


def median_figures(results: list[dict]) -> dict[str, float | None]:
    """Per figure, the median over repetitions (None where a repetition lacks it)."""
    flat = [figures(r) for r in results]
    out = {}
    for name in flat[0]:
        vals = [f[name] for f in flat if f.get(name) is not None]
        out[name] = statistics.median(vals) if vals else None
    return out


def ratio(name: str, old: float | None, new: float | None) -> float | None:
    """new / old speed: a rate's quotient, or a time's inverse quotient."""
    if not old or not new:
        return None
    return new / old if "/s" in name else old / new


def compare_table(old: dict, new: dict, labels: tuple[str, str]) -> str:
    """A Markdown table of both sides' median figures and the ratio new / old speed."""
    from benchmarks.common import fmt, table

    rows = [
        [
            name,
            fmt(old.get(name)),
            fmt(new.get(name)),
            (f"{r:.2f}x" if (r := ratio(name, old.get(name), new.get(name))) else "n/a"),
        ]
        for name in old
    ]
    return table(["figure", labels[0], labels[1], "speed ratio new / old"], rows)


def _git(*args: str) -> str:
    return subprocess.run(["git", *args], cwd=ROOT, check=True, capture_output=True, text=True).stdout.strip()


def main(argv: list[str] | None = None) -> int:
    """Measure both sides, alternating; print the table."""
    args = parse(argv)
    sha = _git("rev-parse", "--short", args.baseline)
    tmp = Path(tempfile.mkdtemp(prefix="compare-baseline-"))
    # No scene bank there: both sides sample their scenes (the baseline may have no banks).
    os.environ["DUAL_RETRIEVAL_BANKS"] = str(tmp / "no-scene-banks")
    tree = tmp / "tree"
    _git("worktree", "add", "--detach", str(tree), sha)
    job = {
        "n": args.n_objects,
        "seconds": args.seconds,
        "seed": args.seed,
        "tamp_episodes": args.tamp_episodes,
        "planned_n": args.planned_n,
        "search_n": args.search_n,
        "search_scenes": args.search_scenes,
    }
    old, new = [], []
    try:
        for rep in range(args.reps):
            for side, results, path in (("baseline", old, tree), ("working tree", new, ROOT)):
                results.append(run_side(path, job))
                print(
                    f"rep {rep + 1}/{args.reps} {side}: {json.dumps(figures(results[-1]))}", file=sys.stderr, flush=True
                )
    finally:
        _git("worktree", "remove", "--force", str(tree))
        shutil.rmtree(tmp, ignore_errors=True)
    head = _git("rev-parse", "--short", "HEAD")
    dirty = " + uncommitted changes" if _git("status", "--porcelain", "--untracked-files=no") else ""
    print(f"baseline {sha}: dual_retrieval_env from {old[0]['file']}")
    print(f"working tree {head}{dirty}: dual_retrieval_env from {new[0]['file']}")
    print(
        f"{args.reps} alternating repetitions per side, medians; {args.seconds:g} s per tgraph figure, "
        f"{args.tamp_episodes} planned episode(s); seed {args.seed}\n"
    )
    print(compare_table(median_figures(old), median_figures(new), (f"baseline {sha}", f"working tree {head}")))
    return 0


if __name__ == "__main__":
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    sys.exit(main())

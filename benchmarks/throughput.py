"""Env throughput (steps/s, episodes/s) and resident memory after many resets.

Throughput: random masked actions (the policy costs nothing), whole episodes, for
one env and for a 2-worker ``gym.make_vec(..., vectorization_mode="async")``. In the
vector env, masks come from ``envs.call("action_masks")``; after an episode ends
the next vector step of that worker is an autoreset step (its mask is empty, any
action goes), which is not counted as a step. Each measurement runs until both a
minimum number of episodes and a minimum wall time are reached, or a time cap.

Memory: ``VmRSS`` after 1, 100 and 1,000 resets (tgraph mode) and after 1 and 100
resets (planned mode), each in a fresh subprocess (``python -m
benchmarks.throughput --memory MODE COUNTS``) so earlier benchmarks do not pollute it.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import dual_retrieval_env  # noqa: F401
from benchmarks.common import quiet_stdout, rss_mb

ROOT = Path(__file__).resolve().parents[1]


def single(motion: str, n: int, min_episodes: int, min_seconds: float, cap_seconds: float, seed: int = 0) -> dict:
    """Steps/s and episodes/s of one env."""
    with quiet_stdout():
        env = gym.make("DualRetrieval-v0", n_objects=n, motion=motion)
        env.reset(seed=seed)  # connect / warm up outside the timer
    rng = np.random.default_rng(seed)
    steps = episodes = 0
    t0 = time.perf_counter()
    try:
        while True:
            _, info = env.reset(seed=seed + episodes + 1)
            while True:
                a = int(rng.choice(np.flatnonzero(info["action_mask"])))
                _, _, term, trunc, info = env.step(a)
                steps += 1
                if term or trunc:
                    break
            episodes += 1
            dt = time.perf_counter() - t0
            if (episodes >= min_episodes and dt >= min_seconds) or dt >= cap_seconds:
                break
    finally:
        env.close()
    return {"steps": steps, "episodes": episodes, "seconds": dt}


def vector(motion: str, n: int, min_episodes: int, min_seconds: float, cap_seconds: float, seed: int = 0) -> dict:
    """Steps/s and episodes/s of a 2-worker async vector env (steps summed over workers)."""
    with quiet_stdout():
        envs = gym.make_vec("DualRetrieval-v0", num_envs=2, vectorization_mode="async", n_objects=n, motion=motion)
        envs.reset(seed=seed)
    rng = np.random.default_rng(seed)
    steps = episodes = 0
    t0 = time.perf_counter()
    try:
        while True:
            masks = np.stack(envs.call("action_masks"))
            live = masks.any(axis=1)  # an empty mask: this worker's next step is an autoreset
            actions = np.array([rng.choice(np.flatnonzero(m)) if m.any() else 0 for m in masks])
            _, _, term, trunc, _ = envs.step(actions)
            steps += int(live.sum())
            episodes += int(np.sum((term | trunc) & live))
            dt = time.perf_counter() - t0
            if (episodes >= min_episodes and dt >= min_seconds) or dt >= cap_seconds:
                break
    finally:
        envs.close()
    return {"steps": steps, "episodes": episodes, "seconds": dt}


def throughput(quick: bool, log=print) -> list[dict]:
    """All throughput measurements (N = 12)."""
    out = []
    plans = [
        ("tgraph", "1 env", single, (20, 2.0, 10.0) if quick else (200, 10.0, 30.0)),
        ("tgraph", "2-worker async", vector, (20, 2.0, 10.0) if quick else (200, 10.0, 30.0)),
        ("planned", "1 env", single, (1, 1.0, 15.0) if quick else (3, 20.0, 60.0)),
        ("planned", "2-worker async", vector, (2, 1.0, 20.0) if quick else (4, 20.0, 60.0)),
    ]
    for motion, kind, fn, (eps, lo, cap) in plans:
        r = fn(motion, 12, eps, lo, cap)
        r.update(motion=motion, kind=kind, n=12)
        log(f"  throughput {motion} {kind}: {r['steps']} steps, {r['episodes']} episodes in {r['seconds']:.1f} s")
        out.append(r)
    return out


def throughput_table(rows: list[dict]):
    from benchmarks.common import fmt

    header = ["motion", "env", "N", "steps", "episodes", "wall (s)", "steps/s", "episodes/s"]
    body = [
        [
            r["motion"],
            r["kind"],
            str(r["n"]),
            r["steps"],
            r["episodes"],
            fmt(r["seconds"]),
            fmt(r["steps"] / r["seconds"]),
            fmt(r["episodes"] / r["seconds"]),
        ]
        for r in rows
    ]
    return header, body


# -- memory ---------------------------------------------------------------------------
def _memory_child(motion: str, counts: list[int], n: int = 12) -> dict:
    """In this process: RSS (MiB) before the env and after each count of resets."""
    out = {"motion": motion, "start": rss_mb(), "after": {}}
    with quiet_stdout():
        env = gym.make("DualRetrieval-v0", n_objects=n, motion=motion)
        done = 0
        t0 = time.perf_counter()
        for c in sorted(counts):
            while done < c:
                env.reset(seed=done)
                done += 1
            out["after"][str(c)] = rss_mb()
        out["seconds"] = time.perf_counter() - t0
        env.close()
    return out


def memory(quick: bool, log=print) -> list[dict]:
    """RSS after many resets, each mode in a fresh subprocess."""
    jobs = [("tgraph", [1, 100, 1000]), ("planned", [1, 100] if not quick else [1, 20])]
    out = []
    for motion, counts in jobs:
        cmd = [sys.executable, "-m", "benchmarks.throughput", "--memory", motion, *map(str, counts)]
        env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
        proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=env, timeout=900)
        if proc.returncode != 0:
            out.append({"motion": motion, "error": proc.stderr.strip().splitlines()[-1:] or ["failed"]})
            continue
        r = json.loads(proc.stdout.strip().splitlines()[-1])
        log(f"  memory {motion}: {r['after']} MiB in {r['seconds']:.1f} s")
        out.append(r)
    return out


def memory_table(rows: list[dict]):
    from benchmarks.common import NA, fmt

    counts = ["1", "20", "100", "1000"]
    header = (
        ["motion", "RSS before env (MiB)"] + [f"after {c} resets (MiB)" for c in counts] + ["growth 1 -> last (MiB)"]
    )
    body = []
    for r in rows:
        if "error" in r:
            body.append([r["motion"], f"error: {r['error'][0]}"] + [NA] * (len(counts) + 1))
            continue
        after = r["after"]
        last = after[max(after, key=int)]
        body.append(
            [r["motion"], fmt(r["start"])]
            + [fmt(after[c]) if c in after else NA for c in counts]
            + [fmt(last - after["1"])]
        )
    return header, body


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description="memory child process (used by benchmarks/run.py)")
    ap.add_argument("--memory", nargs="+", required=True, metavar=("MODE", "COUNT"))
    a = ap.parse_args()
    result = _memory_child(a.memory[0], [int(c) for c in a.memory[1:]])
    print(json.dumps(result))

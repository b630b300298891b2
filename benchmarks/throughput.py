"""Env throughput (steps/s, episodes/s) and resident memory after many resets.

Throughput: random masked actions (the policy costs nothing), whole episodes, resets
included, for

* one env;
* two envs in two independent processes, side by side (no lockstep): what two cores
  of this machine give at best, whatever the vectorisation;
* a 2-worker ``gym.make_vec(..., vectorization_mode="async")``, masks read from
  ``infos["action_mask"]`` (one pipe round trip per step, as a Gymnasium user does)
  and from ``envs.call("action_masks")`` (a second round trip per step, as
  sb3-contrib's MaskablePPO does with ``env_method``). After an episode ends the next
  vector step of that worker is an autoreset step (its mask is empty, any action
  goes), which is not counted as a step; its reset is in the wall time;
* the batched vector env (:class:`dual_retrieval_env.vector.vector_env.BatchedVectorEnv`) with 2
  workers and K = 1, 2, 4, 8 envs per worker, masks the same two ways
  (``benchmarks/vector_bench.py``).

A vector env steps its workers in lockstep: a vector step lasts as long as its
slowest worker, so a worker that resets (several steps' worth of sampling) holds the
other one idle. :func:`lockstep_ceiling` prices that from the single env's own step
and reset times: the speed-up a lockstep 2-worker vector env would reach on two
perfect cores with free inter-process communication (with ``per_worker=K``, for K
envs per worker).

Each measurement runs until both a minimum number of episodes and a minimum wall
time are reached, or a time cap. The tgraph rows run ``reps`` times, alternating,
and their steps and seconds are summed, so the ratios are side by side.

Memory: ``VmRSS`` after 1, 100, 1,000 and 4,000 resets (geometric mode) and after 1 and 100
resets (planned mode), each in a fresh subprocess (``python -m
benchmarks.throughput --memory MODE COUNTS``) so earlier benchmarks do not pollute it.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np

import dual_retrieval_env  # noqa: F401
from benchmarks import vector_bench
from benchmarks.common import quiet_stdout, random_action, rss_mb
from benchmarks.vector_bench import vector

ROOT = Path(__file__).resolve().parents[1]


def _child_env() -> dict[str, str]:
    """The environment of a benchmark subprocess: this tree first on ``PYTHONPATH``."""
    return {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}


def single(
    motion: str,
    n: int,
    min_episodes: int,
    min_seconds: float,
    cap_seconds: float,
    seed: int = 0,
    record: bool = False,
    ready: Callable[[], None] | None = None,
    scene_bank: str | Path | None = None,
) -> dict:
    """Steps/s and episodes/s of one env, each episode reset with a new seed.

    With ``record``, ``"steps_cpu"`` lists every step's CPU time (s) and
    ``"resets_cpu"`` the reset's CPU time on the first step of each episode (0
    elsewhere): a step plus its reset is what a vector worker spends between two
    replies. CPU time, not wall time, so other jobs on the machine do not inflate it.
    ``ready`` is called after the warm-up, before the timer starts (a start barrier).
    ``scene_bank`` is the env's (None: every reset samples; ``benchmarks/bank_speed.py``
    passes a bank of seeds ``seed`` onwards).
    """
    with quiet_stdout():
        env = gym.make("DualRetrieval-v0", n_objects=n, motion=motion, scene_bank=scene_bank)
        env.reset(seed=seed)  # connect / warm up outside the timer
    # The warm-up's garbage is collected before the timer starts (as timeit and pyperf keep
    # it out): loading the compiled kernels leaves some 10^5 objects, and the full
    # collection they bring on (about 0.1 s) would otherwise land in the first second.
    gc.collect()
    if ready is not None:
        ready()
    rng = np.random.default_rng(seed)
    steps = episodes = 0
    steps_cpu: list[float] = []
    resets_cpu: list[float] = []
    t0 = time.perf_counter()
    try:
        while True:
            c_reset = time.process_time()
            _, info = env.reset(seed=seed + episodes + 1)
            c_last = time.process_time()
            reset_cost = c_last - c_reset
            while True:
                a = random_action(info["action_mask"], rng)
                _, _, term, trunc, info = env.step(a)
                steps += 1
                if record:
                    now = time.process_time()
                    steps_cpu.append(now - c_last)
                    resets_cpu.append(reset_cost)
                    c_last, reset_cost = now, 0.0
                if term or trunc:
                    break
            episodes += 1
            dt = time.perf_counter() - t0
            if (episodes >= min_episodes and dt >= min_seconds) or dt >= cap_seconds:
                break
    finally:
        env.close()
    out = {"steps": steps, "episodes": episodes, "seconds": dt}
    if record:
        out.update(steps_cpu=steps_cpu, resets_cpu=resets_cpu)
    return out


def _start_single(motion: str, n: int, episodes: int, lo: float, cap: float, seed: int) -> subprocess.Popen:
    """A ``--single`` child (this module's CLI) that waits for ``go`` on stdin after its warm-up."""
    cmd = [sys.executable, "-m", "benchmarks.throughput", "--single", motion, str(n)]
    cmd += [str(episodes), str(lo), str(cap), str(seed)]
    return subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, cwd=ROOT, env=_child_env())


def _wait_ready(p: subprocess.Popen) -> None:
    """Read the child's stdout up to its ``ready`` line (other output is skipped)."""
    for line in p.stdout:
        if line.strip() == "ready":
            return
    raise RuntimeError(f"benchmark child exited before its warm-up ended (exit code {p.wait()})")


def _result(p: subprocess.Popen, timeout: float) -> dict:
    """The JSON result on the child's last stdout line."""
    out, _ = p.communicate(timeout=timeout)
    if p.returncode != 0:
        raise RuntimeError(f"benchmark child failed with exit code {p.returncode}")
    return json.loads(out.strip().splitlines()[-1])


def independent(motion: str, n: int, min_episodes: int, min_seconds: float, cap_seconds: float, seed: int = 0) -> dict:
    """Two single envs in two processes at once (different seeds), steps summed.

    The wall time is the longer of the two runs: this is the most two processes
    get out of the machine, with no lockstep and no pipes between them. Both start
    timing together: each reports ``ready`` after its warm-up and waits for ``go``.
    """
    procs = [_start_single(motion, n, min_episodes, min_seconds, cap_seconds, seed + 100_000 * k) for k in range(2)]
    try:
        for p in procs:
            _wait_ready(p)
        for p in procs:
            p.stdin.write("go\n")
            p.stdin.flush()
        rows = [_result(p, cap_seconds + 120) for p in procs]
    finally:
        for p in procs:  # never leave a child behind, whatever failed
            if p.poll() is None:
                p.kill()
                p.wait()
    return {
        "steps": sum(r["steps"] for r in rows),
        "episodes": sum(r["episodes"] for r in rows),
        "seconds": max(r["seconds"] for r in rows),
    }


def lockstep_ceiling(costs: list[float], per_worker: int = 1) -> float | None:
    """Speed-up of an ideal lockstep 2-worker vector env over one env.

    ``costs`` (one env's per-step costs, resets on the first step of each episode) is
    cut into ``2 * per_worker`` consecutive streams, one per env: worker A holds the
    first ``per_worker`` streams, worker B the others, and a worker's share of vector
    step k is the sum of its streams' k-th costs; a vector step lasts ``max`` of the
    two shares. Two perfect cores and free pipes assumed, so only the imbalance
    between the workers' shares is priced.
    """
    length = len(costs) // (2 * per_worker)
    if length == 0:
        return None
    streams = np.asarray(costs[: 2 * per_worker * length]).reshape(2, per_worker, length)
    a, b = streams.sum(axis=1)
    return float((a.sum() + b.sum()) / np.maximum(a, b).sum())


def _merge(runs: list[dict]) -> dict:
    """Steps, episodes and seconds summed over repetitions."""
    return {k: sum(r[k] for r in runs) for k in ("steps", "episodes", "seconds")}


def throughput(quick: bool, log=print, reps: int | None = None) -> list[dict]:
    """All throughput measurements (N = 12); the tgraph rows alternate ``reps`` times."""
    reps = reps or (1 if quick else 2)
    tg = (20, 2.0, 10.0) if quick else (100, 5.0, 15.0)
    kinds = [
        ("1 env", lambda *a: single(*a, record=True)),
        ("2 independent processes", independent),
        *vector_bench.kinds(),
    ]
    runs: dict[str, list[dict]] = {k: [] for k, _ in kinds}
    for rep in range(reps):
        for kind, fn in kinds:
            r = fn("geometric", 12, *tg, rep)
            log(f"  throughput tgraph {kind} (rep {rep + 1}/{reps}): {r['steps']} steps in {r['seconds']:.1f} s")
            runs[kind].append(r)
    out = []
    base = None
    for kind, _ in kinds:
        r = _merge(runs[kind])
        r.update(motion="geometric", kind=kind, n=12)
        if kind == "1 env":
            base = r["steps"] / r["seconds"]
            steps_cpu = np.concatenate([run["steps_cpu"] for run in runs[kind]])
            resets_cpu = np.concatenate([run["resets_cpu"] for run in runs[kind]])
            r["ceiling"] = lockstep_ceiling(list(steps_cpu + resets_cpu))
            r["ceiling_quarter_resets"] = lockstep_ceiling(list(steps_cpu + resets_cpu / 4))
            r["ceiling_free_resets"] = lockstep_ceiling(list(steps_cpu))
            r["ceiling_per_worker"] = {k: lockstep_ceiling(list(steps_cpu + resets_cpu), k) for k in (2, 4, 8)}
            r["reset_share"] = float(resets_cpu.sum() / (steps_cpu.sum() + resets_cpu.sum()))
            r["step_cpu_ms"] = 1e3 * float(steps_cpu.mean())
            r["reset_cpu_ms"] = 1e3 * float(resets_cpu[resets_cpu > 0].mean()) if resets_cpu.any() else 0.0
        r["ratio"] = r["steps"] / r["seconds"] / base
        out.append(r)
    planned = [
        ("1 env", single, (1, 1.0, 15.0) if quick else (3, 20.0, 60.0)),
        ("2-worker async, infos masks", vector, (2, 1.0, 20.0) if quick else (4, 20.0, 60.0)),
    ]
    for kind, fn, (eps, lo, cap) in planned:
        r = fn("planned", 12, eps, lo, cap)
        r.update(motion="planned", kind=kind, n=12)
        log(f"  throughput planned {kind}: {r['steps']} steps, {r['episodes']} episodes in {r['seconds']:.1f} s")
        if kind == "1 env":
            base = r["steps"] / r["seconds"]
        r["ratio"] = r["steps"] / r["seconds"] / base
        out.append(r)
    return out


def throughput_table(rows: list[dict]):
    """Header and rows of the throughput table."""
    from benchmarks.common import fmt

    header = ["motion", "env", "N", "steps", "episodes", "wall (s)", "steps/s", "episodes/s", "x 1 env"]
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
            f"{r['ratio']:.2f}x",
        ]
        for r in rows
    ]
    return header, body


def ceiling_note(rows: list[dict]) -> str:
    """The sentence under the table: the lockstep ceiling from the single env's step times."""
    r = next((r for r in rows if r["motion"] == "geometric" and r["kind"] == "1 env"), None)
    if r is None or r.get("ceiling") is None:
        return ""
    return (
        f"Lockstep ceiling (tgraph, `lockstep_ceiling` on the 1-env run's per-step CPU times): an ideal 2-worker "
        f"lockstep vector env (two perfect cores, free pipes) would reach {r['ceiling']:.2f}x one env. A step "
        f"costs {r['step_cpu_ms']:.2f} ms of CPU and a reset {r['reset_cpu_ms']:.1f} ms (resets are "
        f"{100 * r['reset_share']:.0f} % of the CPU time); with resets 4x cheaper the ceiling would be "
        f"{r['ceiling_quarter_resets']:.2f}x, with free resets {r['ceiling_free_resets']:.2f}x (the steps' own spread)."
        + _per_worker_note(r.get("ceiling_per_worker") or {})
    )


def _per_worker_note(ceilings: dict[int, float | None]) -> str:
    """The ceilings of a batched vector env with K envs per worker (``lockstep_ceiling(..., K)``)."""
    figures = ", ".join(f"K = {k} {c:.2f}x" for k, c in ceilings.items() if c is not None)
    return f" With K envs per worker (each env a stretch of that run), resets included: {figures}." if figures else ""


# -- memory ---------------------------------------------------------------------------
def _cache_fill() -> dict[str, int]:
    """Entries held by every registered scene cache (``memo.scene_cache``) that holds any."""
    from dual_retrieval_env.world import memo

    fill = {f"{c.__wrapped__.__module__}.{c.__wrapped__.__qualname__}": c.cache_info() for c in memo._REGISTERED}
    return {k: f"{i.currsize}/{i.maxsize}" for k, i in fill.items() if i.currsize}


def _memory_child(motion: str, counts: list[int], n: int = 12) -> dict:
    """In this process: RSS (MiB) before the env and after each count of resets.

    Also the live objects the garbage collector tracks and the scene caches' fill
    after each count, and RSS after ``memo.clear()`` at the end (what the caches held
    that the allocator gives back).
    """
    import gc

    from dual_retrieval_env.world import memo

    out = {"motion": motion, "start": rss_mb(), "after": {}, "gc_objects": {}, "caches": {}}
    with quiet_stdout():
        env = gym.make("DualRetrieval-v0", n_objects=n, motion=motion)
        done = 0
        t0 = time.perf_counter()
        for c in sorted(counts):
            while done < c:
                env.reset(seed=done)
                done += 1
            out["after"][str(c)] = rss_mb()
            gc.collect()  # count live objects, not garbage awaiting collection
            out["gc_objects"][str(c)] = len(gc.get_objects())
            out["caches"][str(c)] = _cache_fill()
        out["seconds"] = time.perf_counter() - t0
        memo.clear()
        gc.collect()
        out["after_clear"] = {"rss": rss_mb(), "gc_objects": len(gc.get_objects())}
        env.close()
    return out


def memory(quick: bool, log=print) -> list[dict]:
    """RSS after many resets, each mode in a fresh subprocess."""
    # tgraph: 4,000 resets too, by when the largest LRU caches (4,096 states) are full and RSS levels off.
    jobs = [("geometric", [1, 100, 1000] + ([] if quick else [4000])), ("planned", [1, 100] if not quick else [1, 20])]
    out = []
    for motion, counts in jobs:
        cmd = [sys.executable, "-m", "benchmarks.throughput", "--memory", motion, *map(str, counts)]
        proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=_child_env(), timeout=900)
        if proc.returncode != 0:
            out.append({"motion": motion, "error": proc.stderr.strip().splitlines()[-1:] or ["failed"]})
            continue
        r = json.loads(proc.stdout.strip().splitlines()[-1])
        log(f"  memory {motion}: {r['after']} MiB in {r['seconds']:.1f} s")
        out.append(r)
    return out


def memory_table(rows: list[dict]):
    from benchmarks.common import NA, fmt

    counts = ["1", "20", "100", "1000", "4000"]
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
    ap = argparse.ArgumentParser(description="child processes of benchmarks/run.py (memory, independent envs)")
    group = ap.add_mutually_exclusive_group(required=True)
    group.add_argument("--memory", nargs="+", metavar=("MODE", "COUNT"))
    group.add_argument("--single", nargs=6, metavar=("MODE", "N", "EPISODES", "MIN_S", "CAP_S", "SEED"))
    a = ap.parse_args()
    if a.memory:
        result = _memory_child(a.memory[0], [int(c) for c in a.memory[1:]])
    else:
        m, n, eps, lo, cap, seed = a.single

        def barrier() -> None:
            print("ready", flush=True)
            sys.stdin.readline()

        result = single(m, int(n), int(eps), float(lo), float(cap), int(seed), ready=barrier)
    print(json.dumps(result))

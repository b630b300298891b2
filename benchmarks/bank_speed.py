"""Steps/s of one geometric env with and without a scene bank, and what a reset costs.

    python -m benchmarks.bank_speed [--n-objects 12 20] [--episodes 600] [--reps 3] [--workers 2]

One env in this process plays whole episodes with random masked actions, each
episode reset with a new seed (``benchmarks/throughput.py``'s one-env row: seeds 1..E
after a warm-up reset of seed 0), from three sources of scenes (:data:`SOURCES`):
every reset sampling its scene; a bank of seeds 0..E built beforehand into a
temporary directory (``dual-retrieval bank build``'s code, ``baselines/banks.py``);
and such a bank keeping the scenes' T-graph tables (``bank build --tables``). The
runs alternate ``--reps`` times; the T-graph caches are cleared before each run, so
none inherits another's scenes. Steps/s counts the resets in the wall time, steps/CPU s in the
process's CPU time (``time.process_time``, which other jobs on a shared machine
inflate less); reset and step are mean CPU ms. The
lookup is the bank's part of a reset alone
(:meth:`dual_retrieval_env.bank.source.BankSource.lookup`: the file's cached arrays,
the scene, the generator's state), mean over the bank's seeds; build is the wall
time of building the bank (pool start-up included) per scene, file its size per
scene. The runs' episodes are checked to be the same (steps counted alike).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from gymnasium.utils import seeding

from baselines import banks
from benchmarks.common import table
from benchmarks.throughput import single
from dual_retrieval_env import tgraph
from dual_retrieval_env.bank.settings import BankSettings
from dual_retrieval_env.bank.source import BankSource
from dual_retrieval_env.world.scene import DEFAULT_MAX_ATTEMPTS


def _run(n: int, episodes: int, bank: Path | None) -> dict:
    tgraph.clear_caches()
    r = single("geometric", n, episodes, 0.0, float("inf"), seed=0, record=True, scene_bank=bank)
    resets = np.asarray(r["resets_cpu"])
    r["reset_ms"] = 1e3 * float(resets[resets > 0].mean())
    r["step_ms"] = 1e3 * float(np.mean(r["steps_cpu"]))
    r["cpu_seconds"] = float(np.sum(r["steps_cpu"]) + resets.sum())
    return r


def lookup_us(settings: BankSettings, path: Path, seeds: range) -> float:
    """Mean µs of one bank lookup (a fresh ``np_random(seed)`` made outside the timer)."""
    source = BankSource(path, settings)
    source.lookup(seeds[0], seeding.np_random(seeds[0])[0])  # the file's first read
    total = 0.0
    for seed in seeds:
        rng, _ = seeding.np_random(seed)
        t0 = time.perf_counter()
        assert source.lookup(seed, rng) is not None
        total += time.perf_counter() - t0
    return 1e6 * total / len(seeds)


#: The scene sources a run compares: every reset samples; a bank; a bank keeping the T-graph tables.
SOURCES = ("sampled", "bank", "bank + tables")


def measure(ns: list[int], episodes: int, reps: int, workers: int, log=print) -> list[dict]:
    """One row per (N, scene source of :data:`SOURCES`), the figures summed over the repetitions."""
    rows = []
    with tempfile.TemporaryDirectory(prefix="bank-speed-") as tmp:
        seeds = range(episodes + 1)
        for n in ns:
            settings = BankSettings(n)
            built, build_s = {}, {}
            for source, with_tables in (("bank", False), ("bank + tables", True)):
                folder = Path(tmp) / source.replace(" + ", "-")
                t0 = time.perf_counter()
                [built[source]] = banks.build(
                    [settings], seeds, DEFAULT_MAX_ATTEMPTS, folder, workers, progress=False, with_tables=with_tables
                )
                build_s[source] = time.perf_counter() - t0
                log(f"  N = {n}: {source} of {built[source].seeds} scenes built in {build_s[source]:.1f} s")
            runs: dict[str, list[dict]] = {source: [] for source in SOURCES}
            for rep in range(reps):
                for source in SOURCES:
                    r = _run(n, episodes, built[source].path if source in built else None)
                    runs[source].append(r)
                    log(f"  N = {n}, {source} (rep {rep + 1}/{reps}): {r['steps']} steps in {r['seconds']:.1f} s")
            if len({r["steps"] for rs in runs.values() for r in rs}) != 1:
                raise AssertionError(f"N = {n}: the episodes of the scene sources differ")
            for source, rs in runs.items():
                steps, seconds = sum(r["steps"] for r in rs), sum(r["seconds"] for r in rs)
                cpu = sum(r["cpu_seconds"] for r in rs)
                b = built.get(source)
                rows.append(
                    {
                        "n": n,
                        "source": source,
                        "steps_per_s": steps / seconds,
                        "steps_per_cpu_s": steps / cpu,
                        "episodes_per_s": sum(r["episodes"] for r in rs) / seconds,
                        "reset_ms": float(np.mean([r["reset_ms"] for r in rs])),
                        "step_ms": float(np.mean([r["step_ms"] for r in rs])),
                        "lookup_us": lookup_us(settings, b.path, seeds) if b else None,
                        "build_ms_per_scene": 1e3 * build_s[source] / b.seeds if b else None,
                        "kb_per_scene": b.path.stat().st_size / 1e3 / b.seeds if b else None,
                    }
                )
    return rows


def speed_table(rows: list[dict]):
    """The Markdown table: steps/s, speed-up, reset and step CPU, the bank's lookup, build cost and size."""
    base = {r["n"]: r for r in rows if r["source"] == "sampled"}
    head = [
        "N",
        "scenes",
        "steps/s",
        "speed-up",
        "steps/CPU s",
        "speed-up (CPU)",
        "episodes/s",
        "reset (ms)",
        "step (ms)",
        "lookup (µs)",
        "build (ms/scene)",
        "file (kB/scene)",
    ]
    body = [
        [
            r["n"],
            r["source"],
            f"{r['steps_per_s']:.0f}",
            f"{r['steps_per_s'] / base[r['n']]['steps_per_s']:.2f}x",
            f"{r['steps_per_cpu_s']:.0f}",
            f"{r['steps_per_cpu_s'] / base[r['n']]['steps_per_cpu_s']:.2f}x",
            f"{r['episodes_per_s']:.1f}",
            f"{r['reset_ms']:.2f}",
            f"{r['step_ms']:.2f}",
            *(
                f"{r[k]:{fmt}}" if r[k] is not None else ""
                for k, fmt in (("lookup_us", ".0f"), ("build_ms_per_scene", ".1f"), ("kb_per_scene", ".2f"))
            ),
        ]
        for r in rows
    ]
    return head, body


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n-objects", nargs="+", type=int, default=[12, 20])
    # Runs of a few seconds each: a full garbage collection of the process (tens of ms)
    # landing in a run of under a second moved its figure by a tenth.
    ap.add_argument("--episodes", type=int, default=600, help="episodes per run (the bank holds seeds 0..E)")
    ap.add_argument("--reps", type=int, default=3, help="alternating runs of the three scene sources")
    ap.add_argument("--workers", type=int, default=2, help="processes building the bank")
    args = ap.parse_args(argv)
    rows = measure(args.n_objects, args.episodes, args.reps, args.workers)
    print(table(*speed_table(rows)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

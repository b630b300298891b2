"""Bench throughput (episodes/s) of each backend: serial, the local process pool, Ray.

The same jobs on each (``baselines.bench.runner.run_bench``): ``search`` on 8 sampled
instances at N = 12, in geometric mode (tens of milliseconds an episode) and in planned
mode (about a second). Wall time covers everything a user waits for -- the pool's
process start-up and imports, ``ray.init`` of a local instance -- so start-up
dominates in geometric mode; the rows are checked equal to the serial ones (timing aside).

    python -m benchmarks.backends [--episodes 8] [--workers 2] [--motions tgraph planned]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

from baselines.bench.backends import LocalBackend, RayBackend
from baselines.bench.runner import run_bench, sample_instances
from benchmarks.common import quiet_stdout

#: Wall-clock columns, left out when rows are compared.
TIMING = {"planning_time", "planning_time_per_task", "allocation_time", "tamp_time", "tamp_time_per_task"}


def throughput(
    episodes: int = 8,
    workers: int = 2,
    motions: tuple[str, ...] = ("geometric", "planned"),
    n: int = 12,
    seed: int = 0,
    log: Callable = print,
) -> list[dict]:
    """Time the same bench on each backend, per motion mode.

    Returns:
        One dict per (motion, backend): ``motion``, ``backend``, ``episodes``,
        ``seconds``, ``same_rows`` (equal to the serial rows, timing aside).
    """
    instances = sample_instances([n], episodes, seed)
    backends = {"serial": LocalBackend(1), f"process pool ({workers})": LocalBackend(workers)}
    try:
        import ray  # noqa: F401

        backends[f"ray, local instance ({workers} CPUs)"] = RayBackend(workers)
    except ImportError:
        log("ray is not installed (pip install -e '.[ray]'): no Ray row")
    out = []
    for motion in motions:
        reference = None
        for name, backend in backends.items():
            log(f"  {motion}, {name} ...")
            t0 = time.perf_counter()
            with quiet_stdout():
                rows = run_bench(["search"], instances, motion, progress=False, backend=backend)
            seconds = time.perf_counter() - t0
            stripped = [{k: v for k, v in r.items() if k not in TIMING} for r in rows]
            reference = reference or stripped
            same = stripped == reference
            out.append(
                {"motion": motion, "backend": name, "episodes": len(rows), "seconds": seconds, "same_rows": same}
            )
    return out


def throughput_table(rows: list[dict]) -> tuple[list[str], list[list]]:
    """Header and rows of the Markdown table."""
    header = ["motion", "backend", "episodes", "wall (s), start-up included", "episodes/s", "rows = serial's"]
    return header, [
        [
            r["motion"],
            r["backend"],
            r["episodes"],
            r["seconds"],
            r["episodes"] / r["seconds"],
            "yes" if r["same_rows"] else "NO",
        ]
        for r in rows
    ]


def main(argv=None) -> int:
    from benchmarks.common import table

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=8)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--motions", nargs="+", default=["geometric", "planned"], choices=["geometric", "planned"])
    args = ap.parse_args(argv)
    print(table(*throughput_table(throughput(args.episodes, args.workers, tuple(args.motions)))))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

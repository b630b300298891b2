"""Two benches of the same instances, one per schedule: async against sync, paired.

    python benchmarks/schedules.py SYNC_DIR ASYNC_DIR

``SYNC_DIR`` and ``ASYNC_DIR`` are results directories of ``dual-retrieval bench`` with
the same ``--seed``, ``--n-objects`` and ``--episodes`` (so the same instances), one
run with ``--env-id DualRetrieval-v0`` (or ``--schedule sync``), the other with the
default ``DualRetrieval-v1``. Prints, per N:

* each policy's makespan in both schedules, async against sync (reduction, 95 % CI by
  paired bootstrap, wins/ties/losses, two-sided sign test: ``baselines.bench.paired``);
* Search against every other policy within each schedule, the same way;
* the schedule measures of each: mean gap to ``makespan_lower_bound``, ``idle_fraction``
  and ``conflict_delay`` over solved episodes, and ``arm_contacts`` where recorded.

The schedule of each comes from its manifest (``bench.json``; one that names none
predates the asynchronous schedule, so it is sync). Instances the two do not share
are left out of the pairs (and noted).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from baselines.bench.paired import paired_comparison, paired_markdown, schedule_comparison, schedule_markdown
from baselines.bench.report import is_solved, read_csv
from baselines.bench.results import CSV_NAME, read_manifest


def load(directory: Path) -> tuple[str, list[dict[str, Any]]]:
    """The schedule a bench ran and its rows, each marked with it."""
    manifest = read_manifest(directory)
    if manifest is None:
        raise SystemExit(f"{directory}: no bench.json (run it with dual-retrieval bench)")
    schedule = manifest.get("schedule", "sync")  # a manifest without one predates the async schedule
    return schedule, [{**r, "schedule": schedule} for r in read_csv(directory / CSV_NAME)]


def _mean(rows: Sequence[dict[str, Any]], value: Any, fmt: str) -> str:
    """The mean of ``value(row)`` as ``fmt``; "-" where a bench predates the measure (None)."""
    values = [value(r) for r in rows]
    return "-" if None in values else format(float(np.mean(values)), fmt)


def _gap(row: dict[str, Any]) -> float | None:
    bound = row.get("makespan_lower_bound")
    return None if bound is None else 100 * (row["makespan"] / bound - 1)


def _idle(row: dict[str, Any]) -> float | None:
    return None if row.get("idle_fraction") is None else 100 * row["idle_fraction"]


def measures(rows: Sequence[dict[str, Any]]) -> str:
    """Per schedule, policy and N: the schedule measures, means over solved episodes."""
    lines = [
        "| schedule | N | policy | solved | makespan (s) | gap to the bound (%) | idle arm time (%) | conflict delay (s) | arm contacts |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    keys = dict.fromkeys((r["schedule"], r["n_objects"], r["policy"]) for r in rows)
    for schedule, n, policy in keys:
        cell = [r for r in rows if (r["schedule"], r["n_objects"], r["policy"]) == (schedule, n, policy)]
        ok = [r for r in cell if is_solved(r)]
        if not ok:
            continue
        contacts = sum(int(r["arm_contacts"]) for r in ok) if "arm_contacts" in ok[0] else "-"
        lines.append(
            f"| {schedule} | {n} | {policy} | {len(ok)}/{len(cell)} | {_mean(ok, lambda r: r['makespan'], '.2f')} "
            f"| {_mean(ok, _gap, '.1f')} | {_mean(ok, _idle, '.1f')} "
            f"| {_mean(ok, lambda r: r.get('conflict_delay'), '.2f')} | {contacts} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    """Print the paired tables of two benches, one per schedule."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sync_dir", type=Path)
    parser.add_argument("async_dir", type=Path)
    args = parser.parse_args(argv)
    (s_sync, sync), (s_async, asyn) = load(args.sync_dir), load(args.async_dir)
    if (s_sync, s_async) != ("sync", "async"):
        raise SystemExit(f"expected a sync and an async bench, got {s_sync!r} and {s_async!r}")
    if {(r["n_objects"], r["episode"], r["seed"]) for r in sync} != {
        (r["n_objects"], r["episode"], r["seed"]) for r in asyn
    }:
        print("note: the benches do not hold the same instances; only the shared ones are paired", file=sys.stderr)
    print(schedule_markdown(schedule_comparison(sync + asyn)))
    for name, rows in (("sync", sync), ("async", asyn)):
        print(f"## {name}\n")
        print(paired_markdown(paired_comparison(rows)))
    print(measures(sync + asyn))
    return 0


if __name__ == "__main__":
    sys.exit(main())

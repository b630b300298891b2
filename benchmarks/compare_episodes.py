"""Compare two benches' per-episode CSVs, ignoring the wall-clock columns.

``python benchmarks/compare_episodes.py A/episodes.csv B/episodes.csv`` prints every
row and column that differ (apart from timing) and exits 1 if any do, 0 if the two
runs made the same decisions with the same results. Used to show that a refactor
changed no behaviour (``benchmarks/RESULTS.md``).
"""

from __future__ import annotations

import argparse
import csv
import sys

#: Columns measured with a wall clock (they differ from run to run).
TIMING = ("planning_time", "planning_time_per_task", "allocation_time", "tamp_time", "tamp_time_per_task")
#: Columns that identify a row.
KEY = ("policy", "n_objects", "episode")


def read(path: str) -> tuple[list[str], dict[tuple, dict[str, str]]]:
    """The CSV's columns and its rows by (policy, N, episode)."""
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        rows = {tuple(r[k] for k in KEY): r for r in reader}
        return list(reader.fieldnames or []), rows


def differences(a: str, b: str, ignore: tuple[str, ...] = TIMING) -> list[str]:
    """One line per difference between the two CSVs, timing columns ignored."""
    cols_a, rows_a = read(a)
    cols_b, rows_b = read(b)
    out = []
    # A column B adds is a new measurement, not a changed decision (it is listed by main);
    # a column B lost, or a reordering, is a difference.
    if [c for c in cols_b if c in cols_a] != cols_a:
        out.append(f"columns differ: {cols_a} != {cols_b}")
    for key in sorted(set(rows_a) | set(rows_b)):
        if key not in rows_a or key not in rows_b:
            out.append(f"{key}: only in {'B' if key not in rows_a else 'A'}")
            continue
        for col in cols_a:  # B's new columns are not compared
            if col in ignore:
                continue
            va, vb = rows_a[key].get(col), rows_b[key].get(col)
            if va != vb:
                out.append(f"{key} {col}: {va!r} != {vb!r}")
    return out


def main(argv: list[str] | None = None) -> int:
    """Print the differences; exit status 1 if there are any."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("a")
    parser.add_argument("b")
    args = parser.parse_args(argv)
    diff = differences(args.a, args.b)
    for line in diff:
        print(line)
    (cols_a, rows), (cols_b, _) = read(args.a), read(args.b)
    if added := [c for c in cols_b if c not in cols_a]:
        print(f"columns only in B (new measurements, not compared): {', '.join(added)}")
    print(f"{len(rows)} rows compared, {len(diff)} differences (timing columns ignored: {', '.join(TIMING)})")
    return 1 if diff else 0


if __name__ == "__main__":
    sys.exit(main())

"""A tiny bench shared by the results, Ray and sweep tests: geometric mode, N = 12, 3 instances, 2 policies."""

from __future__ import annotations

from pathlib import Path

from baselines.bench import results

BENCH = ["bench", "--policies", "search", "distance", "--n-objects", "12", "--episodes", "3"]
BENCH += ["--motion", "geometric", "--no-progress"]
#: Episodes of :data:`BENCH`.
TOTAL = 6
#: Wall-clock columns: the only ones allowed to differ between runs.
TIMING = {"planning_time", "planning_time_per_task", "allocation_time", "tamp_time", "tamp_time_per_task"}


def rows_of(out: Path) -> list[dict[str, str]]:
    """The rows of ``out/episodes.csv`` (which must have no torn line)."""
    rows, torn = results.read_rows(out / "episodes.csv")
    assert torn == 0
    return rows


def strip(rows: list[dict]) -> list[dict]:
    """Rows without their timing columns."""
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]

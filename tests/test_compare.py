"""benchmarks/compare.py does not rot: its arguments, its table, one tiny run (not timed)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from benchmarks import compare  # importable through pyproject's pytest `pythonpath`

ROOT = Path(__file__).resolve().parents[1]


def test_parse_defaults_and_quick():
    args = compare.parse([])
    assert (args.baseline, args.reps, args.seconds, args.tamp_episodes) == ("8a2372f", 3, 10.0, 2)
    quick = compare.parse(["--quick", "--baseline", "HEAD"])
    assert (quick.baseline, quick.reps, quick.seconds, quick.tamp_episodes) == ("HEAD", 2, 3.0, 1)


def test_table_ratios():
    old = {"tgraph N=12 steps/s (resets incl.)": 100.0, "tgraph N=12 reset (ms)": 30.0, "x (s)": None}
    new = {"tgraph N=12 steps/s (resets incl.)": 400.0, "tgraph N=12 reset (ms)": 10.0, "x (s)": 1.0}
    text = compare.compare_table(old, new, ("old", "new"))
    assert "| tgraph N=12 steps/s (resets incl.) | 100 | 400 | 4.00x |" in text
    assert "| tgraph N=12 reset (ms) | 30 | 10 | 3.00x |" in text  # a time: old / new
    assert "| x (s) | n/a | 1 | n/a |" in text


def test_tiny_run_against_head():
    proc = subprocess.run(
        [
            sys.executable,
            "benchmarks/compare.py",
            "--baseline",
            "HEAD",
            "--reps",
            "1",
            "--seconds",
            "0.05",
            "--tamp-episodes",
            "0",
            "--n-objects",
            "8",
            "--search-n",
            "8",
            "--search-scenes",
            "1",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "compare-baseline-" in out and str(ROOT / "dual_retrieval_env") in out  # each side imports its own tree
    assert "| tgraph N=8 steps/s (resets incl.) |" in out
    assert "| Search N=8 cold (ms) |" in out
    worktrees = subprocess.run(["git", "worktree", "list"], cwd=ROOT, capture_output=True, text=True).stdout
    assert "compare-baseline-" not in worktrees  # the temporary worktree is gone

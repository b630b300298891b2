"""Training throughput: env steps per second of ``dual-retrieval train``, optionally against a baseline.

    python -m benchmarks.training_speed [--seconds 90] [--reps 2] [--baseline 36e9904] [--rows 1]

Each run is ``python -m agents.train --n-objects 12 --timesteps 10000000 --motion
tgraph --seed 0 --max-time S --eval-freq 0 --checkpoint-freq 0`` plus the flags of its
row (:data:`ROWS`) in a fresh subprocess, and its steps/s is what the run records in
its ``config.json`` (``steps_per_s``: env steps over the wall time of ``learn``, the
PPO updates included; the env start-up and, with ``--imitate``, the warm start are
outside it). ``--motion tgraph`` is the name both this tree and older commits accept
(here an alias of ``geometric``).

With ``--baseline COMMIT`` the commit is checked out into a temporary ``git worktree``
and its rows run beside this tree's, alternating (baseline, tree, baseline, ...) so a
change in the machine's load hits both alike; a row the baseline's command line does
not know is skipped there. Each figure is the median over ``--reps``. ``--rows`` picks
rows of :data:`ROWS` by number (1: the defaults).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path

from benchmarks.common import table

ROOT = Path(__file__).resolve().parents[1]
#: (label, extra ``train`` flags) of each measured configuration.
ROWS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("MLP, the defaults (8 envs: 2 workers of 4 on 2 cores)", ()),
    ("MLP, 2 envs in 2 subprocesses", ("--n-envs", "2", "--envs-per-worker", "1")),
    ("set encoder (the preset, 4 envs in 2 workers)", ("--preset", "set-encoder", "--imitate", "none")),
)
BASE_FLAGS = ("--n-objects", "12", "--timesteps", "10000000", "--motion", "tgraph", "--seed", "0")
BASE_FLAGS += ("--eval-freq", "0", "--checkpoint-freq", "0", "--no-progress")


def run_once(tree: Path, flags: Sequence[str], seconds: float) -> float | None:
    """Steps/s of one training run of the package in ``tree`` (None: that tree refused the flags)."""
    with tempfile.TemporaryDirectory(prefix="train-speed-") as out:
        cmd = [sys.executable, "-m", "agents.train", *BASE_FLAGS, *flags, "--max-time", str(seconds), "--out", out]
        env = dict(os.environ, PYTHONPATH=str(tree))
        done = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True)
        if done.returncode != 0:
            if "error:" in done.stderr and "usage:" in done.stderr:  # an option that tree does not have
                return None
            raise RuntimeError(f"{' '.join(cmd)} failed in {tree}:\n{done.stderr[-2000:]}")
        return json.loads((Path(out) / "config.json").read_text())["steps_per_s"]


@contextlib.contextmanager
def worktree(commit: str) -> Iterator[Path]:
    """A temporary ``git worktree`` of ``commit``, removed afterwards."""
    with tempfile.TemporaryDirectory(prefix="train-speed-base-") as tmp:
        path = Path(tmp) / "tree"
        subprocess.run(
            ["git", "worktree", "add", "--detach", str(path), commit], cwd=ROOT, check=True, capture_output=True
        )
        try:
            yield path
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(path)], cwd=ROOT, capture_output=True)


def measure(
    seconds: float, reps: int, baseline: Path | None = None, log=print, rows: Sequence[int] | None = None
) -> list[dict]:
    """One row per configuration (those numbered ``rows``, from 1; all by default): median
    steps/s of this tree, and of the baseline's tree if given."""
    chosen = ROWS if rows is None else [ROWS[i - 1] for i in rows]
    out = []
    for label, flags in chosen:
        ours: list[float] = []
        theirs: list[float | None] = []
        for rep in range(reps):
            if baseline is not None:
                theirs.append(run_once(baseline, flags, seconds))
            ours.append(run_once(ROOT, flags, seconds))
            log(
                f"  {label} (rep {rep + 1}/{reps}): {ours[-1]} steps/s" + (f", baseline {theirs[-1]}" if theirs else "")
            )
        known = [t for t in theirs if t is not None]
        out.append(
            {
                "config": label,
                "flags": " ".join(flags),
                "steps_per_s": statistics.median(ours),
                "baseline_steps_per_s": statistics.median(known) if known else None,
            }
        )
    return out


def speed_table(rows: list[dict], baseline: str | None = None):
    """The Markdown table: configuration, steps/s, and the baseline's and the ratio when measured."""
    head = ["training run", "extra flags", "steps/s"]
    if baseline:
        head += [f"steps/s at {baseline}", "ratio"]
    body = []
    # The defaults' row (no extra flags), which --rows may leave out.
    default = next((r["baseline_steps_per_s"] for r in rows if not r["flags"]), None)
    for r in rows:
        line = [r["config"], f"`{r['flags']}`" if r["flags"] else "", f"{r['steps_per_s']:.0f}"]
        if baseline:
            b = r["baseline_steps_per_s"]
            if b:
                line += [f"{b:.0f}", f"{r['steps_per_s'] / b:.2f}x"]
            else:  # flags the baseline lacks: against its defaults, its fastest way to train
                line += ["n/a", f"{r['steps_per_s'] / default:.2f}x (vs its defaults)" if default else ""]
        body.append(line)
    return head, body


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=90.0, help="wall time of each training run")
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--baseline", default=None, metavar="COMMIT", help="also measure this commit, side by side")
    ap.add_argument(
        "--rows", type=int, nargs="+", default=None, metavar="K", help=f"measure these rows only (1 to {len(ROWS)})"
    )
    args = ap.parse_args(argv)
    if args.rows and not all(1 <= k <= len(ROWS) for k in args.rows):
        ap.error(f"--rows: row numbers run from 1 to {len(ROWS)}, got {args.rows}")
    if args.baseline:
        with worktree(args.baseline) as tree:
            rows = measure(args.seconds, args.reps, tree, rows=args.rows)
    else:
        rows = measure(args.seconds, args.reps, rows=args.rows)
    print(table(*speed_table(rows, args.baseline)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The shipped learned allocator: its training record and a paired bench against the planners.

    python -m benchmarks.learning [--episodes 20] [--n-objects 12 16 20 24] [--motion geometric]

The bench is ``python -m agents.benchmark --model ppo`` (:mod:`agents.benchmark`) into a
temporary directory: the shipped model (``agents/models/ppo_set.zip``) and Search,
Greedy, Distance, Random and the makespan policy on the same instances per N,
``DualRetrieval-v1``, geometric motion by default (seconds; the planned-motion
evaluation the docs quote takes ``--motion planned --workers 2``, about half an hour).
Needs the ``rl`` extra.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import tempfile
from collections.abc import Sequence
from pathlib import Path

from benchmarks.common import table

#: The N the shipped model is evaluated at: three it trained on and one it did not.
LEARNING_N = (12, 16, 20, 24)


def shipped_record() -> dict:
    """The shipped model's training record (``agents/models/ppo_set.json``)."""
    from agents.policy import SHIPPED_MODEL

    return json.loads(SHIPPED_MODEL.with_suffix(".json").read_text())


def record_table(record: dict):
    """One row: how the shipped model was trained (steps, PPO's wall time, steps/s, the warm start and its wall time)."""
    imitation = record.get("imitation") or {}
    head = ["policy", "env", "curriculum N", "PPO steps", "model's steps", "wall (s)", "steps/s", "warm start"]
    start = (
        f"{imitation['expert']}, {imitation['episodes']} episodes, accuracy {imitation['accuracy']:.3f}"
        if imitation
        else "none"
    )
    if "collect_s" in imitation and "fit_s" in imitation:  # the warm start's wall time, before PPO's
        start += f", {imitation['collect_s'] + imitation['fit_s']:.0f} s"
    low, high = record.get("curriculum") or (record.get("n_objects"), record.get("n_objects"))
    row = [
        record["policy"],
        record["env_id"],
        f"{low}-{high}",
        f"{record['trained_timesteps']:,}",
        f"{record.get('model_timesteps', record['trained_timesteps']):,}",
        f"{record['wall_time_s']:.0f}",
        f"{record['steps_per_s']:.0f}",
        start,
    ]
    return head, [row]


def evaluate(episodes: int, ns: Sequence[int], motion: str, seed: int = 0, workers: int = 1) -> dict:
    """The shipped model paired against the planners (``learner.json`` of :mod:`agents.benchmark`)."""
    from agents import benchmark

    with tempfile.TemporaryDirectory(prefix="learning-") as tmp:
        argv = ["--n-objects", *map(str, ns), "--episodes", str(episodes), "--motion", motion]
        argv += ["--seed", str(seed), "--workers", str(workers), "--out", tmp, "--no-progress"]
        with contextlib.redirect_stdout(io.StringIO()):
            status = benchmark.main(argv)
        if status:
            raise RuntimeError(f"python -m agents.benchmark {' '.join(argv)} exited with {status}")
        return json.loads((Path(tmp) / "learner.json").read_text())


def outcome_table(report: dict):
    """Per N and policy: success, invalid actions and mean makespan."""
    head = ["N", "policy", "episodes", "success (%)", "invalid actions", "makespan (s)"]
    body = [
        [
            t["n_objects"],
            t["policy"],
            t["episodes"],
            f"{100 * t['success_rate']:.0f}",
            t["invalid_actions"],
            "-" if t["makespan_solved"] is None else f"{t['makespan_solved']:.2f}",
        ]
        for t in sorted(report["outcomes"], key=lambda t: t["n_objects"])
    ]
    return head, body


def paired_table(report: dict):
    """The learner against each planner per N: its reduction, the CI, wins/ties/losses, sign test p."""
    head = ["N", "against", "pairs", "ppo (s)", "other (s)", "reduction (%)", "95 % CI (%)", "W/T/L", "p"]
    body = [
        [
            c["n_objects"],
            c["other"],
            c["pairs"],
            f"{c['reference_mean']:.2f}",
            f"{c['other_mean']:.2f}",
            f"{c['reduction_pct']:+.1f}",
            f"[{c['ci_low_pct']:+.1f}, {c['ci_high_pct']:+.1f}]",
            f"{c['wins']}/{c['ties']}/{c['losses']}",
            f"{c['sign_p']:.3g}",
        ]
        for c in report["paired"]
    ]
    return head, body


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", type=int, default=20, help="instances per N")
    ap.add_argument("--n-objects", nargs="+", type=int, default=list(LEARNING_N))
    ap.add_argument("--motion", default="geometric")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=1)
    args = ap.parse_args(argv)
    print(table(*record_table(shipped_record())), end="\n\n")
    report = evaluate(args.episodes, args.n_objects, args.motion, args.seed, args.workers)
    print(table(*outcome_table(report)), end="\n\n")
    print(table(*paired_table(report)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

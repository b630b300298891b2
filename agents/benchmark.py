"""A learned allocator against the planners, paired on the same instances: ``python -m agents.benchmark``.

The episodes are a ``dual-retrieval bench`` (:mod:`baselines.cli`): the model and the
built-in policies on the same sampled instances per N, planned motion and
``DualRetrieval-v1`` (asynchronous MMAS) by default, each episode appended to
``OUT/episodes.csv`` as it ends (``--resume`` runs only the missing ones), with the
bench's own reports (``summary.md``: the paper's table and Search against the others).
The instances derive from the bench seed (:func:`baselines.bench.instances.instance_seed`),
so they are held out from training, whose envs draw their scenes from the reset seeds
0, 1, ... and its evaluation from 10 000 on.

Then the learner's side, from the CSV: per policy and N, the episodes, the success
rate, the invalid actions and the mean makespan over the solved episodes; and the
learner paired against every other policy (:func:`baselines.bench.paired.paired_comparison`
with the learner as reference): its makespan reduction over the instances both solved,
a 95 % bootstrap confidence interval, wins / ties / losses and the two-sided sign
test's p. Both go to ``OUT/learner.md`` and ``OUT/learner.json``. ``--report-only``
rebuilds them from an existing ``OUT`` without running anything.

``--baselines-from DIR`` runs only the learner and takes the planners' rows from a
bench already in ``DIR`` (one ``dual-retrieval bench`` of the same instances and
settings: its ``bench.json`` must agree on everything but the policies), so one
planners' bench serves every model evaluated on it.

::

    python -m agents.benchmark --model ppo --n-objects 12 16 20 24 --episodes 30 \\
        --motion planned --workers 2 --out results/ppo
    python -m agents.benchmark --model runs/set --baselines-from results/ppo --out results/set
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from baselines.bench.instances import instance_seed
from baselines.bench.paired import paired_comparison, paired_markdown
from baselines.bench.report import is_solved, read_csv
from baselines.bench.results import CSV_NAME, read_manifest
from baselines.bench.runner import WHAT_FIELDS
from baselines.policies.registry import policy_label

__all__ = ["BASELINES", "baseline_rows", "learner_report", "outcomes", "main"]

#: The planners the learner is paired against by default.
BASELINES: tuple[str, ...] = ("search", "greedy", "distance", "random", "makespan")


def outcomes(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (policy, N), in row order: episodes, success rate, invalid actions, mean makespan over the solved."""
    groups: dict[tuple[str, int], list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault((row["policy"], int(row["n_objects"])), []).append(row)
    out = []
    for (policy, n), group in groups.items():
        solved = [float(r["makespan"]) for r in group if is_solved(r)]
        out.append(
            {
                "policy": policy,
                "n_objects": n,
                "episodes": len(group),
                "success_rate": len(solved) / len(group),
                "invalid_actions": int(sum(int(r["invalid_actions"]) for r in group)),
                "makespan_solved": float(np.mean(solved)) if solved else None,
            }
        )
    return out


def baseline_rows(out: str | Path, source: str | Path, policies: Sequence[str]) -> list[dict[str, Any]]:
    """The rows of ``policies`` in the bench in ``source``, checked to be the bench in ``out``.

    Args:
        out: The learner's results directory (its ``bench.json``).
        source: A bench of the same instances and settings holding the planners' rows.
        policies: The policy labels to take from ``source``.

    Raises:
        ValueError: If either directory has no ``bench.json``, if the two differ in
            anything but their policies, or if ``source`` lacks one of ``policies``.
    """
    mine, theirs = read_manifest(out), read_manifest(source)
    for directory, manifest in ((out, mine), (source, theirs)):
        if manifest is None:
            raise ValueError(f"no bench.json in {directory}: --baselines-from needs two benches to compare")
    for key in WHAT_FIELDS:
        if key != "policies" and mine.get(key) != theirs.get(key):
            raise ValueError(
                f"--baselines-from: {source} holds another bench than {out} ({key} differs); "
                "run the learner with the same --n-objects, --episodes, --seed, --motion and --env-id"
            )
    _require_policies(source, theirs, policies)
    return [r for r in read_csv(Path(source) / CSV_NAME) if r["policy"] in set(policies)]


def _require_policies(source: str | Path, manifest: dict[str, Any], policies: Sequence[str]) -> None:
    """Refuse a ``--baselines-from`` bench that did not run every one of ``policies``."""
    missing = [p for p in policies if p not in manifest.get("policies", [])]
    if missing:
        raise ValueError(f"--baselines-from: {source} has no episodes of {missing} (it ran {manifest.get('policies')})")


def learner_report(
    out: str | Path,
    reference: str,
    baselines_from: str | Path | None = None,
    baselines: Sequence[str] = BASELINES,
) -> str:
    """Write ``learner.json`` and ``learner.md`` of the bench in ``out``; the Markdown.

    Args:
        out: A bench's results directory (its ``episodes.csv``).
        reference: The learner's policy label (e.g. ``"ppo"`` or ``"ppo:a/model"``).
        baselines_from: A bench of the same instances whose rows of ``baselines`` join
            those in ``out`` (:func:`baseline_rows`); None to use ``out``'s alone.
        baselines: The policies taken from ``baselines_from``.

    Raises:
        ValueError: If the directory has no episodes, or none of ``reference``, or
            ``baselines_from`` is not the same bench.
    """
    out = Path(out)
    path = out / CSV_NAME
    if not path.is_file():
        raise ValueError(f"no {CSV_NAME} in {out}")
    rows = read_csv(path)
    if not any(r["policy"] == reference for r in rows):
        raise ValueError(f"{path} holds no episode of {reference!r}")
    sources = str(path)
    if baselines_from is not None:
        taken = [policy_label(b) for b in baselines]
        rows = [r for r in rows if r["policy"] not in taken] + baseline_rows(out, baselines_from, taken)
        sources += f", planners from {Path(baselines_from) / CSV_NAME}"
    table, paired = outcomes(rows), paired_comparison(rows, reference=reference)
    record = {
        "outcomes": table,
        "paired": paired,
        "baselines_from": None if baselines_from is None else str(baselines_from),
    }
    (out / "learner.json").write_text(json.dumps(record, indent=2) + "\n")
    lines = [
        f"### Outcomes per policy and N ({sources})",
        "",
        "| N | policy | episodes | success (%) | invalid actions | makespan (s), mean over solved |",
        "|---|---|---|---|---|---|",
    ]
    for t in sorted(table, key=lambda t: t["n_objects"]):
        span = "-" if t["makespan_solved"] is None else f"{t['makespan_solved']:.2f}"
        lines.append(
            f"| {t['n_objects']} | {t['policy']} | {t['episodes']} | {100 * t['success_rate']:.1f} "
            f"| {t['invalid_actions']} | {span} |"
        )
    markdown = "\n".join(lines) + "\n\n" + paired_markdown(paired)
    (out / "learner.md").write_text(markdown)
    return markdown


def _check_source(args: argparse.Namespace) -> None:
    """Refuse, before anything runs, a ``--baselines-from`` bench of other instances or settings."""
    source = read_manifest(args.baselines_from)
    if source is None:
        raise ValueError(f"--baselines-from: no bench.json in {args.baselines_from}")
    seeds = [[n, e, instance_seed(args.seed, n, e)] for n in args.n_objects for e in range(args.episodes)]
    theirs = [list(i[:3]) for i in source.get("instances", [])]
    if (source.get("env_id"), source.get("motion")) != (args.env_id, args.motion) or theirs != seeds:
        raise ValueError(
            f"--baselines-from: {args.baselines_from} holds another bench (its env {source.get('env_id')}, motion "
            f"{source.get('motion')}, {len(theirs)} instances); run with its --n-objects, --episodes, --seed, "
            "--motion and --env-id"
        )
    _require_policies(args.baselines_from, source, args.baselines)


def _bench_args(args: argparse.Namespace, spec: str) -> list[str]:
    """The ``dual-retrieval bench`` arguments of this evaluation."""
    baselines = [] if args.baselines_from is not None else args.baselines
    argv = ["bench", "--policies", spec, *baselines, "--n-objects", *map(str, args.n_objects)]
    argv += ["--episodes", str(args.episodes), "--seed", str(args.seed), "--motion", args.motion]
    argv += ["--env-id", args.env_id, "--out", str(args.out), "--workers", str(args.workers)]
    return argv + ["--resume"] * args.resume + ["--no-progress"] * args.no_progress


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m agents.benchmark``: run the bench (unless ``--report-only``), then the learner's report."""
    p = argparse.ArgumentParser(prog="python -m agents.benchmark", description=__doc__.splitlines()[0])
    p.add_argument("--model", default="ppo", help="ppo (the shipped model), or a model file or run directory")
    p.add_argument("--baselines", nargs="*", default=list(BASELINES), help="built-in policies to pair against")
    p.add_argument("--n-objects", nargs="+", type=int, default=[12, 16, 20, 24], metavar="N")
    p.add_argument("--episodes", type=int, default=30, help="instances per N")
    p.add_argument("--seed", type=int, default=0, help="the bench seed (instances derive from it)")
    p.add_argument("--motion", default="planned", help="the env's motion mode")
    p.add_argument("--env-id", default="DualRetrieval-v1")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--out", type=Path, default=Path("results/ppo"))
    p.add_argument(
        "--baselines-from",
        type=Path,
        metavar="DIR",
        help="run only the learner; take the planners' episodes from the bench in DIR (same instances)",
    )
    p.add_argument("--resume", action="store_true", help="run only the episodes missing from OUT")
    p.add_argument("--report-only", action="store_true", help="only rebuild learner.md from OUT")
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    spec = "ppo" if args.model == "ppo" else f"ppo:{args.model}"
    if args.baselines_from is not None and not args.report_only:
        try:
            _check_source(args)
        except ValueError as e:
            print(f"{p.prog}: error: {e}", file=sys.stderr)
            return 2
    if not args.report_only:
        from baselines import cli

        status = cli.main(_bench_args(args, spec))
        if status:
            return status
    try:
        print(learner_report(args.out, policy_label(spec), args.baselines_from, args.baselines))
    except ValueError as e:
        print(f"{p.prog}: error: {e}", file=sys.stderr)
        return 2
    print(f"learner's report written to {args.out}/learner.md and learner.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())

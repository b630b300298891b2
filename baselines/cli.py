"""The ``dual-retrieval`` command line (also ``python -m dual_retrieval_env`` / ``python -m baselines``).

It lives in :mod:`baselines`, the top of the layers it drives (``docs/design.md``);
commands from other packages (``train``, from :mod:`agents`) are found through the
entry point group :data:`~baselines.registry.COMMAND_GROUP`, and ``PREFIX:PATH``
policies through :data:`~baselines.registry.POLICY_GROUP`.

Subcommands:

* ``bench`` -- the paper's experiment: every policy on the same instances, a
  per-episode CSV, ``summary.json``, ``summary.md`` (Tables I/II) and plots.
  With no arguments: N = 12, 10 episodes, the four built-in policies, motion
  ``planned``, output in ``results/``.
* ``run`` -- one episode of one policy, metrics printed as JSON.
* ``train`` -- train a MaskablePPO allocator (``agents``, the ``rl`` extra).

Bad input (unknown policy, non-positive counts, an unwritable output directory, a
corrupt scene file, a missing ``agents`` package for ``ppo:PATH``) exits with
status 2 and a one-line message on stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from baselines import registry
from dual_retrieval_env.checks import int_at_least, positive_seconds
from dual_retrieval_env.env import MOTIONS

PROG = "dual-retrieval"
DEFAULT_POLICIES = ("search", "greedy", "distance", "random")


class UsageError(Exception):
    """Bad command-line input: reported on one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr (no usage dump)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise UsageError(message)


_count = int_at_least(1)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``dual-retrieval``."""
    parser = _Parser(prog=PROG, description="Two-manipulator object retrieval: experiments.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    bench = sub.add_parser("bench", help="run the paper's benchmark (Tables I/II, Figs. 6/7)")
    bench.add_argument(
        "--policies",
        nargs="+",
        default=list(DEFAULT_POLICIES),
        metavar="POLICY",
        help="built-in names (search greedy distance random makespan) or ppo:PATH",
    )
    bench.add_argument("--n-objects", nargs="+", type=_count, default=[12], metavar="N")
    bench.add_argument("--episodes", type=_count, default=10, help="instances per N")
    bench.add_argument("--seed", type=int, default=0, help="benchmark seed (instances derive from it)")
    bench.add_argument("--motion", choices=MOTIONS, default="planned")
    bench.add_argument("--out", type=Path, default=Path("results"), help="output directory")
    bench.add_argument("--workers", type=_count, default=1, help="parallel processes")
    bench.add_argument("--time-limit", type=positive_seconds, default=200.0, help="TAMP time limit per episode (s)")
    bench.add_argument(
        "--scenes",
        nargs="+",
        type=Path,
        metavar="PATH",
        help="scene JSON files or directories to use instead of sampling",
    )
    bench.add_argument("--max-objects", type=_count, default=None, help="env object slots (default: N)")
    bench.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    run = sub.add_parser("run", help="run one episode and print its metrics as JSON")
    run.add_argument("--policy", default="greedy", help="built-in name or ppo:PATH")
    run.add_argument("--n-objects", type=_count, default=12)
    run.add_argument("--seed", type=int, default=0)
    run.add_argument("--scene", type=Path, default=None, help="scene JSON (default: sampled from --seed)")
    run.add_argument("--motion", choices=MOTIONS, default="planned")
    for name, entry in registry.group(registry.COMMAND_GROUP).items():
        if name in BUILT_IN:
            continue
        try:
            register = entry.load()  # e.g. agents' train: light, no torch/sb3 import
        except ImportError:
            continue  # the providing package is broken or gone: no such subcommand
        register(sub)
    return parser


def _check_policies(specs: Sequence[str]) -> list[str]:
    out = []
    for spec in specs:
        try:
            spec = registry.check_policy(spec)
        except ValueError as e:
            raise UsageError(str(e)) from None
        if spec not in out:
            out.append(spec)
    return _check_labels(out)


def _check_labels(specs: list[str]) -> list[str]:
    """Refuse two policies that would share one label (their rows would merge)."""
    seen: dict[str, str] = {}
    for spec in specs:
        label = registry.policy_label(spec)
        if label in seen:
            raise UsageError(
                f"policies {seen[label]!r} and {spec!r} would share the label {label!r}; rename a model file"
            )
        seen[label] = spec
    return specs


def _prepare_out(out: Path) -> None:
    try:
        (out / "scenes").mkdir(parents=True, exist_ok=True)
        probe = out / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as e:
        raise UsageError(f"cannot write to --out {out}: {e.strerror or e}") from None


def cmd_bench(args: argparse.Namespace) -> int:
    """``dual-retrieval bench``: run, report, print the table."""
    from baselines import evaluate, report

    policies = _check_policies(args.policies)
    _prepare_out(args.out)
    try:
        if args.scenes:
            instances = evaluate.load_instances(args.scenes, args.seed)
        else:
            instances = evaluate.sample_instances(args.n_objects, args.episodes, args.seed)
    except ValueError as e:
        raise UsageError(str(e)) from None
    if args.max_objects is not None and args.max_objects < max(i.n_objects for i in instances):
        raise UsageError(f"--max-objects {args.max_objects} is smaller than the largest scene")
    evaluate.save_instances(instances, args.out / "scenes")
    rows = evaluate.run_bench(
        policies, instances, args.motion, args.time_limit, args.workers, args.max_objects, progress=not args.no_progress
    )
    title = f"{args.motion} motion, seed {args.seed}, time limit {args.time_limit:g} s"
    table = report.write_reports(rows, args.out, title)
    print(table)
    print(f"results written to {args.out}/ (episodes.csv, summary.json, summary.md, *.png, scenes/)")
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    """``dual-retrieval run``: one episode, metrics as JSON on stdout."""
    from baselines import evaluate

    [spec] = _check_policies([args.policy])
    try:
        if args.scene is not None:
            [instance] = evaluate.load_instances([args.scene], args.seed)
        else:
            [instance] = evaluate.sample_instances([args.n_objects], 1, args.seed)
    except ValueError as e:
        raise UsageError(str(e)) from None
    row = evaluate.run_job(evaluate.Job(spec, instance, args.motion, float("inf")))
    print(json.dumps(row, indent=2))
    return 0


#: The built-in subcommands; plug-in ones (``train``) set ``func`` on their parser.
BUILT_IN = {"bench": cmd_bench, "run": cmd_run}
#: Every subcommand: built-in, then those of :data:`~baselines.registry.COMMAND_GROUP`.
COMMANDS = {**BUILT_IN, **{name: None for name in registry.group(registry.COMMAND_GROUP)}}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``dual-retrieval``; returns the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help()
            return 2
        func = BUILT_IN.get(args.command) or args.func
        return func(args)
    except UsageError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130

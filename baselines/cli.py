"""The ``dual-retrieval`` command line (also ``python -m dual_retrieval_env`` / ``python -m baselines``).

It lives in :mod:`baselines`, the top of the layers it drives (``docs/design.md``);
commands from other packages (``train``, from :mod:`agents`) are found through the
entry point group :data:`~baselines.policies.registry.COMMAND_GROUP`, and ``PREFIX:PATH``
policies through :data:`~baselines.policies.registry.POLICY_GROUP`.

Subcommands:

* ``bench`` -- the paper's experiment: every policy on the same instances, a
  per-episode CSV (each episode appended as it ends), ``summary.json``,
  ``summary.md`` (Tables I/II) and plots. With no arguments: ``DualRetrieval-v1``
  (asynchronous MMAS), N = 12, 10 episodes, the four built-in policies, motion
  ``planned``, output in ``results/``; ``--env-id DualRetrieval-v0`` runs the paper's
  synchronised env, ``--schedule sync|async`` overrides either id's schedule.
  ``--resume`` skips the episodes already in the CSV; ``--backend ray`` runs on Ray.
* ``report DIR`` -- rebuild a results directory's (or a sweep's) reports from its CSV.
* ``sweep CONFIG`` -- a grid of benches from a TOML file (:mod:`baselines.bench.sweep`).
* ``run`` -- one episode of one policy, metrics printed as JSON.
* ``train`` -- train a MaskablePPO allocator (``agents``, the ``rl`` extra).
* ``bank build|info|clear`` -- scene banks (:mod:`baselines.banks`): the scenes of
  seeds 0..K-1 sampled once, so that ``env.reset(seed=k)`` reads its scene.

Bad input (unknown policy, non-positive counts, an unwritable or locked output
directory, a corrupt scene file or sweep config, a missing ``agents`` package for
``ppo:PATH``, a missing ``ray`` for ``--backend ray``) exits with status 2 and a
one-line message on stderr. An episode that fails for good (after Ray's retries)
exits with status 1; the episodes finished before it stay in the CSV for ``--resume``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Any

from baselines.bench.backends import BACKENDS, Backend, BackendUnavailable, JobFailed, make_backend
from baselines.bench.jobs import DEFAULT_ENV_ID
from baselines.bench.results import BenchLock, ResultsError
from baselines.policies import registry
from dual_retrieval_env import ENV_IDS
from dual_retrieval_env.env import MOTION_ALIASES, MOTIONS, SCHEDULES
from dual_retrieval_env.world.checks import int_at_least, positive_seconds
from dual_retrieval_env.world.scene import (
    DEFAULT_HEIGHT_RANGE,
    DEFAULT_MAX_ATTEMPTS,
    DEFAULT_MIN_GAP,
    DEFAULT_RADIUS_RANGE,
    Shelf,
)

PROG = "dual-retrieval"
DEFAULT_POLICIES = ("search", "greedy", "distance", "random")


class UsageError(Exception):
    """Bad command-line input: reported on one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr (no usage dump)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise UsageError(message)


_count = int_at_least(1)


#: The --motion help: the modes (a former name is accepted, with a note on stderr).
MOTION_HELP = "planned: PyBullet arm motions; geometric: the fitted time model (fast); physics: planned, then simulated"


def _add_env_options(parser: argparse.ArgumentParser) -> None:
    """``--env-id`` and ``--schedule``: which env the episodes run on."""
    ids = ", ".join(f"{env_id} ({schedule})" for env_id, schedule in ENV_IDS.items())
    parser.add_argument(
        "--env-id", choices=tuple(ENV_IDS), default=DEFAULT_ENV_ID, help=f"the env (its schedule): {ids}"
    )
    parser.add_argument(
        "--schedule",
        choices=SCHEDULES,
        default=None,
        help="MMAS schedule, over the id's own: sync (the paper's steps) or async (continuous time)",
    )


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
        help=f"built-in names ({' '.join(registry.POLICY_NAMES)}) or ppo:PATH",
    )
    bench.add_argument("--n-objects", nargs="+", type=_count, default=[12], metavar="N")
    bench.add_argument("--episodes", type=_count, default=10, help="instances per N")
    bench.add_argument("--seed", type=int, default=0, help="benchmark seed (instances derive from it)")
    bench.add_argument("--motion", choices=MOTIONS + tuple(MOTION_ALIASES), default="planned", help=MOTION_HELP)
    bench.add_argument("--out", type=Path, default=Path("results"), help="output directory")
    bench.add_argument("--time-limit", type=positive_seconds, default=200.0, help="TAMP time limit per episode (s)")
    bench.add_argument(
        "--scenes",
        nargs="+",
        type=Path,
        metavar="PATH",
        help="scene JSON files or directories to use instead of sampling",
    )
    bench.add_argument("--max-objects", type=_count, default=None, help="env object slots (default: N)")
    _add_env_options(bench)
    _add_run_options(bench)
    report = sub.add_parser("report", help="rebuild a results directory's reports from its episodes.csv")
    report.add_argument("dir", type=Path, metavar="DIR", help="a bench's --out (or a sweep's)")
    sweep = sub.add_parser("sweep", help="run a grid of benches from a TOML config (examples/sweep.toml)")
    sweep.add_argument("config", type=Path, metavar="CONFIG", help="the sweep's TOML file")
    sweep.add_argument("--out", type=Path, default=None, help="results tree (default: the config's out)")
    _add_run_options(sweep)
    run = sub.add_parser("run", help="run one episode and print its metrics as JSON")
    run.add_argument("--policy", default="greedy", help="built-in name or ppo:PATH")
    run.add_argument("--n-objects", type=_count, default=12)
    run.add_argument("--seed", type=int, default=0)
    run.add_argument("--scene", type=Path, default=None, help="scene JSON (default: sampled from --seed)")
    run.add_argument("--motion", choices=MOTIONS + tuple(MOTION_ALIASES), default="planned", help=MOTION_HELP)
    _add_env_options(run)
    _add_bank_parser(sub)
    for name, entry in registry.group(registry.COMMAND_GROUP).items():
        if name in BUILT_IN:
            continue
        try:
            register = entry.load()  # e.g. agents' train: light, no torch/sb3 import
        except ImportError:
            continue  # the providing package is broken or gone: no such subcommand
        register(sub)
    return parser


def _add_bank_parser(sub: Any) -> None:
    """``bank build``, ``bank info`` and ``bank clear``."""
    bank = sub.add_parser("bank", help="scene banks: sampled scenes by seed, read by seeded resets")
    actions = bank.add_subparsers(dest="bank_command", metavar="ACTION", parser_class=_Parser)
    build = actions.add_parser("build", help="sample the scenes of seeds 0..K-1 into the bank of each N")
    build.add_argument("--n-objects", nargs="+", type=_count, default=[12], metavar="N")
    build.add_argument("--seeds", default="1000", metavar="K|A:B", help="seeds 0..K-1, or A..B-1 (default 1000)")
    shelf = Shelf()
    build.add_argument(
        "--shelf",
        nargs=3,
        type=float,
        default=[shelf.width, shelf.depth, shelf.height],
        metavar=("WIDTH", "DEPTH", "HEIGHT"),
        help="the env's shelf interior (m)",
    )
    build.add_argument(
        "--radius-range", nargs=2, type=float, default=list(DEFAULT_RADIUS_RANGE), metavar=("LOW", "HIGH")
    )
    build.add_argument(
        "--height-range", nargs=2, type=float, default=list(DEFAULT_HEIGHT_RANGE), metavar=("LOW", "HIGH")
    )
    build.add_argument("--min-gap", type=float, default=DEFAULT_MIN_GAP, help="least gap between cylinders (m)")
    build.add_argument(
        "--max-attempts",
        type=_count,
        default=DEFAULT_MAX_ATTEMPTS,
        help=f"draws per seed before giving up (the env allows {DEFAULT_MAX_ATTEMPTS})",
    )
    build.add_argument("--workers", type=_count, default=1, help="parallel processes (default 1)")
    build.add_argument(
        "--tables",
        action="store_true",
        help="keep each scene's T-graph tables too: resets from the bank sweep nothing (a larger file)",
    )
    build.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    info = actions.add_parser("info", help="list the banks: settings, seeds, size, whether this code uses them")
    clear = actions.add_parser("clear", help="delete the banks")
    clear.add_argument("--stale", action="store_true", help="only those this code would not use")
    for parser in (build, info, clear):
        parser.add_argument(
            "--dir",
            type=Path,
            default=None,
            help="the banks' directory (default: $DUAL_RETRIEVAL_BANKS, else the user cache)",
        )


def _add_run_options(parser: argparse.ArgumentParser) -> None:
    """Options of how a bench runs (not what it runs): backend, workers, resume, progress."""
    parser.add_argument(
        "--backend",
        choices=BACKENDS,
        default="local",
        help="local: this process or a process pool; ray: Ray tasks (pip install -e '.[ray]')",
    )
    parser.add_argument(
        "--workers",
        type=_count,
        default=None,
        help="local: parallel processes (default 1); ray: CPUs of the local Ray instance (default: all)",
    )
    parser.add_argument(
        "--address", default=None, help="ray: the cluster to join (default: $RAY_ADDRESS, else a local instance)"
    )
    parser.add_argument("--resume", action="store_true", help="keep episodes.csv and run only the missing episodes")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")


@contextmanager
def _usage_errors(*kinds: type[Exception]) -> Iterator[None]:
    """Report bad input found below the command line as a usage error.

    Args:
        kinds: The exceptions that are bad input (default: ValueError and a missing backend).
    """
    caught = kinds or (ValueError, BackendUnavailable)
    try:
        yield
    except caught as e:
        raise UsageError(str(e)) from None


def _check_policies(specs: Sequence[str]) -> list[str]:
    with _usage_errors():
        return registry.check_policies(list(specs))


def _check_labels(specs: list[str]) -> list[str]:
    """Refuse two policies that would share one label (their rows would merge)."""
    with _usage_errors():
        return registry.check_labels(specs)


def _make_backend(args: argparse.Namespace) -> Backend:
    """The backend of ``--backend``, ``--workers`` and ``--address`` (checked before any work)."""
    with _usage_errors():
        return make_backend(args.backend, args.workers, args.address)


@contextmanager
def _locked(directories: Sequence[Path], what: str) -> Iterator[None]:
    """Hold the lock of every directory (:class:`~baselines.bench.results.BenchLock`); a held one is a usage error."""
    with ExitStack() as stack:
        try:
            for d in directories:
                stack.enter_context(BenchLock(d, what))
        except ResultsError as e:
            raise UsageError(str(e)) from None
        yield


def _run_logged(run: Callable[[], Any], out: Path) -> None:
    """Run a logged bench; on an interruption or a failed episode, say how to resume."""
    hint = f"the finished episodes are in {out}; rerun with --resume to run the rest"
    try:
        with _usage_errors(ResultsError):  # not ValueError: an episode's own error is a bug, with its traceback
            run()
    except KeyboardInterrupt:
        raise _Stopped(f"interrupted; {hint}", 130) from None
    except JobFailed as e:
        raise _Stopped(f"error: {e}; {hint}", 1) from None


class _Stopped(Exception):
    """A run that stopped short (not a usage error): a message on stderr and an exit status."""

    def __init__(self, message: str, status: int) -> None:
        super().__init__(message)
        self.status = status


def _prepare_out(out: Path, scenes: bool = True, flag: str = "--out") -> None:
    """Create ``out`` (and ``out/scenes``) and check it is writable; a usage error naming ``flag`` if not."""
    try:
        (out / "scenes" if scenes else out).mkdir(parents=True, exist_ok=True)
        probe = out / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as e:
        raise UsageError(f"cannot write to {flag} {out}: {e.strerror or e}") from None


def cmd_bench(args: argparse.Namespace) -> int:
    """``dual-retrieval bench``: run (each episode logged as it ends), report from the CSV, print the table."""
    from baselines.bench import report, runner

    policies = _check_policies(args.policies)
    backend = _make_backend(args)
    _prepare_out(args.out)
    with _usage_errors():
        if args.scenes:
            instances = runner.load_instances(args.scenes, args.seed)
        else:
            instances = runner.sample_instances(args.n_objects, args.episodes, args.seed)
    if args.max_objects is not None and args.max_objects < max(i.n_objects for i in instances):
        raise UsageError(f"--max-objects {args.max_objects} is smaller than the largest scene")
    with _usage_errors():  # the env refuses some (motion, schedule) pairs: say so before any episode
        jobs = runner.make_jobs(
            policies, instances, args.motion, args.time_limit, args.max_objects, args.env_id, args.schedule
        )
    schedule = jobs[0].schedule
    title = f"{args.env_id} ({schedule}), {args.motion} motion, seed {args.seed}, time limit {args.time_limit:g} s"
    bench = runner.LoggedBench(args.out, jobs, {"title": title, "seed": args.seed})
    with _locked([args.out], "bench"):
        runner.save_instances(instances, args.out / "scenes")
        _run_logged(lambda: runner.run_logged([bench], backend, args.resume, not args.no_progress), args.out)
        with _usage_errors(ResultsError):
            table = report.rebuild(args.out)
    print(table)
    print(f"results written to {args.out}/ (episodes.csv, summary.json, summary.md, *.png, scenes/)")
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    """``dual-retrieval report DIR``: rebuild the summaries (and the sorted CSV) from ``episodes.csv``."""
    from baselines.bench import report, sweep

    if not args.dir.is_dir():
        raise UsageError(f"{args.dir} is not a directory")
    is_sweep = sweep.is_sweep(args.dir)
    with _usage_errors(ResultsError, sweep.ConfigError):
        dirs = [args.dir, *(sweep.cell_dirs(args.dir) if is_sweep else [])]
    with _locked(dirs, "report"), _usage_errors(ResultsError, sweep.ConfigError):
        table = sweep.rebuild(args.dir) if is_sweep else report.rebuild(args.dir)
    print(table)
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    """``dual-retrieval sweep CONFIG``: every bench of the grid into one results tree, one combined report."""
    from baselines.bench import sweep

    with _usage_errors():
        config = sweep.load_config(args.config)
    out = args.out or config.out
    backend = _make_backend(args)
    _prepare_out(out, scenes=False)
    with _usage_errors():
        cells = sweep.plan(config, out)
    with _locked([out, *(c.out for c in cells)], "sweep"):
        sweep.save_scenes(cells)
        _run_logged(lambda: sweep.run(config, cells, out, backend, args.resume, not args.no_progress), out)
        with _usage_errors(ResultsError):
            table = sweep.rebuild(out)
    print(table)
    print(f"results written to {out}/ (summary.md, summary.json, episodes.csv; one bench directory per cell)")
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    """``dual-retrieval run``: one episode, metrics as JSON on stdout."""
    from baselines.bench import runner

    [spec] = _check_policies([args.policy])
    try:
        if args.scene is not None:
            [instance] = runner.load_instances([args.scene], args.seed)
        else:
            [instance] = runner.sample_instances([args.n_objects], 1, args.seed)
    except ValueError as e:
        raise UsageError(str(e)) from None
    with _usage_errors():
        [job] = runner.make_jobs([spec], [instance], args.motion, float("inf"), None, args.env_id, args.schedule)
    row = runner.run_job(job)
    print(json.dumps({"env_id": job.env_id, "schedule": job.schedule, **row}, indent=2))
    return 0


def cmd_bank(args: argparse.Namespace) -> int:
    """``dual-retrieval bank build|info|clear``: the scene banks of a directory."""
    from baselines import banks
    from dual_retrieval_env.bank.settings import BankSettings, bank_dir

    if args.bank_command is None:
        raise UsageError("bank needs an action: build, info or clear")
    directory = args.dir or bank_dir()
    if args.bank_command == "build":
        with _usage_errors():
            seeds = banks.parse_seeds(args.seeds)
            settings = [
                BankSettings(
                    n,
                    Shelf(*args.shelf),
                    radius_range=args.radius_range,
                    height_range=args.height_range,
                    min_gap=args.min_gap,
                )
                for n in args.n_objects
            ]
        _prepare_out(directory, scenes=False, flag="--dir")
        try:
            built = banks.build(
                settings, seeds, args.max_attempts, directory, args.workers, not args.no_progress, args.tables
            )
        except KeyboardInterrupt:
            raise _Stopped(f"interrupted; the scenes sampled so far are in {directory}", 130) from None
        for b in built:
            failed = f", {len(b.failed)} seeds without a scene in {args.max_attempts} draws" if b.failed else ""
            print(f"{b.path}: {b.seeds} scenes ({b.added} new{failed})")
        return 0
    if args.bank_command == "info":
        files = banks.listing(directory)
        print(f"{directory}: {len(files)} bank{'s' * (len(files) != 1)}")
        for f in files:
            print(_describe(f))
        return 0
    gone = banks.clear(directory, args.stale)
    print(f"{directory}: deleted {len(gone)} file{'s' * (len(gone) != 1)}")
    return 0


def _describe(f: Any) -> str:
    """One line of ``bank info``: file, N, seeds, size, status, the settings that differ from the defaults."""
    size = f"{f.size / 1e6:.1f} MB" if f.size >= 1e6 else f"{f.size / 1e3:.0f} kB"
    if f.bank is None:
        return f"  {f.path.name}  {size}  damaged: {f.error}"
    bank = f.bank
    seeds = f"seeds {bank.seeds[0]}..{bank.seeds[-1]} ({len(bank)})" if len(bank) else "no seeds"
    status = "current" if f.current else "stale (other code or maps: not used)"
    status += ", with tables" if bank.tables is not None else ""
    s, default = bank.settings.to_dict(), type(bank.settings)(bank.settings.n_objects).to_dict()
    other = " ".join(f"{k}={v}" for k, v in s.items() if v != default[k])
    return f"  {f.path.name}  N={bank.settings.n_objects}  {seeds}  {size}  {status}{'  ' + other if other else ''}"


#: The built-in subcommands; plug-in ones (``train``) set ``func`` on their parser.
BUILT_IN = {"bench": cmd_bench, "report": cmd_report, "sweep": cmd_sweep, "run": cmd_run, "bank": cmd_bank}
#: Every subcommand: built-in, then those of :data:`~baselines.policies.registry.COMMAND_GROUP`.
COMMANDS = {**BUILT_IN, **{name: None for name in registry.group(registry.COMMAND_GROUP)}}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``dual-retrieval``; returns the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help()
            return 2
        if getattr(args, "motion", None) in MOTION_ALIASES:
            new = MOTION_ALIASES[args.motion]
            print(f"{PROG}: --motion {args.motion} is deprecated, use --motion {new} (the same mode)", file=sys.stderr)
            args.motion = new
        func = BUILT_IN.get(args.command) or args.func
        return func(args)
    except UsageError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    except _Stopped as e:
        print(f"{PROG}: {e}", file=sys.stderr)
        return e.status
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130

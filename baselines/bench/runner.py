"""Benchmark runner: the same instances for every policy, on a backend, into a results directory.

Instances live in :mod:`baselines.bench.instances`, a job, its episode and its row in
:mod:`baselines.bench.jobs`, the backends (this process, a process pool, Ray) in
:mod:`baselines.bench.backends` and the crash-safe results directory in
:mod:`baselines.bench.results`; this module runs the (policy, instance) jobs and re-exports
the names callers have always found here. :func:`run_bench` returns the rows;
:func:`run_logged` appends each to its directory's ``episodes.csv`` as it ends,
skipping with ``resume`` the jobs already there.

The paper evaluates every method on an identical set of instances (30 per N).
:func:`sample_instances` draws each (N, episode) scene once, from a seed derived
from the benchmark seed, so every policy is reset with ``options={"scene": ...}`` on
exactly the same scene. :func:`run_bench` runs every (policy, instance) job, one env
per process, and returns the per-episode rows sorted by (policy, N, episode), so
``workers=K`` and the Ray backend give the same rows as a serial run (timings aside).
Every job names its env id and schedule (``DualRetrieval-v1``, async, by default);
``bench.json`` records them, so ``--resume`` refuses a directory of another env.

TAMP time
---------
The paper's TAMP time covers task planning and allocation as well as motion
planning. Each row's ``tamp_time`` is the env's ``planning_time`` (T-graph and
motion planning, wall clock) plus the policy's own ``allocation_time``; an episode
whose ``tamp_time`` exceeds ``time_limit`` is stopped and counts as a failure
(``success_in_time`` = 0), as in the paper's success rate within 200 s.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from baselines.bench.backends import Backend, LocalBackend
from baselines.bench.instances import Instance, instance_seed, load_instances, sample_instances, save_instances
from baselines.bench.jobs import (
    COLUMNS,
    DEFAULT_ENV_ID,
    EXTRA_KEYS,
    ID_KEYS,
    METRIC_KEYS,
    EpisodeLog,
    Job,
    check_env,
    columns_for,
    play_episode,
    run_episode,
    run_job,
)
from baselines.bench.results import CSV_NAME, ResultsError, ResultsLog, read_manifest, sort_rows, write_manifest
from baselines.policies.registry import policy_label

__all__ = [
    "COLUMNS",
    "EXTRA_KEYS",
    "ID_KEYS",
    "METRIC_KEYS",
    "EpisodeLog",
    "Instance",
    "Job",
    "LoggedBench",
    "instance_seed",
    "load_instances",
    "make_jobs",
    "play_episode",
    "policy_label",
    "run_bench",
    "run_episode",
    "run_job",
    "run_logged",
    "sample_instances",
    "save_instances",
]

#: Manifest fields that say what a bench runs: ``--resume`` refuses a directory where one differs.
WHAT_FIELDS: tuple[str, ...] = ("env_id", "schedule", "policies", "motion", "time_limit", "max_objects", "instances")
#: The fields of :data:`WHAT_FIELDS` set by ``--env-id`` and ``--schedule``: a refused resume says so.
ENV_FIELDS: tuple[str, ...] = ("env_id", "schedule")


def make_jobs(
    policies: Sequence[str],
    instances: Sequence[Instance],
    motion: str = "planned",
    time_limit: float = 200.0,
    max_objects: int | None = None,
    env_id: str = DEFAULT_ENV_ID,
    schedule: str | None = None,
) -> list[Job]:
    """Every (instance, policy) job, instance by instance.

    Args:
        policies: Policy specs.
        instances: The shared instances.
        motion: The env's motion mode.
        time_limit: TAMP time limit per episode (s).
        max_objects: The env's object slots (default: each instance's N).
        env_id: The registered env id.
        schedule: ``"sync"`` or ``"async"``; None: the id's own.

    Raises:
        ValueError: For an unknown env id or schedule, or settings the env refuses
            (checked by making the env once; the message is the env's).
    """
    jobs = [Job(p, inst, motion, time_limit, max_objects, env_id, schedule) for inst in instances for p in policies]
    if jobs:
        check_env(jobs[0])
    return jobs


def run_bench(
    policies: Sequence[str],
    instances: Sequence[Instance],
    motion: str = "planned",
    time_limit: float = 200.0,
    workers: int = 1,
    max_objects: int | None = None,
    progress: bool = True,
    backend: Backend | None = None,
    env_id: str = DEFAULT_ENV_ID,
    schedule: str | None = None,
) -> list[dict[str, Any]]:
    """Run every policy on every instance.

    Args:
        policies: Policy specs (built-in names or ``ppo:PATH``).
        instances: The shared instances.
        motion: The env's motion mode, ``"planned"``, ``"geometric"`` or ``"physics"``.
        time_limit: TAMP time limit per episode (s).
        workers: Processes of the default local backend; 1 runs in this process.
        max_objects: The env's object slots (default: each instance's N).
        progress: Show a tqdm progress bar.
        backend: Where the jobs run (default: ``LocalBackend(workers)``).
        env_id: The registered env id (default ``DualRetrieval-v1``).
        schedule: ``"sync"`` or ``"async"``; None: the id's own.

    Returns:
        One row per (policy, instance), sorted by (policy order, N, episode).
    """
    jobs = make_jobs(policies, instances, motion, time_limit, max_objects, env_id, schedule)
    rows: list[dict[str, Any]] = []
    with progress_bar(len(jobs), progress) as bar:
        (backend or LocalBackend(workers)).run(jobs, lambda _i, row: rows.append(row), bar)
    return sort_rows(rows, [policy_label(p) for p in policies])


@dataclass
class LoggedBench:
    """One results directory and the jobs whose rows go there (a bench, or a cell of a sweep).

    Attributes:
        out: The results directory.
        jobs: Its jobs, in job order.
        manifest: Extra fields of its ``bench.json`` (e.g. the report's ``title``).
    """

    out: Path
    jobs: list[Job]
    manifest: dict[str, Any] = field(default_factory=dict)

    def what(self) -> dict[str, Any]:
        """The manifest fields of :data:`WHAT_FIELDS`, from the jobs."""
        first = self.jobs[0]
        instances = list({j.instance.name: j.instance for j in self.jobs}.values())
        return {
            "env_id": first.env_id,
            "schedule": first.schedule,
            "policies": list(dict.fromkeys(policy_label(j.policy) for j in self.jobs)),
            "motion": first.motion,
            "time_limit": first.time_limit,
            "max_objects": first.max_objects,
            "instances": [[i.n_objects, i.episode, i.seed, i.name] for i in instances],
        }


def run_logged(benches: Sequence[LoggedBench], backend: Backend, resume: bool = False, progress: bool = True) -> int:
    """Run the jobs of one or more results directories on one backend, each row logged as it ends.

    Each directory gets its ``bench.json`` and a
    :class:`~baselines.bench.results.ResultsLog`; the jobs of all of them go to the backend
    at once, so a sweep keeps every worker busy. The caller holds each directory's
    :class:`~baselines.bench.results.BenchLock` (over the final report too).

    Args:
        benches: The directories and their jobs.
        backend: Where the jobs run.
        resume: Keep each ``episodes.csv`` and skip the (policy, N, episode) rows in it.
        progress: Show a progress bar of finished episodes.

    Returns:
        How many episodes ran (those skipped by ``resume`` not counted).

    Raises:
        ResultsError: If ``resume`` meets a directory whose ``bench.json`` describes
            another bench.
    """
    with ExitStack() as stack:
        pending: list[Job] = []
        logs: list[ResultsLog] = []
        for bench in benches:
            what = bench.what()
            if resume:
                _check_same_bench(bench.out, what)
            write_manifest(bench.out, {**bench.manifest, **what})
            columns = columns_for(what["motion"])
            log = stack.enter_context(ResultsLog(bench.out / CSV_NAME, resume=resume, columns=columns))
            if log.dropped:
                print(f"note: dropped a torn last line of {log.path} (its episode runs again)", file=sys.stderr)
            done = log.done
            todo = [j for j in bench.jobs if j.key not in done]
            pending += todo
            logs += [log] * len(todo)
        total = sum(len(b.jobs) for b in benches)
        with progress_bar(total, progress, initial=total - len(pending)) as bar:
            backend.run(pending, lambda i, row: logs[i].append(row), bar)
    return len(pending)


def _check_same_bench(out: Path, what: dict[str, Any]) -> None:
    """Refuse to resume a directory written by a bench with other policies, instances or settings."""
    old = read_manifest(out)
    if old is None:
        return  # nothing recorded (a new directory): every row of the log is checked by its key
    for key in WHAT_FIELDS:
        if old.get(key) != what[key]:
            hint = "use another --out, or drop --resume to start over"
            if key in ENV_FIELDS and key in old:
                hint = (
                    f"resume with --env-id {old.get('env_id')} --schedule {old.get('schedule')} (a sweep: its "
                    "env_ids and schedules), or " + hint
                )
            elif key in ENV_FIELDS:  # a bench.json from before the env was recorded (it ran DualRetrieval-v0)
                hint = f"its bench.json records no {key}; " + hint
            raise ResultsError(
                f"--resume: {out} holds another bench ({key} differs from this one's: {_short(old.get(key))} "
                f"there, {_short(what[key])} here); {hint}"
            )


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def progress_bar(total: int, enabled: bool, initial: int = 0):
    """A tqdm bar of finished episodes (a context manager)."""
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, desc="episodes", unit="ep", disable=not enabled, dynamic_ncols=True)

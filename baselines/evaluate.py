"""Benchmark runner: the same instances for every policy, serial or in processes.

Instances live in :mod:`baselines.instances`, an episode and its row in
:mod:`baselines.episodes`; this module runs the (policy, instance) jobs, in this
process or in a process pool, and re-exports the names callers have always found here.

The paper evaluates every method on an identical set of instances (30 per N).
:func:`sample_instances` draws each (N, episode) scene once, from a seed derived
from the benchmark seed, so every policy is reset with ``options={"scene": ...}`` on
exactly the same scene. :func:`run_bench` runs every (policy, instance) job, one env
per process, and returns the per-episode rows sorted by (policy, N, episode), so
``workers=K`` gives the same rows as a serial run (timings aside).

TAMP time
---------
The paper's TAMP time covers task planning and allocation as well as motion
planning. Each row's ``tamp_time`` is the env's ``planning_time`` (T-graph and
motion planning, wall clock) plus the policy's own ``allocation_time``; an episode
whose ``tamp_time`` exceeds ``time_limit`` is stopped and counts as a failure
(``success_in_time`` = 0), as in the paper's success rate within 200 s.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any

from baselines.episodes import COLUMNS, EXTRA_KEYS, ID_KEYS, METRIC_KEYS, EpisodeLog, play_episode, run_episode
from baselines.instances import Instance, instance_seed, load_instances, sample_instances, save_instances
from baselines.registry import policy_label, resolve_policy

__all__ = [
    "COLUMNS",
    "EXTRA_KEYS",
    "ID_KEYS",
    "METRIC_KEYS",
    "EpisodeLog",
    "Instance",
    "Job",
    "instance_seed",
    "load_instances",
    "play_episode",
    "policy_label",
    "run_bench",
    "run_episode",
    "run_job",
    "sample_instances",
    "save_instances",
]


@dataclass(frozen=True)
class Job:
    """One (policy, instance) episode of a benchmark."""

    policy: str
    instance: Instance
    motion: str
    time_limit: float
    max_objects: int | None = None


_ENVS: dict[tuple, Any] = {}
_POLICIES: dict[str, Callable] = {}


def run_job(job: Job) -> dict[str, Any]:
    """Run a job on this process's env and policy (created once per process)."""
    import gymnasium as gym

    import dual_retrieval_env  # noqa: F401 - registers the env id

    max_objects = job.max_objects or job.instance.n_objects
    key = (job.motion, max_objects)
    if key not in _ENVS:
        _ENVS[key] = gym.make(
            "DualRetrieval-v0",
            n_objects=min(job.instance.n_objects, max_objects),
            max_objects=max_objects,
            motion=job.motion,
        )
    if job.policy not in _POLICIES:
        _POLICIES[job.policy] = resolve_policy(job.policy)
    row = run_episode(_ENVS[key], _POLICIES[job.policy], job.instance, job.time_limit)
    return {"policy": policy_label(job.policy), **row}


def run_bench(
    policies: Sequence[str],
    instances: Sequence[Instance],
    motion: str = "planned",
    time_limit: float = 200.0,
    workers: int = 1,
    max_objects: int | None = None,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """Run every policy on every instance.

    Args:
        policies: Policy specs (built-in names or ``ppo:PATH``).
        instances: The shared instances.
        motion: The env's motion mode, ``"planned"`` or ``"tgraph"``.
        time_limit: TAMP time limit per episode (s).
        workers: Processes; 1 runs in this process.
        max_objects: The env's object slots (default: each instance's N).
        progress: Show a tqdm progress bar.

    Returns:
        One row per (policy, instance), sorted by (policy order, N, episode).
    """
    jobs = [Job(p, inst, motion, time_limit, max_objects) for inst in instances for p in policies]
    bar = _progress_bar(len(jobs), progress)
    if workers <= 1:
        rows = []
        for job in jobs:
            rows.append(run_job(job))
            bar.update()
    else:
        rows = _run_parallel(jobs, workers, bar)
    bar.close()
    order = {policy_label(p): i for i, p in enumerate(policies)}
    return sorted(rows, key=lambda r: (order[r["policy"]], r["n_objects"], r["episode"]))


def _run_parallel(jobs: list[Job], workers: int, bar) -> list[dict[str, Any]]:
    ctx = multiprocessing.get_context("spawn")
    rows = []
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        for fut in as_completed([pool.submit(run_job, job) for job in jobs]):
            rows.append(fut.result())
            bar.update()
    return rows


def _progress_bar(total: int, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, desc="episodes", unit="ep", disable=not enabled, dynamic_ncols=True)

"""Benchmark episodes: one (policy, instance) job, its episode and its CSV row.

A :class:`Job` names one episode of a bench; :func:`run_job` runs it on the env and
policy of the calling process (created once per process, so every backend of
:mod:`baselines.bench.backends` -- this process, a process pool, Ray workers -- runs jobs
the same way), on the env id and schedule the job names (:data:`DEFAULT_ENV_ID`, the
asynchronous ``DualRetrieval-v1``, unless told otherwise). Each row's ``tamp_time`` is
the env's ``planning_time`` plus the policy's own ``allocation_time`` (module docs of
:mod:`baselines.bench.runner`, "TAMP time"). The
episode itself is played by the one episode loop,
:func:`dual_retrieval_env.episode.play_episode` (re-exported here).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from baselines.bench.instances import Instance
from baselines.policies.registry import policy_label, resolve_policy
from dual_retrieval_env import ASYNC_ENV_ID, ENV_IDS, tgraph
from dual_retrieval_env.env import SCHEDULES
from dual_retrieval_env.episode import EpisodeLog, play_episode

__all__ = [
    "COLUMNS",
    "DEFAULT_ENV_ID",
    "EXTRA_KEYS",
    "HEADERS",
    "LATER_KEYS",
    "ID_KEYS",
    "METRIC_KEYS",
    "PHYSICS_COLUMNS",
    "PHYSICS_KEYS",
    "SCHEDULE_KEYS",
    "EpisodeLog",
    "columns_for",
    "check_env",
    "Job",
    "make_env",
    "play_episode",
    "run_episode",
    "run_job",
]

#: The numeric keys of the env's ``info["metrics"]``, in the paper's order.
METRIC_KEYS: tuple[str, ...] = (
    "turn_takings",
    "turn_taking_rate",
    "relocated",
    "replans",
    "success",
    "planning_time",
    "planning_time_per_task",
    "makespan",
)
#: The keys ``motion="physics"`` adds to ``info["metrics"]``: columns of physics benches only
#: (so a planned bench's CSV keeps its columns).
PHYSICS_KEYS: tuple[str, ...] = ("execution_time", "drops", "displaced", "toppled", "fell", "arm_contacts")
#: Columns the runner adds to every row.
EXTRA_KEYS: tuple[str, ...] = (
    "allocation_time",
    "tamp_time",
    "tamp_time_per_task",
    "success_in_time",
    "timed_out",
    "steps",
    "invalid_actions",
    "motion_failures",
    "nodes_generated",
    "nodes_expanded",
)
#: The schedule's own measures in ``info["metrics"]`` (both schedules report them).
SCHEDULE_KEYS: tuple[str, ...] = ("makespan_lower_bound", "idle_fraction", "conflict_delay")
ID_KEYS: tuple[str, ...] = ("policy", "n_objects", "episode", "seed", "scene")
#: Every CSV column, in order. The schedule's measures come last before ``allocation``, so
#: the columns of a results file written before they existed keep their order (a
#: comparison of the shared columns stays exact: ``benchmarks/compare_episodes.py``).
COLUMNS: tuple[str, ...] = ID_KEYS + METRIC_KEYS + EXTRA_KEYS + SCHEDULE_KEYS + ("allocation",)
#: The columns of a physics bench's CSV: :data:`COLUMNS` with :data:`PHYSICS_KEYS`
#: before ``allocation``.
PHYSICS_COLUMNS: tuple[str, ...] = COLUMNS[:-1] + PHYSICS_KEYS + COLUMNS[-1:]
#: Columns added since the first benches (new measurements). A results directory
#: written before them is still read and reported (without them), not resumed.
LATER_KEYS: tuple[str, ...] = SCHEDULE_KEYS + ("arm_contacts",)
#: Every header an ``episodes.csv`` may have: :data:`COLUMNS` or :data:`PHYSICS_COLUMNS`,
#: each also without any of :data:`LATER_KEYS`' two groups.
HEADERS: tuple[tuple[str, ...], ...] = tuple(
    dict.fromkeys(
        tuple(c for c in cols if c not in drop)
        for cols in (COLUMNS, PHYSICS_COLUMNS)
        for drop in ((), SCHEDULE_KEYS, ("arm_contacts",), LATER_KEYS)
    )
)


def columns_for(motion: str) -> tuple[str, ...]:
    """The CSV columns of a bench in ``motion`` mode (:data:`PHYSICS_COLUMNS` for physics)."""
    return PHYSICS_COLUMNS if motion == "physics" else COLUMNS


#: The env id a bench runs unless told otherwise: asynchronous MMAS.
DEFAULT_ENV_ID = ASYNC_ENV_ID


@dataclass(frozen=True)
class Job:
    """One (policy, instance) episode of a benchmark.

    Attributes:
        policy: The policy spec.
        instance: The shared instance.
        motion: The env's motion mode.
        time_limit: TAMP time limit of the episode (s).
        max_objects: The env's object slots (None: the instance's N).
        env_id: The registered env id (:data:`dual_retrieval_env.ENV_IDS`).
        schedule: ``"sync"`` or ``"async"``; None (the default) becomes the id's own
            schedule, so a job always names the schedule it runs.

    Raises:
        ValueError: For an unregistered env id or an unknown schedule.
    """

    policy: str
    instance: Instance
    motion: str
    time_limit: float
    max_objects: int | None = None
    env_id: str = DEFAULT_ENV_ID
    schedule: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "schedule", resolve_schedule(self.env_id, self.schedule))

    @property
    def key(self) -> tuple[str, int, int]:
        """(policy label, N, episode): the row's identity in ``episodes.csv`` (what ``--resume`` skips)."""
        return policy_label(self.policy), self.instance.n_objects, self.instance.episode


def resolve_schedule(env_id: str, schedule: str | None = None) -> str:
    """The schedule an env id runs: ``schedule`` if given, else the id's default.

    Raises:
        ValueError: If ``env_id`` is not one of :data:`dual_retrieval_env.ENV_IDS` or
            ``schedule`` is neither ``"sync"`` nor ``"async"``; the message names it.
    """
    if env_id not in ENV_IDS:
        raise ValueError(f"unknown env id {env_id!r}; valid: {', '.join(ENV_IDS)}")
    if schedule is not None and schedule not in SCHEDULES:
        raise ValueError(f"unknown schedule {schedule!r}; valid: {', '.join(SCHEDULES)}")
    return schedule or ENV_IDS[env_id]


_ENVS: dict[tuple, Any] = {}
_POLICIES: dict[str, Callable] = {}


def make_env(job: Job, max_objects: int | None = None):
    """The env a job runs on: its id, schedule and motion mode, ``max_objects`` slots."""
    import gymnasium as gym

    max_objects = max_objects or job.max_objects or job.instance.n_objects
    return gym.make(
        job.env_id,
        n_objects=min(job.instance.n_objects, max_objects),
        max_objects=max_objects,
        motion=job.motion,
        schedule=job.schedule,
    )


def check_env(job: Job) -> None:
    """Make (and close) the env of ``job`` once, so that settings it refuses fail before any episode.

    The env checks its own arguments when it is made (no simulator starts before the
    first reset), e.g. a motion mode that does not run a schedule.

    Raises:
        ValueError: The env's own message, naming the argument.
    """
    make_env(job).close()


def run_job(job: Job) -> dict[str, Any]:
    """Run a job on this process's env and policy (created once per process)."""
    max_objects = job.max_objects or job.instance.n_objects
    key = (job.env_id, job.schedule, job.motion, max_objects)
    if key not in _ENVS:
        _ENVS[key] = make_env(job, max_objects)
    if job.policy not in _POLICIES:
        _POLICIES[job.policy] = resolve_policy(job.policy)
    row = run_episode(_ENVS[key], _POLICIES[job.policy], job.instance, job.time_limit)
    return {"policy": policy_label(job.policy), **row}


def run_episode(env, policy: Callable, instance: Instance, time_limit: float = float("inf")) -> dict[str, Any]:
    """Run one episode of ``policy`` on ``instance`` and return its row.

    The episode ends when the env terminates or truncates, when no action is
    unmasked, or when the TAMP time exceeds ``time_limit`` (:func:`play_episode`).
    """
    _cold_start()
    log = play_episode(env, policy, instance.seed, {"scene": instance.scene}, time_limit)
    return _row(
        policy,
        instance,
        log.metrics,
        log.decision_time,
        time_limit,
        log.timed_out,
        log.steps,
        log.invalid,
        log.failures,
    )


def _cold_start() -> None:
    """Empty the T-graph cache so that no policy inherits another's T-graphs.

    Otherwise the policy run first on an instance would pay for building the graphs
    the next ones reuse, and TAMP times would depend on the job order.
    """
    tgraph.clear_caches()


def _row(policy, instance, metrics, allocation_time, time_limit, timed_out, steps, invalid, failures) -> dict[str, Any]:
    stats = getattr(policy, "stats", {}) or {}
    row: dict[str, Any] = {"n_objects": instance.n_objects, "episode": instance.episode, "seed": instance.seed}
    row["scene"] = instance.name
    row.update({k: _number(metrics.get(k, 0)) for k in METRIC_KEYS + SCHEDULE_KEYS})
    row.update({k: _number(metrics[k]) for k in PHYSICS_KEYS if k in metrics})
    tamp = row["planning_time"] + allocation_time
    tasks = row["relocated"]
    row.update(
        allocation_time=allocation_time,
        tamp_time=tamp,
        tamp_time_per_task=tamp / tasks if tasks else 0.0,
        success_in_time=int(bool(row["success"]) and tamp <= time_limit),
        timed_out=int(timed_out),
        steps=steps,
        invalid_actions=invalid,
        motion_failures=failures,
        nodes_generated=int(stats.get("nodes_generated", 0)),
        nodes_expanded=int(stats.get("nodes_expanded", 0)),
        allocation=json.dumps([[int(o), int(r)] for o, r in metrics.get("allocation", [])]),
    )
    return row


def _number(v: Any) -> float | int:
    return int(v) if isinstance(v, (bool, np.bool_)) else v

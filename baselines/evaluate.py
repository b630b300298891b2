"""Benchmark runner: the same instances for every policy, serial or in processes.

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

import json
import multiprocessing
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from baselines.registry import policy_label, resolve_policy
from dual_retrieval_env import tgraph
from dual_retrieval_env.scene import Scene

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
ID_KEYS: tuple[str, ...] = ("policy", "n_objects", "episode", "seed", "scene")
#: Every CSV column, in order.
COLUMNS: tuple[str, ...] = ID_KEYS + METRIC_KEYS + EXTRA_KEYS + ("allocation",)


@dataclass(frozen=True)
class Instance:
    """One benchmark instance: a scene shared by every policy.

    Attributes:
        n_objects: Number of objects N.
        episode: Index of the instance among those with the same N.
        seed: Seed of the env reset and of the policy's generator.
        scene: The scene as its JSON dict.
        name: File name of the scene under ``out/scenes/``.
    """

    n_objects: int
    episode: int
    seed: int
    scene: dict
    name: str


def instance_seed(seed: int, n_objects: int, episode: int) -> int:
    """The seed of instance (N, episode), derived from the benchmark seed."""
    return int(np.random.SeedSequence([seed, n_objects, episode]).generate_state(1)[0])


def sample_instances(n_objects: Iterable[int], episodes: int, seed: int) -> list[Instance]:
    """Sample one scene per (N, episode) with :meth:`Scene.sample`.

    Raises:
        ValueError: If a scene cannot be sampled (e.g. N too large for the shelf).
    """
    out = []
    for n in n_objects:
        for ep in range(episodes):
            s = instance_seed(seed, n, ep)
            scene = Scene.sample(n, np.random.default_rng(s))
            out.append(Instance(n, ep, s, scene.to_dict(), f"n{n:02d}_ep{ep:03d}.json"))
    return out


def load_instances(paths: Sequence[str | Path], seed: int) -> list[Instance]:
    """Instances from scene JSON files (directories are searched for ``*.json``).

    Episodes are numbered per N in file-name order.

    Raises:
        ValueError: If a path does not exist, holds no scene, or a file is not a
            valid scene; the message names the file.
    """
    files: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            files += sorted(p.glob("*.json"))
        elif p.is_file():
            files.append(p)
        else:
            raise ValueError(f"scene path {p} does not exist")
    if not files:
        raise ValueError(f"no scene files in {', '.join(map(str, paths))}")
    scenes = []
    for f in files:
        try:
            scenes.append((f, Scene.load(f)))
        except ValueError as e:
            raise ValueError(f"corrupt scene file {f}: {e}") from None
    counts: dict[int, int] = {}
    out = []
    for _path, scene in scenes:
        n = scene.n_objects
        ep = counts[n] = counts.get(n, -1) + 1
        out.append(Instance(n, ep, instance_seed(seed, n, ep), scene.to_dict(), f"n{n:02d}_ep{ep:03d}.json"))
    return out


def save_instances(instances: Iterable[Instance], directory: str | Path) -> None:
    """Write every instance's scene JSON under ``directory``."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    for inst in instances:
        (directory / inst.name).write_text(json.dumps(inst.scene, indent=2))


# -- episodes ------------------------------------------------------------------------------
@dataclass(frozen=True)
class EpisodeLog:
    """What :func:`play_episode` saw: the env's final metrics and the loop's counts.

    Attributes:
        metrics: ``info["metrics"]`` at the end (or ``env.unwrapped.metrics()``).
        steps: Env steps taken.
        invalid: Steps whose action was invalid.
        failures: Steps whose motion failed.
        decision_time: Wall-clock seconds spent inside the policy.
        timed_out: Whether the episode was cut by the TAMP time limit.
    """

    metrics: dict[str, Any]
    steps: int
    invalid: int
    failures: int
    decision_time: float
    timed_out: bool


def play_episode(
    env, policy: Callable, seed: int, options: dict[str, Any] | None = None, time_limit: float = float("inf")
) -> EpisodeLog:
    """Reset ``policy`` and ``env`` with ``seed`` (and ``options``) and play one episode.

    The episode ends when the env terminates or truncates, when no action is
    unmasked, or when the TAMP time plus the policy's time exceeds ``time_limit``.
    """
    if hasattr(policy, "reset"):
        policy.reset(seed=seed)
    obs, info = env.reset(seed=seed, options=options)
    steps = invalid = failures = 0
    decision_time, timed_out, done = 0.0, False, False
    while not done and np.any(info["action_mask"]):
        start = time.perf_counter()
        action = policy(obs, info)
        decision_time += time.perf_counter() - start
        obs, _, terminated, truncated, info = env.step(action)
        steps += 1
        invalid += bool(info.get("invalid_action"))
        failures += bool(info.get("motion_failed"))
        done = terminated or truncated
        timed_out = not done and info["planning_time"] + decision_time > time_limit
        done = done or timed_out
    metrics = info.get("metrics") or env.unwrapped.metrics()
    return EpisodeLog(metrics, steps, invalid, failures, decision_time, timed_out)


def run_episode(env, policy: Callable, instance: Instance, time_limit: float = float("inf")) -> dict[str, Any]:
    """Run one episode of ``policy`` on ``instance`` and return its row.

    The episode ends when the env terminates or truncates, when no action is
    unmasked, or when the TAMP time exceeds ``time_limit`` (:func:`play_episode`).
    """
    _cold_start()
    log = play_episode(env, policy, instance.seed, {"scene": instance.scene}, time_limit)
    return _row(policy, instance, log.metrics, log.decision_time, time_limit, log.timed_out,
                log.steps, log.invalid, log.failures)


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
    row.update({k: _number(metrics.get(k, 0)) for k in METRIC_KEYS})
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


# -- jobs ------------------------------------------------------------------------------------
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
        _ENVS[key] = gym.make("DualRetrieval-v0", n_objects=min(job.instance.n_objects, max_objects),
                              max_objects=max_objects, motion=job.motion)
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

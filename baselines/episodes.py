"""Benchmark episodes: one (policy, instance) episode and its CSV row.

Each row's ``tamp_time`` is the env's ``planning_time`` plus the policy's own
``allocation_time`` (module docs of :mod:`baselines.evaluate`, "TAMP time"). The
episode itself is played by the one episode loop,
:func:`dual_retrieval_env.episode.play_episode` (re-exported here).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

import numpy as np

from baselines.instances import Instance
from dual_retrieval_env import tgraph
from dual_retrieval_env.episode import EpisodeLog, play_episode

__all__ = [
    "COLUMNS",
    "EXTRA_KEYS",
    "ID_KEYS",
    "METRIC_KEYS",
    "PHYSICS_KEYS",
    "EpisodeLog",
    "play_episode",
    "run_episode",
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
PHYSICS_KEYS: tuple[str, ...] = ("execution_time", "drops", "displaced", "toppled", "fell")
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
    row.update({k: _number(metrics.get(k, 0)) for k in METRIC_KEYS})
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

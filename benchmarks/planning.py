"""Planning speed against N: T-graph build, Search, motion planning, TAMP, and the floor.

Per N, a few scenes are sampled (seeded). On each:

* the T-graph is built cold (``tgraph.clear_caches()`` first);
* Search (:func:`baselines.search_allocation`) runs on the initial scene with an
  empty T-graph cache, so its time includes the T-graphs of the states it visits;
* one env episode of the search policy runs in planned mode. Every
  ``MotionPlanner.plan_task`` call of it is recorded (the motion layer's own
  ``planning_time``, IK and collision query counts from ``Sim.counters``), and the
  episode's ``info["metrics"]["planning_time_per_task"]`` is the TAMP time per task.

The floor: after the episodes, one IK call (``Sim.inverse_kinematics``) and one
collision query (``Sim.contacts_fast`` on the arm, the query ``MotionPlanner.valid``
makes per configuration) are timed alone in a tight loop on the same Sim, and
``overhead = motion time / (IK calls x IK unit + collision queries x collision unit)``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

import dual_retrieval_env  # noqa: F401  (registers the id)
from baselines import make_policy, search_allocation
from benchmarks.common import mean, p95, quiet_stdout, sample_scene
from dual_retrieval_env import tgraph

#: The paper's TAMP time per task for Search (s), Table II.
PAPER_TAMP = {12: 13.4, 16: 16.9, 20: 21.0}


@dataclass
class NResult:
    """Everything measured at one N."""

    n: int
    shelf: Any = None  # a Shelf; None: the default shelf
    scenes: int = 0
    na: str | None = None  # why nothing could be measured
    build: list[float] = field(default_factory=list)
    search: list[float] = field(default_factory=list)
    expanded: list[int] = field(default_factory=list)
    generated: list[int] = field(default_factory=list)
    search_none: int = 0
    motion: list[float] = field(default_factory=list)  # per plan_task call (s)
    motion_failed: int = 0
    rrt: int = 0
    ik: int = 0
    collision: int = 0
    sim_ik: int = 0  # whole-episode Sim.counters (conflict checks included)
    sim_collision: int = 0
    tamp: list[float] = field(default_factory=list)  # planning_time_per_task per episode
    alloc: list[float] = field(default_factory=list)  # policy compute per task per episode
    tasks: int = 0
    episodes: int = 0
    episode_na: str | None = None
    unit_ik: float | None = None
    unit_collision: float | None = None
    checked: list = field(default_factory=list)  # (robot, q) samples of planned trajectories

    @property
    def label(self) -> str:
        """N, with the shelf width when it is not the default shelf."""
        return str(self.n) if self.shelf is None else f"{self.n} ({self.shelf.width:.2f} m shelf)"


def time_build(scene, reps: int = 3) -> float:
    """Median cold T-graph build time of ``scene``."""
    ts = []
    for _ in range(reps):
        tgraph.clear_caches()
        t0 = time.perf_counter()
        tgraph.build(scene)
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def time_search(scene) -> tuple[float, Any, int, int]:
    """Search from the initial scene with a cold T-graph cache."""
    tgraph.clear_caches()
    t0 = time.perf_counter()
    alloc, generated, expanded = search_allocation(scene)
    return time.perf_counter() - t0, alloc, generated, expanded


def run_episode(scene, res: NResult, seed: int) -> Any:
    """One planned-mode episode of the search policy; records into ``res``.

    Returns the env (still open) so the caller can time unit queries on its Sim.
    """
    with quiet_stdout():
        env = gym.make("DualRetrieval-v0", n_objects=scene.n_objects, motion="planned", shelf=scene.shelf)
        obs, info = env.reset(seed=seed, options={"scene": scene})
    planner = env.unwrapped._executor.planner
    sim = planner.sim
    calls: list[Any] = []
    original = planner.plan_task

    def recording(*a, **kw):
        tm = original(*a, **kw)
        calls.append(tm)
        return tm

    planner.plan_task = recording
    c0 = dict(sim.counters)
    policy = make_policy("search")
    policy.reset(seed=seed)
    for _ in range(4 * scene.n_objects + 4):
        obs, _, term, trunc, info = env.step(policy(obs, info))
        if term or trunc:
            break
    planner.plan_task = original
    m = info.get("metrics")
    if m is None:
        res.episode_na = "episode truncated"
        return env
    res.episodes += 1
    res.tasks += m["relocated"]
    res.tamp.append(float(m["planning_time_per_task"]))
    res.alloc.append(policy.stats["allocation_time"] / max(1, m["relocated"]))
    res.checked = [(tm.robot, q) for tm in calls for a in tm.actions for q in a.q[::7]]
    for tm in calls:
        res.motion.append(tm.planning_time)
        res.motion_failed += not tm.ok
        res.rrt += tm.used_rrt
        res.ik += tm.ik_calls
        res.collision += tm.collision_checks
    res.sim_ik += sim.counters["ik"] - c0["ik"]
    res.sim_collision += sim.counters["collision"] - c0["collision"]
    return env


def unit_costs(env, checked=(), loops: int = 300) -> tuple[float, float]:
    """(s per IK call, s per collision query) on ``env``'s Sim, measured alone.

    IK: one ``calculateInverseKinematics`` call towards the side-grasp pose of each
    object of the episode's scene (approach from robot 0's base, so some targets are
    out of reach, as in planning), from the first ``Panda.ik_seeds`` seed, alternating
    the null-space and the plain variant as ``Panda.ik`` does. Collision: the arm is
    moved outside the timer through configurations of the episode's planned
    trajectories (``checked``: (robot, q) pairs; a few IK seeds if empty), with the
    broadphase focused on that arm as ``MotionPlanner.valid`` focuses it; only
    ``contacts_fast`` (the query ``MotionPlanner.valid`` makes per configuration)
    is timed.
    """
    from dual_retrieval_env.motion import MARGIN, SELF_SKIP
    from dual_retrieval_env.motion import robots as rb

    ex = env.unwrapped._executor
    sim, arm, scene = ex.sim, ex.robots[0], env.unwrapped.scene
    arm.reset()
    targets = []
    for o in scene.objects:
        d = np.array([o.x, o.y]) - arm.base[:2]
        pos, quat = arm.grasp_pose(o, d / np.linalg.norm(d))
        targets.append((pos, quat, arm.ik_seeds(pos, quat)[0]))
    lo, hi = arm._lo_all, arm._hi_all
    fingers = sim.get_joints(arm.body, rb.FINGER_JOINTS)
    t_ik = 0.0
    for k in range(loops):
        pos, quat, seed_q = targets[k % len(targets)]
        arm.set_q(seed_q)
        rest = np.concatenate([seed_q, fingers]) if k % 2 else None
        t0 = time.perf_counter()
        sim.inverse_kinematics(arm.body, rb.EE_LINK, pos, quat, lo, hi, hi - lo, rest)
        t_ik += time.perf_counter() - t0
    arm.reset()
    qs = list(checked) or [(0, arm.standby_q)] + [(0, t[2]) for t in targets[:4]]
    step = max(1, len(qs) // (loops * 3))
    qs = qs[::step][: loops * 3]
    t_col = 0.0
    for k in range(loops * 3):
        r, q = qs[k % len(qs)]
        ex.robots[r].set_q(q)
        sim.focus_collisions([ex.robots[r].body], SELF_SKIP)
        t0 = time.perf_counter()
        sim.contacts_fast([ex.robots[r].body], margin=MARGIN)
        t_col += time.perf_counter() - t0
    sim.unfocus_collisions()
    for a in ex.robots:
        a.reset()
    return t_ik / loops, t_col / (loops * 3)


def bench_n(n: int, n_scenes: int, n_episodes: int, seed: int = 0, log=print, shelf=None) -> NResult:
    """All planning measurements at one N (in ``shelf``, a Shelf; None: the default shelf)."""
    res = NResult(n, shelf)
    scenes = []
    for k in range(n_scenes):
        scene, reason = sample_scene(n, seed + k, tries=1 if k else 2, shelf=shelf)
        if scene is None:
            if not scenes:
                res.na = f"Scene.sample failed: {reason}"
                return res
            continue
        scenes.append(scene)
    res.scenes = len(scenes)
    for scene in scenes:
        res.build.append(time_build(scene))
        t, alloc, generated, expanded = time_search(scene)
        res.search.append(t)
        res.generated.append(generated)
        res.expanded.append(expanded)
        res.search_none += alloc is None
    log(f"  N={res.label}: T-graph and Search done on {len(scenes)} scenes")
    env = None
    for k, scene in enumerate(scenes[:n_episodes]):
        if env is not None:
            env.close()
        t0 = time.perf_counter()
        env = run_episode(scene, res, seed + k)
        log(
            f"  N={res.label}: planned episode {k + 1}/{min(n_episodes, len(scenes))} in {time.perf_counter() - t0:.1f} s"
        )
    if env is not None:
        res.unit_ik, res.unit_collision = unit_costs(env, res.checked)
        env.close()
    return res


def speed_table(results: list[NResult]) -> tuple[list[str], list[list[Any]]]:
    """Header and rows of the planning-speed table."""
    from benchmarks.common import NA, fmt, ms

    header = [
        "N",
        "scenes",
        "T-graph build (ms)",
        "Search (ms)",
        "nodes expanded (mean / max)",
        "motion / task call (s, mean)",
        "motion (s, p95)",
        "RRT calls",
        "TAMP / task (s)",
        "+ Search / task (s)",
        "paper TAMP / task (s)",
        "paper / ours",
    ]
    rows = []
    for r in results:
        if r.na:
            rows.append([r.label, "0 (see note)"] + [NA] * 10)
            continue
        tamp = mean(r.tamp)
        paper = PAPER_TAMP.get(r.n) if r.shelf is None else None  # the paper's shelf only
        ratio = f"{paper / tamp:.0f}x" if paper and tamp else NA
        rows.append(
            [
                r.label,
                str(r.scenes),
                ms(mean(r.build)),
                ms(mean(r.search)),
                f"{fmt(mean(r.expanded))} / {max(r.expanded):,}"
                + (f" ({r.search_none} no goal)" if r.search_none else ""),
                fmt(mean(r.motion)),
                fmt(p95(r.motion)),
                f"{r.rrt}/{len(r.motion)}",
                fmt(tamp) if tamp is not None else (r.episode_na or NA),
                fmt(mean(r.alloc)),
                fmt(paper) if paper else NA,
                ratio,
            ]
        )
    return header, rows


def notes(results: list[NResult]) -> list[str]:
    """One line per N that could not be (fully) measured."""
    out = [f"- N = {r.label}: n/a -- {r.na}" for r in results if r.na]
    out += [f"- N = {r.label}: {r.episode_na}" for r in results if not r.na and r.episode_na]
    return out


def floor_table(results: list[NResult]) -> tuple[list[str], list[list[Any]]]:
    """Header and rows of the floor table (query counts, unit costs, overhead)."""
    from benchmarks.common import NA, fmt, us

    header = [
        "N",
        "plan_task calls (failed)",
        "motion time (s)",
        "IK calls",
        "collision queries",
        "IK unit (us)",
        "collision unit (us)",
        "floor (s)",
        "overhead (x)",
        "episode Sim.counters ik / collision",
    ]
    rows = []
    for r in results:
        if r.na or not r.motion:
            rows.append([r.label] + [NA] * 9)
            continue
        total = float(np.sum(r.motion))
        floor = r.ik * r.unit_ik + r.collision * r.unit_collision
        rows.append(
            [
                r.label,
                f"{len(r.motion)} ({r.motion_failed})",
                fmt(total),
                r.ik,
                r.collision,
                us(r.unit_ik),
                us(r.unit_collision),
                fmt(floor),
                fmt(total / floor) if floor else NA,
                f"{r.sim_ik:,} / {r.sim_collision:,}",
            ]
        )
    return header, rows

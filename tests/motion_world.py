"""A Sim with the scene's arms and a motion planner on it, shared by the motion tests."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from dual_retrieval_env.motion import MotionPlanner
from dual_retrieval_env.motion import robots as R
from dual_retrieval_env.sim.client import Sim
from dual_retrieval_env.world.scene import DEFAULT_ROBOTS, Scene, SceneObject, Shelf

#: Four cylinders in the default shelf, reachable from the front: the scene of the
#: motion fast-path and certificate tests.
CLUTTER = (
    SceneObject(-0.2, 0.30, 0.03, 0.22),
    SceneObject(0.25, 0.25, 0.035, 0.22),
    SceneObject(0.05, 0.10, 0.03, 0.21),
    SceneObject(-0.05, 0.35, 0.03, 0.20),
)
CLUTTER_SCENE = Scene(Shelf(), DEFAULT_ROBOTS, CLUTTER, 1)


def motion_world(scene: Scene) -> Iterator[tuple]:
    """Yield ``(sim, arms, planner, scene)``, the planner reset with ``scene``; close the
    Sim after (the body of a module-scoped fixture: ``yield from motion_world(scene)``)."""
    sim = Sim(scene.shelf)
    arms = [R.Panda(sim, r, scene.robots[r]) for r in range(scene.num_robots)]
    planner = MotionPlanner(sim, arms)
    planner.reset(scene)
    try:
        yield sim, arms, planner, scene
    finally:
        sim.close()


def planned_pick(world, seed):
    """(sim, arm 0, planner, scene, the task motion of object 0, rng), the world prepared for another task."""
    sim, arms, planner, scene = world
    planner.reset(scene)
    tm = planner.plan_task(scene, 0, 0)
    assert tm.ok, tm.reason
    planner._prepare(scene)
    return sim, arms[0], planner, scene, tm, np.random.default_rng(seed)


def random_segments(planner, arm, pick_q, rng, count):
    """Random joint segments (q0, q1, dense samples) around a planned pick, many through the shelf."""
    for _ in range(count):
        a = np.clip(pick_q[rng.integers(len(pick_q))] + rng.normal(0, 0.2, 7), arm.lower, arm.upper)
        b = np.clip(pick_q[rng.integers(len(pick_q))] + rng.normal(0, 0.2, 7), arm.lower, arm.upper)
        yield a, b, planner.densify(a, b)

"""A Sim with the scene's arms and a motion planner on it, shared by the motion tests."""

from __future__ import annotations

from collections.abc import Iterator

from dual_retrieval_env import robots as R
from dual_retrieval_env.motion import MotionPlanner
from dual_retrieval_env.scene import Scene
from dual_retrieval_env.sim import Sim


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

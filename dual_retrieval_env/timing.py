"""The distance-based time model of ``motion="tgraph"`` (pure, no simulator).

In the geometry-only mode no arm moves, so each action's duration comes from the
end-effector's path length at a constant Cartesian speed, plus a fixed grasp or
release time (by default the motion layer's gripper time for any radius up to
0.034 m: the finger travel ``timeparam.GRASP_CLEARANCE`` over the Franka Hand's
finger speed ``timeparam.FINGER_SPEED``, 0.12 s):

* ``pick``: standby point -> entry point of the access path -> along the T-graph
  access path through vacated spots -> the object; plus ``grasp_time``.
* ``standby`` after a pick: the same path back (the object is carried out).
* ``place``: standby point -> the robot's next place slot; plus ``grasp_time``.
* ``standby`` after a place: the slot back to the standby point.

The standby point and the place slots are the motion layer's own
(:mod:`dual_retrieval_env.places`). ``ee_speed`` is calibrated so that the model's
mean task duration matches the planned joint trajectories' at ``speed=1`` (see
``benchmarks/calibrate_time_model.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dual_retrieval_env import places, tgraph
from dual_retrieval_env.scene import Scene
from dual_retrieval_env.timeparam import DEFAULT_GRIPPER_TIME


@dataclass(frozen=True)
class TimeModel:
    """Parameters of the distance-based time model.

    Attributes:
        ee_speed: Mean end-effector speed at ``speed=1`` (m/s), calibrated against
            the planned trajectories (see the module docs).
        grasp_time: Time to close or open the gripper (s), from the same gripper
            constants as the motion layer (:mod:`dual_retrieval_env.timeparam`).
    """

    ee_speed: float = 0.6
    grasp_time: float = DEFAULT_GRIPPER_TIME

    def standby_point(self, scene: Scene, robot: int) -> np.ndarray:
        """End-effector position of the robot at standby (the motion layer's)."""
        return places.standby_point(scene, robot)

    def slot_point(self, scene: Scene, robot: int, k: int, obj: int) -> np.ndarray:
        """End-effector position when ``obj`` stands in place slot ``k`` of the robot."""
        x, y = places.slot_positions(scene, robot)[k % places.N_SLOTS]
        z = places.SLOT_TOP_Z + float(tgraph.DEFAULT_GEOMETRY.grasp_height(scene.heights[obj]))
        return np.array([x, y, z])

    def task_durations(self, scene: Scene, obj: int, robot: int, slot: int, speed: float) -> tuple[float, ...]:
        """Durations (pick, standby, place, standby) of task (obj, robot) in seconds."""
        path = tgraph.access_path(scene, robot, obj)
        if path is None:
            raise ValueError(f"object {obj} is not accessible to robot {robot}")
        z = float(tgraph.DEFAULT_GEOMETRY.grasp_height(scene.heights[obj]))
        pts = np.column_stack([path, np.full(len(path), z)])
        standby = self.standby_point(scene, robot)
        reach = np.linalg.norm(pts[0] - standby) + np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()
        out = np.linalg.norm(self.slot_point(scene, robot, slot, obj) - standby)
        v = self.ee_speed * speed
        return (reach / v + self.grasp_time, reach / v, out / v + self.grasp_time, out / v)

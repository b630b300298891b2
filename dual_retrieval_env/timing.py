"""The distance-based time model of ``motion="tgraph"`` (pure, no simulator).

In the geometry-only mode no arm moves, so each action's duration comes from the
end-effector's path length at a constant Cartesian speed, plus a fixed grasp or
release time:

* ``pick``: standby point -> entry point of the access path -> along the T-graph
  access path through vacated spots -> the object; plus ``grasp_time``.
* ``standby`` after a pick: the same path back (the object is carried out).
* ``place``: standby point -> the robot's next place slot; plus ``grasp_time``.
* ``standby`` after a place: the slot back to the standby point.

The standby point and the place slots are nominal end-effector positions on each
robot's own side, outside the opening; ``ee_speed`` was chosen so the model's task
durations are of the same order as the planned joint trajectories at ``speed=1``
(see the README's time-model note).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dual_retrieval_env import tgraph
from dual_retrieval_env.scene import Scene


@dataclass(frozen=True)
class TimeModel:
    """Parameters of the distance-based time model.

    Attributes:
        ee_speed: Mean end-effector speed at ``speed=1`` (m/s).
        grasp_time: Time to close or open the gripper (s).
        standby_back: The standby point lies this far in front of the opening (m).
        standby_z: Height of the standby point (m).
        slot_side: Lateral distance of the place area from the robot's base (m).
        slot_pitch: Spacing of the place slots (m).
    """

    ee_speed: float = 0.5
    grasp_time: float = 0.5
    standby_back: float = 0.15
    standby_z: float = 0.35
    slot_side: float = 0.40
    slot_pitch: float = 0.10

    def standby_point(self, scene: Scene, robot: int) -> np.ndarray:
        """Nominal end-effector position of the robot at standby."""
        x, _ = scene.robots[robot]
        return np.array([x, -self.standby_back, self.standby_z])

    def slot_point(self, scene: Scene, robot: int, k: int) -> np.ndarray:
        """Nominal end-effector position over place slot ``k`` of the robot."""
        x, y = scene.robots[robot]
        side = -1.0 if x < 0 or (x == 0 and robot == 0) else 1.0
        row, col = divmod(k % 12, 3)
        return np.array([x + side * (self.slot_side + col * self.slot_pitch), y + row * self.slot_pitch, 0.15])

    def task_durations(self, scene: Scene, obj: int, robot: int, slot: int, speed: float) -> tuple[float, ...]:
        """Durations (pick, standby, place, standby) of task (obj, robot) in seconds."""
        path = tgraph.access_path(scene, robot, obj)
        if path is None:
            raise ValueError(f"object {obj} is not accessible to robot {robot}")
        z = float(tgraph.DEFAULT_GEOMETRY.grasp_height(scene.heights[obj]))
        pts = np.column_stack([path, np.full(len(path), z)])
        standby = self.standby_point(scene, robot)
        reach = np.linalg.norm(pts[0] - standby) + np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()
        out = np.linalg.norm(self.slot_point(scene, robot, slot) - standby)
        v = self.ee_speed * speed
        return (reach / v + self.grasp_time, reach / v, out / v + self.grasp_time, out / v)

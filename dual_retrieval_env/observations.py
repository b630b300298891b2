"""The env's fixed-shape observation: space and encoding (pure numpy).

Every entry is a float32 ``Box`` so stable-baselines3's ``MultiInputPolicy`` takes
it as is. Shapes depend only on ``max_objects`` (M) and ``num_robots`` (R); slots
beyond the scene's objects are zero with ``valid = 0``. The features are what the
planners use: geometry, the T-graph's access and relocation plans, who acted
last, and where the end-effectors are.
"""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import numpy as np

from dual_retrieval_env.world.scene import Scene

#: Bound on any coordinate in the observation (m); the shelf is ~1 m wide.
_COORD = 5.0


def space(max_objects: int, num_robots: int) -> gym.spaces.Dict:
    """The observation space for M = ``max_objects`` and R = ``num_robots``."""
    m, r = max_objects, num_robots

    def unit(*shape):
        return gym.spaces.Box(0.0, 1.0, shape, np.float32)

    return gym.spaces.Dict(
        {
            "positions": gym.spaces.Box(-_COORD, _COORD, (m, 2), np.float32),
            "radii": gym.spaces.Box(0.0, _COORD, (m,), np.float32),
            "heights": gym.spaces.Box(0.0, _COORD, (m,), np.float32),
            "in_shelf": unit(m),
            "target": unit(m),
            "valid": unit(m),
            "access": unit(r, m),
            "plan_next": unit(r, m),
            "plan_member": unit(r, m),
            "plan_length": gym.spaces.Box(0.0, float(m), (r,), np.float32),
            "last_robot": unit(r),
            "ee_positions": gym.spaces.Box(-_COORD, _COORD, (r, 3), np.float32),
            "failed": unit(r, m),
        }
    )


def encode(
    scene: Scene,
    max_objects: int,
    plans: Sequence[Sequence[int]],
    access: Sequence[set[int]],
    last_robot: int,
    ee_positions: np.ndarray,
) -> dict[str, np.ndarray]:
    """The observation of ``scene`` with the given plans and access sets."""
    n, m, r = scene.n_objects, max_objects, scene.num_robots
    f32 = np.float32

    def pad(v: np.ndarray, shape) -> np.ndarray:
        out = np.zeros(shape, f32)
        out[: len(v)] = v
        return out

    obs = {
        "positions": pad(scene.positions, (m, 2)),
        "radii": pad(scene.radii, (m,)),
        "heights": pad(scene.heights, (m,)),
        "in_shelf": pad(scene.present_mask.astype(f32), (m,)),
        "target": np.zeros(m, f32),
        "valid": pad(np.ones(n, f32), (m,)),
        "access": np.zeros((r, m), f32),
        "plan_next": np.zeros((r, m), f32),
        "plan_member": np.zeros((r, m), f32),
        "plan_length": np.array([len(p) for p in plans], f32),
        "last_robot": np.zeros(r, f32),
        "ee_positions": np.clip(np.asarray(ee_positions, f32), -_COORD, _COORD),
        "failed": np.zeros((r, m), f32),
    }
    obs["target"][scene.target] = 1.0
    for k in range(r):
        obs["access"][k, list(access[k])] = 1.0
        if plans[k]:
            obs["plan_next"][k, plans[k][0]] = 1.0
            obs["plan_member"][k, list(plans[k])] = 1.0
    if last_robot >= 0:
        obs["last_robot"][last_robot] = 1.0
    for k, o in scene.failed:
        obs["failed"][k, o] = 1.0
    return obs

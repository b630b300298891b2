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

from dual_retrieval_env.world.memo import scene_cache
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
    m, r = max_objects, scene.num_robots
    f32 = np.float32
    # What only the objects fix is built once per geometry and copied (every state of an
    # episode shares it), so an observation never shares memory with another.
    obs = {k: v.copy() for k, v in _geometry_block(scene.base, m).items()}
    access_, plan_next, plan_member, failed = (np.zeros((r, m), f32) for _ in range(4))
    # Element by element: numpy's fancy indexing costs more than these few writes.
    in_shelf = obs["in_shelf"]
    for o in scene.removed:
        in_shelf[o] = 0.0
    for k in range(r):
        for o in access[k]:
            access_[k, o] = 1.0
        if plans[k]:
            plan_next[k, plans[k][0]] = 1.0
            for o in plans[k]:
                plan_member[k, o] = 1.0
    for k, o in scene.failed:
        failed[k, o] = 1.0
    last = np.zeros(r, f32)
    if last_robot >= 0:
        last[last_robot] = 1.0
    obs.update(
        access=access_,
        plan_next=plan_next,
        plan_member=plan_member,
        plan_length=np.array([len(p) for p in plans], f32),
        last_robot=last,
        # Clipped before the cast: a far-off robot base would overflow float32 first.
        ee_positions=np.minimum(np.maximum(np.asarray(ee_positions, float), -_COORD), _COORD).astype(f32),
        failed=failed,
    )
    return obs  # in the order of the geometry block, then of these entries


@scene_cache(maxsize=256)
def _geometry_block(base: Scene, max_objects: int) -> dict[str, np.ndarray]:
    """The entries a scene's geometry fixes, padded to ``max_objects`` (every object in the shelf)."""
    n, m, f32 = base.n_objects, max_objects, np.float32

    def pad(v: np.ndarray, shape) -> np.ndarray:
        out = np.zeros(shape, f32)
        out[: len(v)] = v
        return out

    block = {
        "positions": pad(base.positions, (m, 2)),
        "radii": pad(base.radii, (m,)),
        "heights": pad(base.heights, (m,)),
        "in_shelf": pad(np.ones(n, f32), (m,)),
        "target": np.zeros(m, f32),
        "valid": pad(np.ones(n, f32), (m,)),
    }
    block["target"][base.target] = 1.0
    for v in block.values():
        v.flags.writeable = False  # shared through the cache
    return block

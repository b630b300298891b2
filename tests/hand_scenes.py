"""Hand-built scenes and a contract stand-in shared by the policy tests.

The scenes follow the paper's Fig. 3; ``contract`` builds (obs, info) as
DualRetrieval-v0 would from a Scene and the T-graph, so policies can be tested
without the env; ``play`` runs a policy against it.
"""

from __future__ import annotations

import itertools

import numpy as np

from dual_retrieval_env import tgraph
from dual_retrieval_env.world.pairs import ActionCodec
from dual_retrieval_env.world.scene import DEFAULT_ROBOTS, Scene, SceneObject, Shelf

TALL = 0.22  # taller than the hand's lowest point (blocks the hand corridor), and high enough
# to be grasped anywhere in the shelf (the capability map: low grasps fail near the bases)
R = 0.03


def hand_scene(objects: list[tuple[float, float]], target: int = 0) -> Scene:
    """A scene of tall cylinders of radius 3 cm at the given (x, y) positions."""
    return Scene(Shelf(), DEFAULT_ROBOTS, tuple(SceneObject(x, y, R, TALL) for x, y in objects), target)


def fig3a() -> Scene:
    """Paper Fig. 3a: O_R = (o1, o3, ot) in a column both robots reach.

    Index 0 is the target at the back, 1 (o1) in front, 2 (o3) between them; four
    tall flankers close the column's sides.
    """
    return hand_scene([(0, 0.42), (0, 0.10), (0, 0.26), (-0.17, 0.30), (0.17, 0.30), (-0.17, 0.46), (0.17, 0.46)])


def fig3b() -> Scene:
    """Paper Fig. 3b: robot 0 (r1) cannot reach the target (beyond its reach).

    In the paper r1 cannot reach o3 (index 2) either; our arm can, from 40 deg off +y,
    once o1 is gone.

    The column sits on the right; o2/o5 (indices 3, 4) occlude it from the left.
    """
    return hand_scene([(0.40, 0.42), (0.40, 0.12), (0.40, 0.27), (0.22, 0.30), (0.22, 0.44)])


def contract(scene: Scene, last_robot: int = -1, ee: np.ndarray | None = None, max_objects: int | None = None):
    """(obs, info) as DualRetrieval-v0 would give them, built from Scene + tgraph."""
    m = max_objects or scene.n_objects
    nr = scene.num_robots
    access = [tgraph.accessible(scene, r) if scene.target_present else set() for r in range(nr)]
    mask = np.zeros(m * nr, dtype=bool)
    for r, acc in enumerate(access):
        mask[[r * m + o for o in acc]] = True
    if ee is None:  # end-effectors at standby in front of their own side of the opening
        ee = np.array([[x, -0.15, 0.30] for x, _ in scene.robots])
    last = np.zeros(nr, dtype=np.float32)
    if last_robot >= 0:
        last[last_robot] = 1
    obs = {"ee_positions": np.asarray(ee, dtype=np.float32), "last_robot": last}
    info = {"action_mask": mask, "scene": scene, "plans": tgraph.plans(scene), "last_robot": last_robot}
    return obs, info


def play(policy, scene: Scene, fail: set[tuple[int, int]] = frozenset(), seed: int | None = 0) -> list[tuple[int, int]]:
    """Run a policy against the contract helper; ``fail`` pairs fail once in motion."""
    policy.reset(seed=seed)
    tasks, last, fail = [], -1, set(fail)
    for _ in range(4 * scene.n_objects):
        if not scene.target_present:
            break
        obs, info = contract(scene, last)
        a = policy(obs, info)
        assert info["action_mask"][a], "policy returned a masked action"
        robot, obj = ActionCodec(scene.n_objects, scene.num_robots).pair(a)
        if (robot, obj) in fail:
            fail.discard((robot, obj))
            scene = scene.with_failed(robot, obj)
            continue
        tasks.append((obj, robot))
        scene, last = scene.after_relocation(obj), robot  # as the env does
    assert not scene.target_present
    return tasks


def chain(scene: Scene, root: int) -> list[int]:
    """The object sequence of the subtree of initial robot ``root``."""
    seq = []
    while scene.target_present:
        plan = tgraph.relocation_plan(scene, root)
        if not plan:
            return []
        seq.append(plan[0])
        scene = scene.after_relocation(plan[0])
    return seq


def brute_force_scenes():
    scenes = [fig3a(), fig3b()]
    for n, seed in itertools.product((8, 12, 16), range(4)):
        scenes.append(Scene.sample(n, np.random.default_rng(seed)))
    return scenes

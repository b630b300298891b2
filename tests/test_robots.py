"""Tests of the Panda wrapper: horizontal side-grasp IK, attach, standby, slots."""

import numpy as np
import pytest

from dual_retrieval_env.motion import robots as R
from dual_retrieval_env.sim.client import Sim
from dual_retrieval_env.world.scene import DEFAULT_ROBOTS, Scene, SceneObject, Shelf

ROBOTS = DEFAULT_ROBOTS  # the default layout (its capability map ships)


@pytest.fixture(scope="module")
def world():
    scene = Scene(Shelf(), ROBOTS, (SceneObject(0.0, 0.3, 0.03, 0.2),), 0)
    sim = Sim()
    sim.set_scene(scene)
    arms = R.make_robots(sim, scene)
    yield sim, arms, scene
    sim.close()


def test_ik_reaches_sampled_side_grasps(world):
    sim, arms, _ = world
    arm = arms[0]
    rng = np.random.default_rng(0)
    solved = 0
    for _ in range(25):
        o = SceneObject(rng.uniform(-0.4, 0.0), rng.uniform(0.05, 0.35), 0.03, rng.uniform(0.18, 0.25))
        pos, quat = arm.grasp_pose(o, (o.x - arm.base[0], o.y - arm.base[1]))
        q = arm.ik(pos, quat)
        if q is None:
            continue
        solved += 1
        assert np.all(q >= arm.lower) and np.all(q <= arm.upper)
        arm.set_q(q)
        p, o_q = arm.ee_pose()
        assert np.linalg.norm(p - pos) < 5e-3
        m = Sim.matrix_from_quat(o_q)
        assert abs(m[2, 2]) < 0.03  # approach axis horizontal
        assert abs(m[2, 1]) < 0.03  # finger axis horizontal
    assert solved >= 22  # this region is inside the measured reach


def test_ik_rejects_unreachable_pose(world):
    _, arms, _ = world
    assert arms[0].ik((0.0, 1.8, 0.2), R.side_grasp_quat((0, 1))) is None


def test_grasp_height_rule():
    assert R.grasp_height(0.20) == pytest.approx(0.175)
    assert R.grasp_height(0.04) == pytest.approx(0.02)  # never below half the height


def test_attached_object_follows_hand(world):
    sim, arms, scene = world
    arm = arms[0]
    body = sim.object_body(0)
    try:
        arm.set_q(arm.standby_q)
        arm.attach(body, drop=0.075)
        hand = arm.ee_position()
        np.testing.assert_allclose(sim.get_pose(body)[0], hand - [0, 0, 0.075], atol=2e-3)
        q = arm.standby_q.copy()
        q[0] += 0.3
        arm.set_q(q)
        pos, quat = sim.get_pose(body)
        np.testing.assert_allclose(pos, arm.ee_position() - [0, 0, 0.075], atol=2e-3)
        assert Sim.matrix_from_quat(quat)[2, 2] == pytest.approx(1.0, abs=1e-3)  # upright
        arm.release()
        arm.set_q(arm.standby_q)
        np.testing.assert_allclose(sim.get_pose(body)[0], pos, atol=1e-9)  # stays put
    finally:
        arm.reset()
        sim.set_scene(scene)


def test_standby_and_slots_are_outside_the_shelf(world):
    sim, arms, scene = world
    for arm in arms:
        arm.set_q(arm.standby_q)
        assert arm.ee_position()[1] < -0.04 + 1e-3
        slots = R.slot_positions(scene, arm.index)
        assert len(slots) == R.N_SLOTS
        assert np.all((slots[:, 1] < 0) | (np.abs(slots[:, 0]) > scene.shelf.width / 2 + 0.05))
        assert np.all(np.sign(slots[:, 0]) == np.sign(arm.base[0]))  # own side
        assert not [c for c in sim.contacts(arm.body) if c[1] != arm.body]


def test_ik_is_deterministic(world):
    _, arms, _ = world
    pos, quat = arms[1].grasp_pose(SceneObject(0.15, 0.25, 0.03, 0.2), (-0.15, 0.6))
    q1 = arms[1].ik(pos, quat)
    arms[1].set_q(arms[1].upper * 0.3)
    q2 = arms[1].ik(pos, quat)
    assert q1 is not None and np.array_equal(q1, q2)

"""The numpy Panda kinematics against pybullet's, and the forearm footprint it gives the T-graph."""

from __future__ import annotations

import numpy as np
import pytest

from dual_retrieval_env.arm import capability, footprint, kinematics
from dual_retrieval_env.motion.robots import Panda
from dual_retrieval_env.sim.client import Sim
from dual_retrieval_env.tgraph import corridor, entry_fan
from dual_retrieval_env.world.scene import DEFAULT_ROBOTS, Scene, SceneObject, Shelf


@pytest.fixture(scope="module")
def arm():
    sim = Sim()
    yield Panda(sim, 0, (0.3, -0.4))
    sim.close()


def test_link_frames_match_pybullet_on_random_configurations(arm):
    rng = np.random.default_rng(0)
    for q in rng.uniform(arm.lower, arm.upper, size=(25, 7)):
        arm.set_q(q)
        frames = kinematics.link_frames(q)
        for link in range(7):
            pos, quat = arm.sim.link_pose(arm.body, link)
            assert np.allclose(kinematics.BASE_ROTATION @ frames[link, :3, 3] + arm.base, pos, atol=1e-6)
            rot = np.asarray(arm.sim._p.getMatrixFromQuaternion(quat)).reshape(3, 3)
            assert np.allclose(kinematics.BASE_ROTATION @ frames[link, :3, :3], rot, atol=1e-6)


def test_link_points_lie_on_each_links_collision_hull(arm):
    # Every sample is a mesh vertex: inside the link's pybullet AABB at that pose.
    q = np.array([0.3, -0.5, 0.2, -2.0, 0.1, 2.2, 0.7])
    arm.set_q(q)
    pts = kinematics.link_points(q) @ kinematics.BASE_ROTATION.T + arm.base
    per = kinematics.POINTS_PER_LINK
    for n, link in enumerate(kinematics.FOOTPRINT_LINKS):
        lo, hi = (np.asarray(v) for v in arm.sim._p.getAABB(arm.body, link))
        chunk = pts[n * per : (n + 1) * per]
        assert (chunk >= lo - 1e-3).all() and (chunk <= hi + 1e-3).all()
        assert np.ptp(chunk, axis=0).max() > 0.05  # spread over the link, not one corner


def test_arm_points_follow_the_maps_posture_and_turn_with_the_yaw():
    s = Scene(Shelf(), DEFAULT_ROBOTS, (SceneObject(0.0, 0.3, 0.03, 0.2),), 0)
    cmap = capability.for_robot(s, 0)
    dx, y, z = 0.3, 0.30, 0.19
    at_cell = footprint.arm_points(cmap, dx, y, z, 20.0)
    assert not np.isnan(at_cell).any()
    assert at_cell[:, 2].min() < -0.10  # the wrist hangs below the grasp axis (module docs)
    # 3 deg off the cell's yaw: the same posture, turned 3 deg about the grasp point.
    off = footprint.arm_points(cmap, dx, y, z, 23.0)
    a = np.deg2rad(-3.0)
    turned = at_cell[:, :2] @ np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]])
    assert np.allclose(off[:, :2], turned, atol=1e-9)
    assert np.isnan(footprint.arm_points(cmap, dx, y, z, 175.0)).all()  # off the yaw grid


def test_grasp_hits_find_an_object_under_the_forearm_and_not_one_beside_it():
    base = Scene(Shelf(), DEFAULT_ROBOTS, (SceneObject(0.0, 0.3, 0.03, 0.2),), 0)
    cmap = capability.for_robot(base, 0)
    g = corridor.DEFAULT_GEOMETRY
    z = float(g.grasp_height(0.2))
    bx = base.robots[0][0]
    rel = footprint.arm_points(cmap, 0.0 - bx, 0.3, z, 0.0)
    low = rel[rel[:, 2] < 0.2 - z - 0.01]  # samples below a 0.2 m object's top
    spot = low[np.argmin(low[:, 2])][:2] + (0.0, 0.3)  # under the lowest sample
    clear = (0.45, 0.05)  # far from every sample
    for where, expected in ((spot, True), (clear, False)):
        objs = (SceneObject(0.0, 0.3, 0.03, 0.2), SceneObject(float(where[0]), float(where[1]), 0.025, 0.2))
        s = Scene(Shelf(), DEFAULT_ROBOTS, objs, 0)
        hits = entry_fan.grasp_hits(s, 0, np.array([0]), np.array([0.0]), g)
        assert bool(hits[0, 1]) is expected
        assert not hits[0, 0]  # never its own obstacle

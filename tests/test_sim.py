"""Tests of the pybullet wrapper: isolation, lifecycle, scene sync, rendering."""

import numpy as np
import pytest

from dual_retrieval_env.sim.bullet import open_connections
from dual_retrieval_env.sim.client import Sim
from dual_retrieval_env.world.scene import DEFAULT_ROBOTS, Scene, SceneObject, Shelf

ROBOTS = DEFAULT_ROBOTS  # the default layout (its capability map ships)


def _scene(objs, target=0):
    return Scene(Shelf(), ROBOTS, tuple(SceneObject(*o) for o in objs), target)


def test_close_twice_and_closed_sim_raises():
    sim = Sim()
    assert sim.is_open
    sim.close()
    sim.close()
    assert not sim.is_open
    with pytest.raises(RuntimeError):
        sim.set_scene(_scene([(0.0, 0.2, 0.03, 0.2)]))


def test_create_close_cycles_leave_no_connection_open():
    before = set(open_connections())
    ids = []
    for _ in range(15):
        sim = Sim(Shelf())
        ids.append(sim.client_id)
        assert sim.client_id in open_connections()
        sim.close()
    assert set(open_connections()) == before
    # garbage-collected Sims close themselves as well
    for _ in range(5):
        Sim()
    import gc

    gc.collect()
    assert set(open_connections()) == before


def test_two_sims_do_not_disturb_each_other():
    a, b = Sim(), Sim()
    try:
        a.set_scene(_scene([(0.1, 0.2, 0.03, 0.2), (-0.2, 0.3, 0.03, 0.15)]))
        b.set_scene(_scene([(-0.3, 0.1, 0.035, 0.18)]))
        assert a.client_id != b.client_id
        pa, _ = a.get_pose(a.object_body(0))
        pb, _ = b.get_pose(b.object_body(0))
        np.testing.assert_allclose(pa, [0.1, 0.2, 0.1], atol=1e-9)
        np.testing.assert_allclose(pb, [-0.3, 0.1, 0.09], atol=1e-9)
        assert a.object_body(1) is not None and b.object_body(1) is None
        b.close()
        pa2, _ = a.get_pose(a.object_body(0))  # a still works after b is gone
        np.testing.assert_allclose(pa2, pa)
    finally:
        a.close()
        b.close()


def test_set_scene_reposes_and_removes_objects():
    sim = Sim()
    try:
        s = _scene([(0.1, 0.2, 0.03, 0.2), (-0.2, 0.3, 0.03, 0.15)], target=1)
        sim.set_scene(s)
        body0 = sim.object_body(0)
        sim.set_scene(s.without(0))
        assert sim.object_body(0) is None and sim.object_body(1) is not None
        moved = _scene([(0.2, 0.1, 0.03, 0.2), (-0.25, 0.35, 0.03, 0.15)], target=1)
        sim.set_scene(moved)
        np.testing.assert_allclose(sim.get_pose(sim.object_body(1))[0], [-0.25, 0.35, 0.075], atol=1e-9)
        assert sim.object_body(0) is not None and body0 is not None
    finally:
        sim.close()


def test_contacts_see_penetration_and_count_queries():
    sim = Sim()
    try:
        sim.set_scene(_scene([(0.0, 0.2, 0.03, 0.2)]))
        body = sim.object_body(0)
        n0 = sim.counters["collision"]
        assert not [c for c in sim.contacts(body, margin=-1e-4)]  # resting on the floor
        sim.set_pose(body, (0.0, 0.2, 0.05))  # sunk 5 cm into the floor
        assert [c for c in sim.contacts(body, margin=-1e-4) if c[1] == sim.bodies["shelf"]]
        assert sim.counters["collision"] == n0 + 2
    finally:
        sim.close()


def test_render_rgb_shows_red_target():
    sim = Sim()
    try:
        sim.set_scene(_scene([(0.0, 0.2, 0.04, 0.2), (0.3, 0.2, 0.04, 0.2)], target=0))
        img = sim.render_rgb(160, 120)
        assert img.shape == (120, 160, 3) and img.dtype == np.uint8
        red = (img[:, :, 0] > 150) & (img[:, :, 1] < 60) & (img[:, :, 2] < 60)
        assert red.sum() > 10
        sim.set_scene(_scene([(0.0, 0.2, 0.04, 0.2), (0.3, 0.2, 0.04, 0.2)], target=1).without(1))
        img2 = sim.render_rgb(160, 120)
        red2 = (img2[:, :, 0] > 150) & (img2[:, :, 1] < 60) & (img2[:, :, 2] < 60)
        assert red2.sum() < 3  # the (relocated) target is gone, the rest is not red
    finally:
        sim.close()

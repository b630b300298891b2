"""Tests of the motion layer's own feasibility verdict (dual_retrieval_env.validation)."""

from __future__ import annotations

import numpy as np
import pytest

from dual_retrieval_env import tgraph, validation
from dual_retrieval_env.mmas.executors import PlannedExecutor
from dual_retrieval_env.tgraph.graph import sweeps
from dual_retrieval_env.validation import approaches, motion_feasibility, motion_feasible
from dual_retrieval_env.world.scene import DEFAULT_ROBOTS, Scene, SceneObject, Shelf

ROBOTS = DEFAULT_ROBOTS  # the default layout (its capability map ships)
OBJS = (
    SceneObject(-0.2, 0.30, 0.03, 0.22),  # 0: robot 0 picks it from the front (test_motion)
    SceneObject(0.25, 0.25, 0.035, 0.22),  # 1
    SceneObject(0.05, 0.10, 0.03, 0.21),  # 2
    SceneObject(0.50, 0.45, 0.03, 0.22),  # 3: 1.03 m from robot 0's base, far out of its reach
)
SCENE = Scene(Shelf(), ROBOTS, OBJS, 1)


@pytest.fixture(scope="module")
def planner():
    executor = PlannedExecutor(SCENE, speed=1.0)
    yield executor.planner
    executor.close()


def test_front_object_is_feasible_from_the_base_bearing(planner):
    f = motion_feasibility(SCENE, 0, 0, planner=planner)
    assert f.feasible and f.reason is None
    assert (f.kind, f.approach, f.attempts, f.deviation) == ("base", None, 1, 0.0)
    assert motion_feasible(SCENE, 0, 0, planner=planner)


def test_out_of_reach_object_is_infeasible_after_every_approach(planner):
    f = motion_feasibility(SCENE, 0, 3, planner=planner)
    assert not f.feasible and f.approach is None and f.kind is None
    assert f.attempts == len(approaches(SCENE, 0, 3))
    assert f.reason.startswith("ik_failed")


def test_boxed_in_object_is_infeasible():
    # Target against the back wall, close neighbours left, right, front and on the
    # front diagonals (3 cm gaps): no side grasp fits a 0.21 m hand in there.
    g = 0.09
    pts = [(0.0, 0.44), (-g, 0.44), (g, 0.44), (0.0, 0.44 - g), (-g, 0.44 - g), (g, 0.44 - g)]
    scene = Scene(Shelf(), ROBOTS, tuple(SceneObject(x, y, 0.03, 0.20) for x, y in pts), 0)
    assert not motion_feasible(scene, 0, 0)
    assert not motion_feasible(scene, 1, 0)


def test_builds_and_closes_its_own_sim_with_the_same_verdict(planner):
    own = motion_feasibility(SCENE, 0, 0)
    shared = motion_feasibility(SCENE, 0, 0, planner=planner)
    assert own == shared


def test_column_scene_tgraph_agrees_with_the_motion_layer(planner):
    # A column with a hand gap (4 cm free behind each cylinder): the T-graph grants the
    # front object to both arms and blocks the one behind it; the motion layer, trying
    # every approach, agrees on both counts.
    objs = tuple(SceneObject(0.0, y, 0.03, 0.20) for y in (0.06, 0.16, 0.26, 0.36))
    col = Scene(Shelf(), ROBOTS, objs, 3)
    for r in (0, 1):
        assert tgraph.accessible(col, r) == {0}
        assert motion_feasible(col, r, 0, planner=planner)
    assert not motion_feasible(col, 0, 1, planner=planner)
    assert motion_feasible(col.without(0), 0, 1, planner=planner)


def test_approaches_cover_base_fan_and_vacated_spots_best_first():
    scene = SCENE.without(2)
    trials = approaches(scene, 0, 0)
    kinds = [k for k, _, _, _ in trials]
    assert trials[0][0] == "base" and trials[0][1] is None and trials[0][3] == 0.0
    assert kinds.count("base") == 1 and kinds.count("vacated") == 1
    fan = np.arange(validation.FAN_MIN, validation.FAN_MAX + 1e-9, validation.FAN_STEP)
    assert kinds.count("fan") >= len(fan) - 1  # a fan direction within 0.5 deg of another is dropped
    devs = [d for _, _, _, d in trials]
    assert devs == sorted(devs)
    vac = next(a for k, a, _, _ in trials if k == "vacated")
    assert vac == pytest.approx((OBJS[2].x, OBJS[2].y))
    for _kind, a, ang, _ in trials:  # every approach point lies behind the object along its angle
        if a is not None:
            d = np.array([OBJS[0].x - a[0], OBJS[0].y - a[1]])
            assert np.degrees(np.arctan2(d[0], d[1])) == pytest.approx(ang, abs=1e-6)


@pytest.mark.parametrize(
    "robot, obj, match",
    [(2, 0, "robot 2"), (-1, 0, "robot -1"), (0, 4, "object 4"), (0, -1, "object -1")],
)
def test_indices_out_of_range_raise(robot, obj, match):
    with pytest.raises(ValueError, match=match):
        motion_feasible(SCENE, robot, obj)
    with pytest.raises(ValueError, match=match):
        approaches(SCENE, robot, obj)


def test_absent_object_raises():
    with pytest.raises(ValueError, match="object 2 is not present"):
        motion_feasibility(SCENE.without(2), 0, 2)


def test_fig3b_o3_is_pickable_by_r1_once_o1_is_out_but_the_target_is_not(planner):
    # The paper's Fig. 3b has r1 (robot 0) reach neither o3 (index 2) nor the target;
    # the T-graph grants o3 after o1, and the motion layer agrees (test_policies).
    from hand_scenes import fig3b

    scene = fig3b()
    after = scene.after_relocation(1)
    assert 2 in tgraph.accessible(after, 0)
    assert motion_feasible(after, 0, 2, planner=planner)
    assert not tgraph.in_reach(scene, 0)[0]
    assert not motion_feasible(scene, 0, 0, planner=planner)


def test_a_neighbour_under_the_forearm_blocks_the_grasp_for_both_verdicts(planner):
    # From sampled scene 206 (N = 20): robot 0 reaches out to an object at x = 0.47;
    # its forearm then swings over a neighbour 0.27 m away, which no corridor band
    # touches. The forearm footprint of the map's posture (entry_fan.grasp_hits)
    # blocks the pair, as the motion layer does; without the neighbour both grant it.
    far = SceneObject(0.470, 0.118, 0.039, 0.191)
    under = SceneObject(0.208, 0.049, 0.037, 0.248)
    crowded = Scene(Shelf(), ROBOTS, (far, under), 0)
    alone = Scene(Shelf(), ROBOTS, (far,), 0)
    fan = sweeps(crowded, tgraph.DEFAULT_GEOMETRY).fan
    assert fan.grasp_hits[0, 0, :, 1].any() and not fan.hits[0, :, 1][fan.grasp_hits[0, 0, :, 1]].all()
    assert 0 not in tgraph.accessible(crowded, 0) and not motion_feasible(crowded, 0, 0, planner=planner)
    assert 0 in tgraph.accessible(alone, 0) and motion_feasible(alone, 0, 0, planner=planner)

"""Separation certificates: the hull model, pybullet's margins, and certified samples the plain check passes."""

from __future__ import annotations

import numpy as np
import pytest
import reference_separation
from motion_world import CLUTTER, CLUTTER_SCENE, motion_world, planned_pick, random_segments

from dual_retrieval_env.arm import hulls, kinematics
from dual_retrieval_env.motion import MotionPlanner, Trajectory
from dual_retrieval_env.motion import robots as R
from dual_retrieval_env.motion.segments import first_hit
from dual_retrieval_env.motion.separation import SLACK, Separation

OBJS = CLUTTER


@pytest.fixture(scope="module")
def world():
    yield from motion_world(CLUTTER_SCENE)


def _rot(sim, quat):
    return np.asarray(sim._p.getMatrixFromQuaternion(quat)).reshape(3, 3)


def test_all_link_frames_match_pybullet_for_every_link(world):
    sim, arms, _, _ = world
    arm = arms[0]
    rng = np.random.default_rng(0)
    for q in rng.uniform(arm.lower, arm.upper, size=(15, 7)):
        opening = float(rng.uniform(0.0, 0.04))
        arm.set_q(q)
        arm.set_fingers(opening)
        frames = kinematics.all_link_frames(q, opening)
        for link in range(12):
            pos, quat = sim.link_pose(arm.body, link)
            assert np.allclose(kinematics.BASE_ROTATION @ frames[link + 1, :3, 3] + arm.base, pos, atol=1e-6)
            assert np.allclose(kinematics.BASE_ROTATION @ frames[link + 1, :3, :3], _rot(sim, quat), atol=1e-6)
    arm.reset()


def test_support_tables_bound_every_hulls_support_from_above():
    m = hulls.hull_model()
    rng = np.random.default_rng(1)
    index = rng.integers(0, len(m.links), 20000)
    u = rng.normal(size=(20000, 3, 3))
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    bound = hulls.support_bound(m.table, index, u)
    exact = np.einsum("tvi,tai->tav", m.verts[index] - m.centre[index][:, None], u).max(axis=-1)
    assert (bound >= exact - 1e-12).all()
    assert (bound - exact).mean() < 0.004  # tight enough to certify anything


def test_pybullet_reports_a_hulls_distance_less_its_margin(world):
    # The thresholds' premise: the distance pybullet reports for an arm hull is its
    # true distance minus HULL_MARGIN, to within SLACK.
    sim, arms, _, _ = world
    arm, p = arms[0], sim._p
    m = hulls.hull_model()
    plate = sim._box_body([((0.0, 0.0, 0.0), (0.2, 0.2, 0.01))], (1.0, 0.0, 0.0, 1.0))
    rng = np.random.default_rng(2)
    try:
        for q in rng.uniform(arm.lower, arm.upper, size=(40, 7)):
            arm.set_q(q)
            frames = kinematics.all_link_frames(q, 0.04)
            i = int(rng.integers(len(m.links)))
            f = frames[m.rows[i]]
            verts = m.verts[i] @ (kinematics.BASE_ROTATION @ f[:3, :3]).T
            verts += kinematics.BASE_ROTATION @ f[:3, 3] + arm.base
            low = verts[np.argmin(verts[:, 2])]
            gap = float(rng.uniform(0.002, 0.03))
            sim.set_pose(plate, (low[0], low[1], low[2] - gap - 0.01))
            d = min(c[8] for c in p.getClosestPoints(arm.body, plate, 0.1, linkIndexA=m.links[i]))
            assert abs(gap - hulls.HULL_MARGIN - d) < SLACK / 2
    finally:
        sim._remove_body(plate)
        arm.reset()


def test_collision_primitives_hold_what_pybullet_collides(world):
    sim, _, _, _ = world
    for body in [sim.bodies["shelf"], sim.bodies["table_0"], sim.object_body(0)]:
        links = sim.collision_links(body)
        lo, hi = sim.link_aabbs(body, links)[0]
        shapes = sim.collision_primitives(body)
        assert shapes and all(kind in ("box", "cylinder") for kind, *_ in shapes)
        ends = []
        for kind, c, rot, dims in shapes:
            if kind == "box":
                half = np.abs(rot) @ dims
            else:
                a = np.abs(rot[:, 2])
                half = dims[0] * np.sqrt(1 - a**2) + dims[1] * a
            ends += [c - half, c + half]
        ends = np.array(ends)
        # pybullet's AABB is the shapes' own, widened by a small contact margin.
        assert np.allclose(ends.min(axis=0), lo, atol=0.03) and np.allclose(ends.max(axis=0), hi, atol=0.03)
        assert (ends.min(axis=0) >= lo - 1e-6).all() and (ends.max(axis=0) <= hi + 1e-6).all()  # float32 in pybullet


@pytest.mark.parametrize("carrying", [False, True])
def test_certified_samples_pass_the_plain_check_with_thin_plates_planted(world, carrying):
    # Random segments around a planned task, some through the clutter, half of them
    # with a 3 mm plate planted where the hand passes: every certified sample must
    # pass the plain check, the plates' samples must not be certified, and the
    # certificate must cover most free samples (else it would be useless).
    sim, arm, planner, scene, tm, rng = planned_pick(world, 3 + carrying)
    arms = planner.robots
    body = sim.object_body(0)
    qs = np.concatenate([tr.q for tr in tm.actions[:2]])
    sep = Separation(sim, arms)
    if carrying:
        arm.set_q(tm.actions[1].q[0])
        arm.attach(body, R.grasp_height(OBJS[0].height) - OBJS[0].height / 2)
    excluded = frozenset(planner._skip) | ({body} if not carrying else frozenset())
    carry_free = sim.bodies["shelf"] if carrying else None
    certified = free = planted_seen = 0
    for i, (_, b, pts) in enumerate(random_segments(planner, arm, qs, rng, 40)):
        if i % 2:  # a polyline with a corner, as a densified RRT path is
            pts = np.concatenate([pts, planner.densify(b, qs[rng.integers(len(qs))])])
        plate = None
        if rng.random() < 0.5:
            arm.set_q(pts[rng.integers(len(pts))])
            hand = sim.link_pose(arm.body, R.HAND_LINK)[0]
            plate = sim._box_body([(hand, (0.0015, 0.02, 0.02))], (1.0, 0.0, 0.0, 1.0))
            sep.reset()
        try:
            ok = sep.clear(arm, pts, excluded, carry_free)
            ignore = None if carrying else body
            plain = np.array([planner.valid(arm, q, ignore=ignore, carry_free=carry_free) for q in pts])
            assert not (ok & ~plain).any(), "a certified sample fails the plain check"
            certified += int(ok.sum())
            free += int(plain.sum())
            planted_seen += plate is not None and not plain.all()
        finally:
            if plate is not None:
                sim._remove_body(plate)
                sep.reset()
    assert planted_seen >= 5
    assert certified > 0.5 * free
    arm.release()
    planner.reset(scene)


def test_first_hit_with_certificates_gives_the_plain_verdict_and_leaves_the_arm_at_the_end(world):
    sim, arms, planner, scene = world
    planner.reset(scene)
    planner._prepare(scene)
    arm = arms[0]
    check = planner._check(arm, ignore=sim.object_body(0))
    plain = lambda q: planner.valid(arm, q, ignore=sim.object_body(0))
    rng = np.random.default_rng(5)
    skipped = 0
    for _, _, pts in random_segments(planner, arm, np.array([arm.standby_q]), rng, 30):
        c0 = sim.counters["collision"]
        hit, queries = first_hit(check, pts)
        assert queries == sim.counters["collision"] - c0
        expected, _ = first_hit(plain, pts)
        assert hit == expected
        skipped += len(pts) - queries
        if hit is None:
            assert np.allclose(arm.q(), pts[-1])
    assert skipped > 0
    planner.reset(scene)


def test_planned_tasks_are_the_same_with_and_without_certificates(world):
    sim, arms, _, scene = world
    plans = {}
    for separation in (True, False):
        planner = MotionPlanner(sim, arms, separation=separation)
        planner.reset(scene)
        plans[separation] = [planner.plan_task(scene, robot, obj) for obj, robot in ((0, 0), (1, 1), (3, 0))]
    for a, b in zip(plans[True], plans[False]):
        assert (a.ok, a.reason, a.used_rrt, a.ik_calls) == (b.ok, b.reason, b.used_rrt, b.ik_calls)
        for ta, tb in zip(a.actions, b.actions):
            assert np.array_equal(ta.q, tb.q) and np.array_equal(ta.t, tb.t)
    assert sum(t.collision_checks for t in plans[True]) < 0.5 * sum(t.collision_checks for t in plans[False])


@pytest.mark.parametrize("carrying", [False, True])
def test_the_compiled_surplus_is_the_numpy_surplus(world, carrying):
    # The kernel is the numpy computation written as loops: the same bounds, to rounding.
    sim, arm, planner, scene, tm, rng = planned_pick(world, 7 + carrying)
    body = sim.object_body(0)
    if carrying:
        arm.set_q(tm.actions[1].q[0])
        arm.attach(body, R.grasp_height(CLUTTER[0].height) - CLUTTER[0].height / 2)
    excluded = frozenset(planner._skip) | (frozenset() if carrying else {body})
    carry_free = sim.bodies["shelf"] if carrying else None
    sep = Separation(sim, planner.robots)
    qs = np.concatenate([tr.q for tr in tm.actions[:2]])
    near = 0
    for _, _, pts in random_segments(planner, arm, qs, rng, 12):
        compiled = sep.surplus(arm, pts, excluded, carry_free)
        reference = reference_separation.surplus(sep, arm, pts, excluded, carry_free)
        assert compiled.shape == reference.shape
        np.testing.assert_allclose(compiled, reference, atol=1e-9)
        near += int((reference < 0.03).any(axis=1).sum())
    assert near > 50  # many samples near an obstacle or a self pair: the bounds were compared, not the cap
    arm.release()
    planner.reset(scene)


def test_arms_certified_apart_do_not_touch_and_conflicts_are_unchanged(world):
    sim, arms, planner, scene = world
    a0, a1 = arms
    planner.reset(scene)
    tm0 = planner.plan_task(scene, 0, 0)
    tm1 = planner.plan_task(scene, 1, 1)
    assert tm0.ok and tm1.ok
    plain = MotionPlanner(sim, arms, separation=False)
    # Robot 1 reaching to where robot 0's hand is at the end of its pick (test_motion's case).
    a0.set_q(tm0.actions[0].q[-1])
    target = a0.ee_position()
    a0.reset()
    q1 = a1.ik(target + [0.0, -0.05, 0.0], R.side_grasp_quat((target[0] - a1.base[0], target[1] - a1.base[1])))
    dense = planner._path([a1.standby_q, q1])
    reach = Trajectory(1, "pick", 1, dense, np.linspace(0.0, 1.0, len(dense)))
    # Sample level: random pairs of configurations around both arms' motions, some touching.
    rng = np.random.default_rng(11)
    q0s = np.concatenate([tr.q for tr in tm0.actions])
    q1s = np.concatenate([tr.q for tr in tm1.actions] + [reach.q])
    pick_end = tm0.actions[0].q[-1]
    qa = np.concatenate([q0s[rng.integers(len(q0s), size=300)], np.repeat(pick_end[None], len(reach.q), 0)])
    qb = np.concatenate([q1s[rng.integers(len(q1s), size=300)], reach.q])
    apart = planner._separation.apart(a0, qa, a1, qb)
    touching = 0
    for q_a, q_b, ok in zip(qa, qb, apart):
        a0.set_q(q_a)
        a1.set_q(q_b)
        touch = plain._arms_touch(a0, a1)
        assert not (ok and touch), "arms certified apart touch"
        touching += touch
    a0.reset()
    a1.reset()
    assert apart.mean() > 0.3 and touching > 0
    # Whole checks: the same verdicts, both ways, with fewer queries.
    verdicts = {True: [], False: []}
    queries = {}
    for certified, pl in ((True, planner), (False, plain)):
        c0 = sim.counters["collision"]
        verdicts[certified] = [pl.conflict(x, y) for x in tm0.actions for y in (*tm1.actions, reach)]
        queries[certified] = sim.counters["collision"] - c0
    assert verdicts[True] == verdicts[False]
    assert any(verdicts[True]) and not all(verdicts[True])
    assert queries[True] < queries[False]
    planner.reset(scene)

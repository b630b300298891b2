"""The motion layer's fast paths give the verdicts of the plain checks.

* :func:`~dual_retrieval_env.motion.segments.first_hit` (coarse-to-fine segment
  checks) reports a collision exactly when the dense in-order scan does, at the same
  first sample, and RRTConnect's budget still counts the in-order scan's checks;
* the broadphase focus (:meth:`Sim.focus_collisions`) leaves the moving bodies'
  contacts unchanged, and :meth:`Sim.unfocus_collisions` restores Bullet's filters;
* the vectorised conflict sampling (:meth:`Trajectory.at_times`) equals ``at``.
"""

import numpy as np
import pytest
from motion_world import CLUTTER, CLUTTER_SCENE, motion_world, planned_pick, random_segments

from dual_retrieval_env.motion import MARGIN, SELF_SKIP, Trajectory
from dual_retrieval_env.motion import robots as R
from dual_retrieval_env.motion.segments import LazyBudget, first_hit
from dual_retrieval_env.world.scene import DEFAULT_ROBOTS, Shelf

OBJS = CLUTTER


@pytest.fixture(scope="module")
def world():
    yield from motion_world(CLUTTER_SCENE)


def _in_order(check, pts):
    """The reference: index of the first failing sample, checked one by one in order."""
    return next((i for i, q in enumerate(pts) if not check(q)), None)


@pytest.mark.parametrize("stride", [1, 2, 3, 8])
def test_first_hit_gives_the_in_order_verdict_on_any_pattern(stride):
    rng = np.random.default_rng(stride)
    for _ in range(400):
        n = int(rng.integers(1, 40))
        ok = rng.random(n) > rng.choice([0.0, 0.05, 0.3, 0.9])
        calls = []

        def check(q, ok=ok, calls=calls):
            calls.append(int(q[0]))
            return bool(ok[int(q[0])])

        pts = np.arange(n, dtype=float)[:, None] * np.ones((1, 7))
        hit, queries = first_hit(check, pts, stride)
        assert (hit is None) == bool(ok.all()) and queries == len(calls)
        assert len(set(calls)) == len(calls)  # no sample checked twice
        if hit is None:
            assert sorted(calls) == list(range(n)) and calls[-1] == n - 1  # all, the last one last
        else:
            assert not ok[hit] and calls[-1] == hit  # stops at the hit
            if hit % stride != stride - 1 or hit == n - 1:  # found by the fine pass: the first in order
                assert hit == int(np.flatnonzero(~ok)[0])


def test_coarse_to_fine_verdicts_equal_the_dense_in_order_check_with_planted_obstacles(world):
    # Thin plates planted on random segments (3 mm, where the hand passes at one
    # random sample): the coarse pass steps over them, so only the fine pass can see
    # them, and it must, at the same first sample as the in-order scan.
    sim, arm, planner, scene, tm, rng = planned_pick(world, 0)
    check = lambda q: planner.valid(arm, q)
    hits = plates_hit = 0
    for _, _, pts in random_segments(planner, arm, tm.actions[0].q, rng, 60):
        plate = None
        if rng.random() < 0.5:
            arm.set_q(pts[rng.integers(len(pts))])
            hand = sim.link_pose(arm.body, R.HAND_LINK)[0]
            plate = sim._box_body([(hand, (0.0015, 0.02, 0.02))], (1.0, 0.0, 0.0, 1.0))
        try:
            expected = _in_order(check, pts)
            for stride in (4, 8):
                hit, queries = first_hit(check, pts, stride)
                assert (hit is None) == (expected is None)
                assert hit is None or not check(pts[hit])
                assert queries <= (len(pts) if expected is None else expected + 1 + stride * len(pts))
            hits += expected is not None
            plates_hit += plate is not None and expected is not None
        finally:
            if plate is not None:
                sim._remove_body(plate)
    assert hits >= 20 and plates_hit >= 10  # the test saw collisions, planted ones among them
    planner.reset(scene)


def test_the_rrt_budget_counts_the_checks_of_the_in_order_scan(world):
    # RRTConnect's budget counts checks: coarse-to-fine edges must be counted as the
    # in-order scan counts them (up to its first colliding sample): never less, and
    # exactly once tightened, so that its search, hence its path, stays the same.
    sim, arm, planner, scene, tm, rng = planned_pick(world, 1)
    check = lambda q: planner.valid(arm, q)
    segments = [pts for _, _, pts in random_segments(planner, arm, tm.actions[0].q, rng, 40)]
    firsts = [_in_order(check, pts) for pts in segments]  # the reference, before the meter counts
    inorder = [len(pts) if f is None else f + 1 for pts, f in zip(segments, firsts)]
    meter = LazyBudget(sim)
    meter.new_phase()
    m0, c0 = meter.count(), sim.counters["collision"]
    for pts, first, n in zip(segments, firsts, inorder):
        before = meter.count()
        assert meter.edge_ok(check, pts) == (first is None)
        assert meter.count() - before >= n  # an upper bound while pending
    lazy_queries = sim.counters["collision"] - c0
    assert lazy_queries < sum(inorder)  # the point: fewer queries
    while meter.tighten():
        pass
    assert meter.count() - m0 == sum(inorder)  # exact once tightened
    assert sim.counters["collision"] - c0 <= sum(inorder) + len(segments) * 8  # tightening is bounded by the scan
    planner.reset(scene)


def test_rrt_with_lazy_edges_plans_the_path_of_in_order_edges(world):
    # The whole query, budget binding included: lazy edges (coarse to fine, exact
    # count) and in-order edges give the same path, for a generous and a tight budget.
    from dual_retrieval_env.motion.rrt import rrt_connect

    sim, arms, planner, scene = world
    planner.reset(scene)
    planner._prepare(scene)
    arm = arms[0]
    check = lambda q: planner.valid(arm, q)
    q0 = arm.standby_q
    q1 = planner.plan_task(scene, 0, 0).actions[0].q[-1]
    planner._prepare(scene)
    counter = lambda: sim.counters["collision"]
    for budget in (20000, 300):
        plain = rrt_connect(
            arm.lower,
            arm.upper,
            check,
            lambda a, b: all(check(q) for q in planner.densify(a, b)),  # in order, one by one
            q0,
            q1,
            seed=7,
            checks=counter,
            budget=budget,
        )
        meter = LazyBudget(sim)
        lazy = rrt_connect(
            arm.lower,
            arm.upper,
            check,
            lambda a, b, meter=meter: meter.edge_ok(check, planner.densify(a, b)),
            q0,
            q1,
            seed=7,
            checks=meter.count,
            budget=budget,
            tighten=meter.tighten,
            new_phase=meter.new_phase,
        )
        assert (plain is None) == (lazy is None), budget
        if plain is not None:
            np.testing.assert_array_equal(np.array(plain), np.array(lazy))
    planner.reset(scene)


def _contacts(sim, bodies):
    return sorted((a, la, b, lb, round(d, 7)) for a, la, b, lb, d in sim.contacts_fast(bodies, margin=MARGIN))


def test_focus_leaves_the_moving_bodies_contacts_unchanged(world):
    sim, arm, planner, scene, tm, rng = planned_pick(world, 2)
    carried = sim.object_body(2)
    qs = [q + rng.normal(0, 0.1, 7) for tr in tm.actions for q in tr.q[::7]]
    seen = 0
    for k, q in enumerate(qs):
        bodies = [arm.body] if k % 2 else [arm.body, carried]
        if k % 2 == 0:
            arm.set_q(q)
            arm.attach(carried, 0.05)
        sim.unfocus_collisions()
        arm.set_q(q)
        plain = _contacts(sim, bodies)
        sim.focus_collisions(bodies, SELF_SKIP)
        focused = _contacts(sim, bodies)
        # the always-touching link pairs are the only contacts the focus drops
        plain = [c for c in plain if not (c[0] == c[2] == arm.body and (c[1], c[3]) in SELF_SKIP)]
        assert focused == plain, q
        seen += len(plain) > 0
        arm.release()
    sim.unfocus_collisions()
    assert seen > 5
    planner.reset(scene)


def test_unfocus_restores_the_default_filters(world):
    sim, arms, planner, scene = world
    planner.reset(scene)
    a, b = sim.object_body(0), sim.object_body(3)
    shelf, table = sim.bodies["shelf"], sim.bodies["table_0"]
    pa = sim.get_pose(a)
    try:
        sim.set_pose(a, sim.get_pose(b)[0] + [0.01, 0, 0])  # two cylinders overlapping
        sim.set_pose(table, (0.0, 0.25, 0.0))  # slot pedestals through the shelf floor (static-static)

        def pairs():
            sim._p.performCollisionDetection()
            return {(c[1], c[2]) for c in sim._p.getContactPoints()}

        before = pairs()
        assert (a, b) in before or (b, a) in before  # dynamic pairs collide by default
        assert not {(shelf, table), (table, shelf)} & before  # static pairs do not
        sim.focus_collisions([arms[0].body])
        assert not {(a, b), (b, a)} & pairs()  # nothing but the arm's pairs under the focus
        sim.unfocus_collisions()
        assert pairs() == before
    finally:
        sim.set_pose(a, *pa)
        planner.reset(scene)  # rebuilds the tables at their place


def test_conflict_sampling_at_times_equals_at():
    rng = np.random.default_rng(3)
    for _ in range(30):
        t = np.unique(np.r_[0.0, np.sort(rng.random(int(rng.integers(1, 30)))) * 3])
        tr = Trajectory(0, "pick", 0, rng.normal(size=(len(t), 7)), t)
        times = np.union1d(t, rng.random(50) * 4)
        np.testing.assert_array_equal(tr.at_times(times), np.array([tr.at(x) for x in times]))


# -- what the contact query reports (the validity rule, motion/__init__.py) -----------


def test_the_contact_query_reports_no_positive_distance():
    # The contact rule of the motion layer's docs: Bullet reports a compound pair only
    # where the children's AABBs overlap, so a cylinder 0.5 mm from a box is missing
    # from performCollisionDetection's contacts, whatever the contact breaking
    # threshold, while getClosestPoints sees it. A raised threshold does add
    # arm-cylinder pairs (it would change verdicts, so it is left at the default). The
    # threshold is a process-wide global in Bullet: it is put back to Bullet's 0.02
    # (physics tests run after this).
    from dual_retrieval_env.sim.client import Sim

    with Sim(Shelf()) as sim:
        p = sim._p
        box = sim._box_body([((0, 0, 1.0), (0.05, 0.05, 0.05))], (1, 0, 0, 1))
        cyl = p.createMultiBody(
            baseMass=0.1, baseCollisionShapeIndex=p.createCollisionShape(p.GEOM_CYLINDER, radius=0.03, height=0.1)
        )
        arm = R.Panda(sim, 0, DEFAULT_ROBOTS[0])
        arm.reset()
        hand = np.array(sim.link_pose(arm.body, R.HAND_LINK)[0])
        for z in np.linspace(0.3, -0.1, 4001):  # the cylinder lowered onto the hand, 2.5-3 mm away
            p.resetBasePositionAndOrientation(cyl, list(hand + [0, 0, z]), [0, 0, 0, 1])
            if min((d for _, _, d in sim.closest(cyl, arm.body, 0.1)), default=1.0) <= 0.003:
                break
        above_hand = sim.get_pose(cyl)

        def arm_pair_reported():
            sim.set_pose(cyl, (3.0, 3.0, 3.0))  # apart first: a contact manifold keeps the threshold it was made with
            p.performCollisionDetection()
            sim.set_pose(cyl, *above_hand)
            p.performCollisionDetection()
            return bool(p.getContactPoints(bodyA=cyl, bodyB=arm.body))

        try:
            for threshold in (None, 0.05):
                if threshold is not None:
                    p.setPhysicsEngineParameter(contactBreakingThreshold=threshold)
                for gap in (0.0005, 0.003, 0.01):
                    p.resetBasePositionAndOrientation(cyl, [0.08 + gap, 0, 1.0], [0, 0, 0, 1])
                    p.performCollisionDetection()
                    assert not p.getContactPoints(bodyA=cyl, bodyB=box)
                    assert sim.closest(cyl, box, 0.05)[0][2] == pytest.approx(gap, abs=1e-6)
                p.resetBasePositionAndOrientation(cyl, [0.08 - 0.001, 0, 1.0], [0, 0, 0, 1])
                p.performCollisionDetection()
                assert p.getContactPoints(bodyA=cyl, bodyB=box)  # a penetration is reported
                assert arm_pair_reported() == (threshold is not None)
        finally:
            p.setPhysicsEngineParameter(contactBreakingThreshold=0.02)
        assert not arm_pair_reported()  # back to the default

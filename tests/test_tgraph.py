"""T-graph tests on hand-built scenes whose answers are derived by hand.

Geometry used in the derivations (tgraph.ArmGeometry defaults): a tall obstacle
(taller than the hand's lowest point) blocks a corridor when its centre is within
hand_half_width + margin + radius = 0.104 + 0.002 + 0.03 = 0.136 m of the segment,
beside the hand: the hand band is a box whose flat front is the hand's face, 0.039 m
behind the grasp point, and only the fingers (0.026 m thick, 7 mm past the grasp
point) go further. All objects here are 0.22 m tall with radius 0.03 unless said
otherwise, so none passes under the hand.
"""

from __future__ import annotations

import dataclasses

import networkx as nx
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from dual_retrieval_env import tgraph
from dual_retrieval_env.arm import capability
from dual_retrieval_env.tgraph import blockers, hops
from dual_retrieval_env.world.scene import DEFAULT_ROBOTS, Scene, SceneObject, Shelf

R, H = 0.03, 0.22
#: The hand derivations below were made for bases at x = +-0.30 (the default before
#: the layout study); the capability map depends only on the base's y, so it is the
#: default layout's map.
BASES = ((-0.30, -0.30), (0.30, -0.30))
# Radial approach only (the fan reduced to the base-to-object bearing), so each
# robot's corridors are the straight lines from its base and derivable by hand.
RADIAL = dataclasses.replace(tgraph.DEFAULT_GEOMETRY, max_yaw=0.6, fan_step=1.0)


def make(points, target, removed=(), failed=()):
    objs = tuple(SceneObject(x, y, R, H) for x, y in points)
    return Scene(Shelf(), BASES, objs, target, frozenset(removed), frozenset(failed))


def on_line(robot, y):
    """The x where robot's base-to-(0, 0.40) line crosses depth y."""
    bx, by = BASES[robot]
    return bx + (0.0 - bx) * (y - by) / (0.40 - by)


def test_column_with_a_hand_gap_behind_each_object():
    # A column with a hand gap: 4 cm free behind each cylinder. A round-capped hand band
    # reached ~0.07 m + r past the grasp point and blocked even the front object;
    # the hand's flat face stops 0.039 m short of it, so the front one is pickable
    # by both arms, as the motion layer confirms (tests/test_motion.py).
    objs = tuple(SceneObject(0.0, y, 0.03, 0.20) for y in (0.06, 0.16, 0.26, 0.36))
    s = Scene(Shelf(), DEFAULT_ROBOTS, objs, 3)
    for r in (0, 1):
        assert tgraph.accessible(s, r) == {0}
        assert tgraph.relocation_plan(s, r) == [0, 1, 2, 3]


def test_column_is_taken_front_to_back():
    # A column at x = 0, 0.12 m apart: every approach within 60 deg of +y to a deeper
    # object passes the one in front within 0.12 * sin(60) = 0.104 < 0.136 m.
    s = make([(0.0, 0.08), (0.0, 0.20), (0.0, 0.32)], target=2)
    for r in (0, 1):
        assert tgraph.relocation_plan(s, r) == [0, 1, 2]
        assert tgraph.accessible(s, r) == {0}
    s1 = s.without(0)
    assert tgraph.relocation_plan(s1, 0) == [1, 2]
    assert tgraph.accessible(s1, 1) == {1}


def test_wall_blocks_one_robot_only():
    # W sits on robot 0's line to the target, B on robot 1's. W is
    # (0.171 m apart in x) * cos(23.2 deg) = 0.157 m > 0.136 m from robot 1's line,
    # and B is 0.22 m from robot 0's, so each blocks one robot only.
    w = (on_line(0, 0.20), 0.20)
    b = (on_line(1, 0.12), 0.12)
    s = make([w, b, (0.0, 0.40)], target=2)
    assert tgraph.relocation_plan(s, 0, RADIAL) == [0, 2]
    assert tgraph.relocation_plan(s, 1, RADIAL) == [1, 2]
    assert tgraph.accessible(s, 0, RADIAL) == {0, 1}
    assert 2 not in tgraph.accessible(s, 1, RADIAL)


def test_bent_path_must_suit_the_wrist():
    # C blocks robot 0's straight line to T. A's vacated spot at (-0.30, 0.30) is
    # reached straight up x = -0.30 (C is 0.21 m away) and A->T passes C at 0.163 m,
    # so the corridors are clear; but the hop A->T heads 71.6 deg off +y while robot
    # 0's bearing to T is 23.2 deg: 48 deg of wrist yaw, beyond max_yaw, so T is not
    # accessible that way (the motion layer found such sideways grasps collide).
    c = (on_line(0, 0.20), 0.20)
    s = make([c, (-0.30, 0.30), (0.0, 0.40)], target=2, removed={1})
    g = tgraph.build(s, RADIAL)
    assert g.has_edge(3, 1) and g.has_edge(1, 2)
    assert 2 not in tgraph.accessible(s, 0, RADIAL)
    assert tgraph.access_path(s, 0, 2, RADIAL) is None


def test_hops_follow_the_capability_map():
    # Without a hand-set wrist limit, a hop u -> v is allowed exactly where robot 0's
    # measured map lets the hand hold the hop's yaw at u, half-way and at v.
    scene = Scene.sample(12, np.random.default_rng(3))
    cmap = capability.for_robot(scene, 0)
    ok = hops.hop_ok(scene, 0, tgraph.DEFAULT_GEOMETRY)
    pos, bx = scene.positions, scene.robots[0][0]
    gz = tgraph.DEFAULT_GEOMETRY.grasp_height(scene.heights)
    seen = set()
    for u in range(scene.n_objects):
        for v in range(scene.n_objects):
            if u == v:
                continue
            d = pos[v] - pos[u]
            yaw = np.degrees(np.arctan2(d[0], d[1]))
            want = all(cmap.can_pose(p[0] - bx, p[1], gz[v], yaw) for p in (pos[u], pos[u] + d / 2, pos[v]))
            assert ok(u, v) == want
            seen.add(want)
    assert seen == {True, False}


def test_hop_directions_are_one_way():
    # A hop straight away from robot 0's base suits its wrist; the reverse heads
    # back towards the base (180 deg off its bearing) and does not.
    a, b = (on_line(0, 0.10), 0.10), (on_line(0, 0.30), 0.30)
    s = make([a, b, (0.45, 0.45)], target=2)
    ok = hops.hop_ok(s, 0, tgraph.DEFAULT_GEOMETRY)
    assert ok(0, 1) and not ok(1, 0)


def test_tie_broken_by_length():
    # With A present both r0 -> A -> T and r0 -> C -> T relocate one object; via C
    # is 0.33 + 0.22 = 0.54 m, via A 0.40 + 0.32 = 0.72 m, so C wins.
    c = (on_line(0, 0.20), 0.20)
    s = make([c, (-0.30, 0.30), (0.0, 0.40)], target=2)
    assert tgraph.relocation_plan(s, 0, RADIAL) == [0, 2]
    g = tgraph.build(s, RADIAL)
    assert g.has_edge(3, 1) and g.has_edge(1, 2)  # the longer route exists


def test_failed_pair_removes_robot_edge():
    s = make([(0.0, 0.08), (0.0, 0.20), (0.0, 0.32)], target=2).with_failed(0, 0)
    assert tgraph.accessible(s, 0) == set()
    assert tgraph.accessible(s, 1) == {0}
    # Robot 0's own view loses the edge, but plans are executed by the team: robot 1
    # can still take object 0 first, so both plans keep the column order.
    assert tgraph.relocation_plan(s, 0) == [0, 1, 2]
    assert tgraph.relocation_plan(s, 1) == [0, 1, 2]
    # With both pairs failed nobody can start the column: no plan at all.
    stuck = s.with_failed(1, 0)
    assert tgraph.relocation_plan(stuck, 0) == [] and tgraph.relocation_plan(stuck, 1) == []


def _beside_approach(behind: float, lateral: float) -> tuple[float, float]:
    """A point ``behind`` m back along robot 0's bearing to T = (0, 0.40), offset sideways."""
    u = np.array([0.3, 0.7]) / np.hypot(0.3, 0.7)
    n = np.array([u[1], -u[0]])
    return tuple(np.array([0.0, 0.40]) - behind * u + lateral * n)


def test_short_obstacle_passes_under_hand_not_under_wrist():
    # Carrying a 0.25 m target (grasp at 0.225, hand down to 0.193) a 0.06 m object
    # 0.05 m behind the grasp point and 0.09 m aside is under the hand: it only has to
    # clear carried cylinder + margin (0.062 m), and the wrist band starts 0.16 m back.
    target = SceneObject(0.0, 0.40, R, 0.25)
    near = Scene(Shelf(), BASES, (SceneObject(*_beside_approach(0.05, 0.09), R, 0.06), target), 1)
    assert 1 in tgraph.accessible(near, 0, RADIAL)
    # The same object 0.20 m back lies in the hanging wrist's band (0.09 < 0.132 m); it
    # is too low to be grasped at all (grasp 0.035 m, below every measured height), so
    # there is no plan.
    far = Scene(Shelf(), BASES, (SceneObject(*_beside_approach(0.20, 0.09), R, 0.06), target), 1)
    assert tgraph.accessible(far, 0, RADIAL) == set()
    assert tgraph.relocation_plan(far, 0, RADIAL) == []
    # A tall object at the near spot meets the hand band (0.09 < 0.136 m).
    tall = Scene(Shelf(), BASES, (SceneObject(*_beside_approach(0.05, 0.09), R, 0.20), target), 1)
    assert 1 not in tgraph.accessible(tall, 0, RADIAL)


def test_reach_and_heights_come_from_the_capability_map():
    # A spot 1.03 m from robot 0's base is beyond its map; robot 1 (0.81 m) reaches it.
    s = make([(0.50, 0.45), (0.0, 0.30)], target=1)
    assert not tgraph.in_reach(s, 0)[0] and tgraph.in_reach(s, 1)[0]
    # A 0.12 m cylinder (grasp at 0.095 m) lies below every measured grasp height:
    # the map says nothing there, so nobody may pick it.
    low = Scene(Shelf(), BASES, (SceneObject(0.0, 0.12, R, 0.12), SceneObject(0.3, 0.3, R, 0.2)), 1)
    assert not tgraph.in_reach(low, 0)[0] and not tgraph.in_reach(low, 1)[0]


def test_object_near_side_wall_is_not_accessible():
    # Approaching along the bearing from (0.30, -0.30), 26.6 deg off +y, the hand body
    # ends 0.039 m before the object at x = 0.483 and spans 0.106 * cos(26.6) = 0.095 m
    # in x: 0.58 > 0.55, through the wall. A steeper entry (the default fan) fits.
    s = make([(0.50, 0.10), (0.0, 0.30)], target=1)
    assert 0 not in tgraph.accessible(s, 1, RADIAL)
    assert 0 in tgraph.accessible(s, 1)


def test_build_nodes_and_edge_attributes():
    scene = Scene.sample(20, np.random.default_rng(0))
    g = tgraph.build(scene)
    assert isinstance(g, nx.Graph) and g.number_of_nodes() == 22
    for u, v, data in g.edges(data=True):
        assert data["length"] > 0 and data["weight"] >= data["length"]
        if max(u, v) >= scene.n_objects:
            assert "entry" in data and data["entry"][1] < 0  # entry point outside the opening


@st.composite
def scenes(draw):
    n = draw(st.integers(3, 14))
    seed = draw(st.integers(0, 2**31 - 1))
    scene = Scene.sample(n, np.random.default_rng(seed), max_attempts=400)
    k = draw(st.integers(0, n - 1))
    removable = sorted(scene.present - {scene.target})
    return scene.without(removable[k % len(removable)]) if draw(st.booleans()) and removable else scene


@settings(max_examples=40, deadline=None)
@given(scenes())
def test_plan_properties(scene):
    for r in range(scene.num_robots):
        plan = tgraph.relocation_plan(scene, r)
        if not plan:
            continue
        assert plan[-1] == scene.target and len(set(plan)) == len(plan)
        assert set(plan) <= scene.present
        s = scene
        for o in plan:
            pickers = [q for q in range(scene.num_robots) if o in tgraph.accessible(s, q)]
            assert pickers, "each planned object is accessible to some robot once the earlier ones are gone"
            s = s.without(o)
        strict = blockers.strict_plan(scene, r, tgraph.DEFAULT_GEOMETRY)
        if strict:  # the strict path is a blocker path with no blockers
            assert len(blockers.blocker_order(scene, r, tgraph.DEFAULT_GEOMETRY)) <= len(strict)


def test_blockers_count_where_the_strict_graph_has_no_path():
    # T at the back; A and B side by side in front of it, 0.12 m apart. Every entry
    # corridor into T meets A or B, and the hop from either's spot to T passes the
    # other within the hand band (0.136 m), so the strict T-graph (every hop clear)
    # has no path for either robot. Counting blockers, robot 0's corridor into T is
    # blocked by A alone and robot 1's by B alone: one relocation, then T is
    # accessible to that robot.
    s = make([(0.0, 0.42), (-0.08, 0.23), (0.04, 0.21)], target=0)
    g = tgraph.DEFAULT_GEOMETRY
    assert blockers.strict_plan(s, 0, g) == [] and blockers.strict_plan(s, 1, g) == []
    assert tgraph.plans(s) == [[1, 0], [2, 0]]
    assert 0 in tgraph.accessible(s.without(1), 0)
    assert 0 in tgraph.accessible(s.without(2), 1)


def test_plans_lengthen_with_clutter():
    # The paper's plans hold 2.4 / 3.3 / 4.0 objects at N = 12 / 16 / 20; counting
    # blockers makes ours grow with N too (the strict graph's stayed at ~2.4).
    rng = np.random.default_rng(0)
    mean = {
        n: np.mean([min(len(p) for p in tgraph.plans(Scene.sample(n, rng)) if p) for _ in range(30)]) for n in (8, 20)
    }
    assert mean[20] > mean[8] + 0.5


def test_approach_points_are_clear_entries_best_first():
    scene = Scene.sample(12, np.random.default_rng(2))
    for r in range(scene.num_robots):
        for o in tgraph.accessible(scene, r):
            points = tgraph.approach_points(scene, r, o)
            assert any(np.allclose(p, tgraph.access_path(scene, r, o)[-2]) for p in points)
            base = np.asarray(scene.robots[r])
            bearing = np.arctan2(*(scene.positions[o] - base))
            devs = [abs(np.angle(np.exp(1j * (np.arctan2(*(scene.positions[o] - p)) - bearing)))) for p in points]
            assert devs == sorted(devs), "the most arm-friendly approach first"
    blocked = next(o for o in scene.present if o not in tgraph.accessible(scene, 0))
    assert tgraph.approach_points(scene, 0, blocked) == []


def test_the_kernels_never_write_the_set_words_they_are_given(monkeypatch):
    """``Tables.words`` hands the same arrays to every query of a state, so the kernels must
    only read them: with read-only words numba refuses to compile a kernel that writes one
    (this compiles the read-only variants once, about half a minute, then they are cached)."""
    from dual_retrieval_env.tgraph import sets

    real = sets.to_words

    def read_only(mask: int, w: int) -> np.ndarray:
        out = real(mask, w)
        out.flags.writeable = False
        return out

    monkeypatch.setattr(sets, "to_words", read_only)
    tgraph.clear_caches()
    rng, paths = np.random.default_rng(5), 0
    try:
        for k in range(3):
            scene = Scene.sample(12, np.random.default_rng(70 + k))
            while scene.target_present:
                acc = [sorted(tgraph.accessible(scene, r)) for r in range(scene.num_robots)]
                tgraph.plans(scene)
                movable = [(r, o) for r, objs in enumerate(acc) for o in objs]
                if not movable:
                    break
                r, o = movable[int(rng.integers(len(movable)))]
                paths += tgraph.access_path(scene, r, o) is not None
                scene = scene.after_relocation(o)
    finally:
        tgraph.clear_caches()  # no read-only words left in the caches
    assert paths > 10


def test_the_last_view_answers_again_until_the_caches_are_cleared():
    from dual_retrieval_env.tgraph import tables
    from dual_retrieval_env.tgraph.corridor import DEFAULT_GEOMETRY

    a, b = (Scene.sample(10, np.random.default_rng(k)) for k in (1, 2))
    first = tables.view(a, DEFAULT_GEOMETRY)
    assert tables.view(a, DEFAULT_GEOMETRY) == first  # the same objects
    tables.view(b, DEFAULT_GEOMETRY)
    again = tables.view(a, DEFAULT_GEOMETRY)
    assert again[0] is first[0] and again[1] == first[1]  # from the caches
    later = a.after_relocation(min(tgraph.accessible(a, 0)))
    assert tables.view(later, DEFAULT_GEOMETRY)[0] is first[0]  # a state of the same geometry
    tgraph.clear_caches()
    cold = tables.view(a, DEFAULT_GEOMETRY)
    assert cold[0] is not first[0] and cold[1] == first[1]


def test_plans_and_access_answer_as_the_separate_queries():
    """The env's one compiled call per state gives every robot's plan and access as
    ``plans`` and ``accessible`` do, and leaves memos from which access paths come out the
    same; one word per set (N = 12) and two (N = 70)."""
    rng = np.random.default_rng(8)
    checked = 0
    for n, seeds in ((12, range(6)), (70, range(1))):
        for k in seeds:
            wide = {"shelf": Shelf(width=3.3), "max_attempts": 400} if n > 64 else {}
            scene = Scene.sample(n, np.random.default_rng(300 + k), **wide)
            while scene.target_present:
                tgraph.clear_caches()
                plans, access = tgraph.plans_and_access(scene)
                paths = {(r, o): tgraph.access_path(scene, r, o) for r in range(2) for o in access[r]}
                tgraph.clear_caches()
                assert plans == tgraph.plans(scene)
                assert access == [tgraph.accessible(scene, r) for r in range(2)]
                for (r, o), path in paths.items():
                    assert np.array_equal(path, tgraph.access_path(scene, r, o))
                assert tgraph.plans_and_access(scene) == (plans, access)  # from the separate queries' memos
                checked += 1
                movable = [o for a in access for o in a]
                if not movable:
                    break
                scene = scene.after_relocation(int(rng.choice(sorted(set(movable)))))
                if rng.random() < 0.3 and movable:  # a failed pair now and then
                    r = int(rng.integers(2))
                    left = sorted(set(range(n)) - scene.removed - {scene.target})
                    if left:
                        scene = scene.with_failed(r, int(rng.choice(left)))
    tgraph.clear_caches()
    assert checked > 30


def test_stack_words_are_the_sets_words_row_by_row():
    from dual_retrieval_env.tgraph import sets

    for w, masks in ((1, (0, 5, 2**63 + 7)), (2, (0, 2**70 + 3, 5)), (1, ())):
        got = sets.stack_words(masks, w)
        assert got.dtype == np.uint64 and got.shape == (len(masks), w)
        assert [sets.from_words(row) for row in got] == list(masks)

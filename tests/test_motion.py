"""Tests of the motion layer: validity, failures with reasons, determinism, execution."""

import numpy as np
import pytest
from motion_world import motion_world

from dual_retrieval_env import motion
from dual_retrieval_env.arm import time_parameterisation as tp
from dual_retrieval_env.motion import MotionPlanner, Trajectory
from dual_retrieval_env.motion import robots as R
from dual_retrieval_env.sim.client import Sim
from dual_retrieval_env.world.scene import DEFAULT_ROBOTS, Scene, SceneObject, Shelf

ROBOTS = DEFAULT_ROBOTS  # the default layout (its capability map ships)


def _close(a, b, atol=1e-9):
    np.testing.assert_allclose(a, b, atol=atol)


OBJS = (
    SceneObject(-0.2, 0.30, 0.03, 0.22),  # 0: reachable by robot 0 from the front
    SceneObject(0.25, 0.25, 0.035, 0.22),  # 1
    SceneObject(0.05, 0.10, 0.03, 0.21),  # 2
)


@pytest.fixture(scope="module")
def world():
    yield from motion_world(Scene(Shelf(), ROBOTS, OBJS, 1))


def _fine_collisions(sim, arms, tm, scene, sub=4):
    """Re-check every trajectory at ``sub`` x finer resolution, zero margin (penetration only)."""
    arm = arms[tm.robot]
    body = sim.object_body(tm.obj)
    bad = []
    for tr in tm.actions:
        arm.release()
        if tr.carry is not None:
            arm.set_q(tr.q[0])
            arm.attach(body, tr.carry_drop)
        for a, b in zip(tr.q[:-1], tr.q[1:]):
            for s in np.linspace(0, 1, sub, endpoint=False):
                arm.set_q(a + s * (b - a))
                for ba, la, bb, _lb, d in sim.contacts_fast([arm.body, body], margin=-1e-4):
                    if bb == body or ba == body and bb == arm.body or ba == bb == arm.body:
                        continue  # the handled object itself, and self contacts (checked by pybullet pairs)
                    if ba == body and bb == sim.bodies["shelf"] and d > -1.5e-3:
                        continue  # the grasped object still standing on the floor: IK puts the hand within 1 mm
                    bad.append((tr.action, ba, la, bb, d))
    arm.release()
    arm.reset()
    sim.set_scene(scene, keep=())
    return bad


def test_task_is_complete_and_continuous(world):
    sim, arms, planner, scene = world
    tm = planner.plan_task(scene, 0, 0)
    assert tm.ok, tm.reason
    assert [a.action for a in tm.actions] == ["pick", "standby", "place", "standby"]
    arm = arms[0]
    _close(tm.actions[0].q[0], arm.standby_q)
    _close(tm.actions[-1].q[-1], arm.standby_q)
    for a, b in zip(tm.actions[:-1], tm.actions[1:]):
        _close(a.q[-1], b.q[0])
    for tr in tm.actions:
        assert tr.q.shape[1] == 7 and len(tr.t) == len(tr.q) and tr.t[0] == 0
        assert np.all(np.diff(tr.t) > 0)
    # gripper times from the finger travel (radius 0.03: 6 mm at 0.05 m/s)
    assert tm.actions[0].duration == pytest.approx(tm.actions[0].t[-1] + tp.close_time(OBJS[0].radius))
    assert tm.actions[2].duration == pytest.approx(tm.actions[2].t[-1] + tp.open_time(OBJS[0].radius))
    assert tm.actions[0].hold == pytest.approx(0.12) and tm.actions[1].hold == 0.0
    assert tm.actions[1].carry == 0 and tm.actions[2].carry == 0 and tm.actions[0].carry is None
    assert tm.collision_checks > 0 and tm.ik_calls > 0
    # the grasp puts the grasp frame on the object's axis at the grasp height
    arm.set_q(tm.actions[0].q[-1])
    _close(arm.ee_position(), [OBJS[0].x, OBJS[0].y, R.grasp_height(OBJS[0].height)], atol=5e-3)
    arm.reset()


def test_trajectories_are_collision_free_at_finer_resolution(world):
    sim, arms, planner, scene = world
    for obj, robot in ((0, 0), (1, 1), (2, 1)):
        tm = planner.plan_task(scene, robot, obj)
        assert tm.ok, (obj, robot, tm.reason)
        assert _fine_collisions(sim, arms, tm, scene) == []


def _assert_within_limits(tr, vs, acs):
    """Rest to rest, finite-difference velocities and accelerations within the scaled datasheet limits."""
    q, t = tr.q, tr.t
    assert t[0] == 0 and np.all(np.diff(t) > 0)
    np.testing.assert_array_equal(tr.qd[0], 0.0)
    np.testing.assert_array_equal(tr.qd[-1], 0.0)
    v = np.diff(q, axis=0) / np.diff(t)[:, None]
    assert np.all(np.abs(v) <= tp.PANDA_VMAX * vs * (1 + 1e-9))
    if len(q) > 2:
        a = 2 * np.diff(v, axis=0) / (t[2:] - t[:-2])[:, None]
        assert np.all(np.abs(a) <= tp.PANDA_AMAX * acs * 1.01)


@pytest.mark.parametrize("vs, acs", [(1.0, 1.0), (0.3, 0.1)])
def test_planned_task_respects_datasheet_limits(world, vs, acs):
    sim, arms, planner, scene = world
    scaled = MotionPlanner(sim, arms, speed=vs, accel_scaling=acs)
    tm = scaled.plan_task(scene, 1, 1)
    assert tm.ok, tm.reason
    assert len(tm.actions) == 4
    for tr in tm.actions:
        _assert_within_limits(tr, vs, acs)


def test_speed_scales_durations(world):
    sim, arms, planner, scene = world
    slow = MotionPlanner(sim, arms, speed=0.5)
    a, b = planner.plan_task(scene, 0, 0), slow.plan_task(scene, 0, 0)
    for x, y in zip(a.actions, b.actions):
        np.testing.assert_array_equal(x.q, y.q)
        # half the velocity, same acceleration: longer, at most twice as long
        assert x.t[-1] < y.t[-1] <= 2 * x.t[-1] + 1e-9
        assert y.hold == x.hold  # the gripper is not scaled


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"speed": 0.0}, "speed"),
        ({"speed": 1.5}, "speed"),
        ({"accel_scaling": -1.0}, "accel_scaling"),
        ({"accel_scaling": 2.0}, "accel_scaling"),
    ],
)
def test_scaling_factors_are_validated(world, kwargs, name):
    sim, arms, _, _ = world
    with pytest.raises(ValueError, match=name):
        MotionPlanner(sim, arms, **kwargs)


def test_grasp_time_override(world):
    sim, arms, planner, scene = world
    fixed = MotionPlanner(sim, arms, grasp_time=0.5)
    tm = fixed.plan_task(scene, 0, 0)
    assert tm.actions[0].hold == 0.5 and tm.actions[2].hold == 0.5


def test_same_task_twice_is_identical(world):
    sim, arms, planner, scene = world
    first = planner.plan_task(scene, 1, 2, approach_from=(0.2, -0.1))
    planner.plan_task(scene, 0, 0)  # other queries in between
    second = planner.plan_task(scene, 1, 2, approach_from=(0.2, -0.1))
    assert first.ok and second.ok
    for a, b in zip(first.actions, second.actions):
        np.testing.assert_array_equal(a.q, b.q)
        np.testing.assert_array_equal(a.t, b.t)
        assert a.duration == b.duration
    assert first.collision_checks == second.collision_checks


def test_rrt_is_deterministic_and_valid(world):
    """A joint-space wall forces RRTConnect; same query, same path."""
    sim, arms, planner, scene = world
    arm = arms[0]
    planner._prepare(scene)
    q0 = arm.standby_q.copy()
    q1 = q0.copy()
    q1[0] -= 0.8

    def check(q):  # forbid a slab across joint 1 unless joint 2 is raised
        return planner.valid(arm, q) and not (abs(q[0] - (q0[0] - 0.4)) < 0.1 and q[1] > -1.0)

    p1 = planner._connect(arm, check, q0, q1, "test:rrt")
    planner._connect(arm, check, q1, q0, "test:other")
    p2 = planner._connect(arm, check, q0, q1, "test:rrt")
    assert planner._rrt
    np.testing.assert_array_equal(p1, p2)
    assert all(check(q) for q in p1)
    _close(p1[0], q0)
    _close(p1[-1], q1)
    arm.reset()


def test_motion_into_wall_fails_with_reason(world):
    sim, arms, planner, _ = world
    scene = Scene(Shelf(), ROBOTS, (SceneObject(-0.49, 0.25, 0.03, 0.2),), 0)
    planner.reset(scene)
    # Along the side wall from the opening: the hand (0.104 m either side of the
    # grasp point) would have to pass through the wall.
    tm = planner.plan_task(scene, 0, 0, approach_from=(-0.49, -0.10))
    assert not tm.ok and tm.actions == ()
    assert tm.reason.startswith(("collision", "ik_failed")), tm.reason
    # Sideways, through the wall itself: no way in through the opening at all.
    tm = planner.plan_task(scene, 0, 0, approach_from=(-0.80, 0.25))
    assert not tm.ok and tm.reason.startswith("approach"), tm.reason
    planner.reset(world[3])


def test_the_hand_comes_in_level_along_the_approach_line(world):
    # The arm may not reach over the clutter: every sample of the way in, from just
    # outside the opening to the grasp, keeps the grasp frame within LINE_TOL of the
    # straight line at the grasp height (the corridor the T-graph tests).
    sim, arms, planner, scene = world
    planner.reset(scene)
    tm = planner.plan_task(scene, 0, 0)
    assert tm.ok, tm.reason
    arm, o = arms[0], scene.objects[0]
    z = R.grasp_height(o.height)
    base = np.asarray(scene.robots[0])
    a = (np.array([o.x, o.y]) - base) / np.linalg.norm(np.array([o.x, o.y]) - base)
    inside = []
    for q in tm.actions[0].q:
        arm.set_q(q)
        p = arm.ee_position()
        if p[1] > 0.0:  # inside the shelf
            inside.append(p)
            off = np.array([p[0] - o.x, p[1] - o.y])
            assert abs(off[0] * a[1] - off[1] * a[0]) < motion.LINE_TOL + 1e-3
            assert abs(p[2] - z) < motion.LINE_TOL + 1e-3
    assert len(inside) > 10
    arm.reset()


def test_motion_through_another_object_fails(world):
    sim, arms, planner, _ = world
    target = SceneObject(-0.2, 0.30, 0.03, 0.22)
    free = Scene(Shelf(), ROBOTS, (target,), 0)
    # a tall cylinder on the approach line from the robot base, 0.15 m before the target
    u = np.array([target.x - ROBOTS[0][0], target.y - ROBOTS[0][1]])
    bx, by = np.array([target.x, target.y]) - 0.15 * u / np.linalg.norm(u)
    blocked = Scene(Shelf(), ROBOTS, (target, SceneObject(float(bx), float(by), 0.035, 0.24)), 0)
    planner.reset(free)
    assert planner.plan_task(free, 0, 0).ok  # control: same task without the blocker
    planner.reset(blocked)
    tm = planner.plan_task(blocked, 0, 0)
    assert not tm.ok and tm.reason.startswith("collision")
    planner.reset(world[3])


def test_execute_places_object_upright_in_slot(world):
    sim, arms, planner, scene = world
    planner.reset(scene)
    tm = planner.plan_task(scene, 0, 0)
    planner.execute(scene, tm)
    pos, quat = sim.get_pose(sim.object_body(0))
    slot = R.slot_positions(scene, 0)[tm.slot]
    _close(pos[:2], slot, atol=1e-9)
    assert Sim.matrix_from_quat(quat)[2, 2] == pytest.approx(1.0)
    _close(arms[0].q(), arms[0].standby_q)
    after = scene.without(0)
    tm2 = planner.plan_task(after, 0, 2)  # the world still works; object 0 stays in its slot
    assert sim.object_body(0) is not None
    _close(sim.get_pose(sim.object_body(0))[0][:2], slot, atol=1e-9)
    # Object 2 stands in front, clear of object 0's slot: a full task, rest to rest.
    assert tm2.ok and tm2.reason is None
    assert [a.action for a in tm2.actions] == ["pick", "standby", "place", "standby"]
    _close(tm2.actions[-1].q[-1], arms[0].standby_q)
    assert tm2.slot == tm.slot + 1  # the next free slot: object 0 still holds its own
    planner.reset(scene)


def _reach_into_the_grasp(arms, pick: Trajectory) -> tuple[Trajectory, Trajectory]:
    """Robot 1 reaching in 1 s to where robot 0's hand ends its ``pick``, and robot 1 held at standby."""
    a0, a1 = arms
    a0.set_q(pick.q[-1])
    target = a0.ee_position()
    a0.reset()
    q1 = a1.ik(target + [0.0, -0.05, 0.0], R.side_grasp_quat((target[0] - a1.base[0], target[1] - a1.base[1])))
    assert q1 is not None
    reach = Trajectory(1, "pick", 1, np.stack([a1.standby_q, q1]), np.array([0.0, 1.0]))
    hold = Trajectory(1, "standby", 1, a1.standby_q[None].repeat(2, 0), np.array([0.0, 0.1]))
    return reach, hold


def test_conflict_detects_arm_against_arm(world):
    sim, arms, planner, scene = world
    a0, a1 = arms
    hold0 = Trajectory(0, "standby", 0, a0.standby_q[None].repeat(2, 0), np.array([0.0, 0.1]))
    hold1 = Trajectory(1, "standby", 1, a1.standby_q[None].repeat(2, 0), np.array([0.0, 0.1]))
    assert not planner.conflict(hold0, hold1)
    # robot 1 reaching to where robot 0's hand is at the end of its pick
    tm = planner.plan_task(scene, 0, 0)
    reach1, _ = _reach_into_the_grasp(arms, tm.actions[0])
    assert planner.conflict(tm.actions[0], reach1)
    assert not planner.conflict(tm.actions[0], hold1)
    _close(a0.q(), a0.standby_q)  # state restored


def test_held_grasp_pose_conflicts_like_a_motion(world):
    """A wait's held pose (schedule.Hold) is checked as a one-sample trajectory."""
    from dual_retrieval_env.mmas.executors import _trajectory
    from dual_retrieval_env.mmas.schedule import Hold

    sim, arms, planner, scene = world
    a0, a1 = arms
    tm = planner.plan_task(scene, 0, 0)
    pick, carry_out = tm.actions[:2]
    held = _trajectory(Hold(pick, carry_out))
    _close(held.q, pick.q[-1:])
    assert held.t.tolist() == [0.0] and held.carry == 0 and held.carry_drop == carry_out.carry_drop
    reach1, hold1 = _reach_into_the_grasp(arms, pick)
    assert planner.conflict(held, reach1)
    assert not planner.conflict(held, hold1)
    _close(a0.q(), a0.standby_q)


def test_a_thin_obstacle_planted_on_a_planned_path_is_caught(world):
    # The certificates' quality bar: no check may be skipped that would pass a colliding
    # motion. A 3 mm plate is planted where the hand passes a fifth of the way
    # through the pick (in front of the shelf, on the way down from standby). The old
    # path must now fail the planner's own check, and the new plan must go round the
    # plate: re-checked 8x finer than planned, no sample touches it.
    sim, arms, planner, scene = world
    planner.reset(scene)
    tm = planner.plan_task(scene, 0, 0)
    assert tm.ok, tm.reason
    pick = tm.actions[0]
    arm = arms[0]
    arm.set_q(pick.q[len(pick.q) // 5])
    hand = sim.link_pose(arm.body, R.HAND_LINK)[0]
    plate = sim._box_body([(hand, (0.0015, 0.02, 0.02))], (1.0, 0.0, 0.0, 1.0))
    try:
        planner.reset(scene)
        assert not all(planner.valid(arm, q) for q in pick.q), "the plate must lie on the old path"
        again = planner.plan_task(scene, 0, 0)
        assert again.ok, again.reason
        assert not np.allclose(again.actions[0].q[: len(pick.q)], pick.q[: len(again.actions[0].q)])
        for tr in again.actions:
            for a, b in zip(tr.q[:-1], tr.q[1:]):
                for s in np.linspace(0, 1, 8, endpoint=False):
                    arm.set_q(a + s * (b - a))
                    assert not sim.closest(arm.body, plate, 0.0), f"{tr.action} passes through the plate"
    finally:
        sim._p.removeBody(plate)
        planner.reset(scene)


def test_conflict_at_an_offset_checks_only_the_window_both_run(world):
    """Continuous time: b started ``offset`` s after a, compared where both run."""
    from dual_retrieval_env.motion.kinematic_execution import _times

    sim, arms, planner, scene = world
    a0, a1 = arms
    tm = planner.plan_task(scene, 0, 0)
    pick = tm.actions[0]
    reach1, hold1 = _reach_into_the_grasp(arms, pick)
    end = float(pick.t[-1])
    # Both arrive at the grasp point together: they collide in the last second.
    assert planner.conflict(pick, reach1, offset=end - 1.0, span=(end - 1.0, end))
    # The reach is over (robot 1 has left, as far as this pair knows) before the pick arrives.
    assert not planner.conflict(pick, reach1, offset=end - 1.0, span=(end - 1.0, end - 0.999))
    assert not planner.conflict(pick, hold1, offset=0.5, span=(0.5, 0.6))
    # Synchronised steps (no span) sample the union of the stamps, as before.
    assert planner.conflict(pick, reach1) == planner.conflict(pick, reach1, 0.0, None)
    times = _times(np.array([0.0, 1.0, 2.0]), np.array([0.0, 0.5]), 0.25, (0.5, 1.5))
    assert times.tolist() == [0.5, 0.75, 1.0, 1.5]  # a's stamps and b's shifted ones inside, and the ends
    _close(a0.q(), a0.standby_q)

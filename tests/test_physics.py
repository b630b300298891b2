"""motion="physics": the planned schedule executed with stepSimulation (dual_retrieval_env/mmas/physics.py).

Every test runs real PyBullet dynamics; together they take about a minute. Both
schedules run: synchronised steps (v0) and the asynchronous timeline (v1).
"""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from hand_scenes import fig3a

import dual_retrieval_env  # noqa: F401
from dual_retrieval_env.world.scene import Scene

pytestmark = pytest.mark.planned

#: Execution in physics takes at most this factor of the planned makespan (tracking
#: lag and settling; measured about 1.01 on the column scene).
MAX_FACTOR = 1.3
#: The column scene, the arms alternating: o1 by robot 0, o3 by robot 1, the target by robot 0.
ALTERNATING = [(1, 0), (2, 1), (0, 0)]
#: Simulation ticks (1/240 s) of the synchronised column scene: what the executor ran
#: before it could run timelines (the sync execution must not change).
SYNC_COLUMN_TICKS = 4447
#: An asynchronous execution keeps to the timeline's clock: it ends at most this factor
#: past the planned makespan (the arms' last settling).
ASYNC_FACTOR = 1.1


def make(schedule: str = "sync", **kw):
    return gym.make("DualRetrieval-v0", motion="physics", n_objects=7, schedule=schedule, **kw)


def play_column(env) -> dict:
    """The column scene, the arms alternating; the last step's info."""
    env.reset(seed=0, options={"scene": fig3a()})
    for obj, robot in ALTERNATING:
        _, _, terminated, _, info = env.step(env.unwrapped.encode(obj, robot))
        assert not info["dropped"]
    assert terminated
    return info


def with_object(scene: Scene, i: int, **changes) -> Scene:
    objects = list(scene.objects)
    objects[i] = dataclasses.replace(objects[i], **changes)
    return dataclasses.replace(scene, objects=tuple(objects))


@pytest.mark.parametrize("schedule", ["sync", "async"])
def test_column_scene_alternating_arms_succeeds_in_physics(schedule):
    env = make(schedule)
    try:
        m = play_column(env)["metrics"]
        assert m["success"] and m["allocation"] == ALTERNATING and m["turn_takings"] == 2
        assert m["drops"] == 0 and m["toppled"] == 0 and m["displaced"] == 0
        assert m["arm_contacts"] == 0
        factor = MAX_FACTOR if schedule == "sync" else ASYNC_FACTOR
        assert m["makespan"] <= m["execution_time"] <= factor * m["makespan"], m
        if schedule == "sync":
            assert round(m["execution_time"] * 240) == SYNC_COLUMN_TICKS, "the synchronised execution changed"
        else:  # the timeline overlaps the arms where the steps made them wait
            assert env.unwrapped.schedule.parallel_time() > 0
        # The objects really stand in their place slots (on the pedestals), not under the floor.
        ex = env.unwrapped._executor
        ex._restore()
        for obj, _ in ALTERNATING:
            z = ex.sim.get_pose(ex.sim.object_body(obj))[0][2]
            assert abs(z - (0.08 + fig3a().objects[obj].height / 2)) < 0.01
    finally:
        env.close()


def test_async_execution_follows_each_arms_own_start_times():
    """Every interval of the timeline runs from its own start on the simulated clock."""
    env = make("async")
    try:
        starts = []
        env.reset(seed=0, options={"scene": fig3a()})
        ex = env.unwrapped._executor
        ex.dynamics.on_tick = lambda t: starts.append((t, ex.dynamics.hands[0].held, ex.dynamics.hands[1].held))
        play_column(env)
        timeline = env.unwrapped.schedule.timeline
        # Each object is held from the end of its pick to the end of its place, within a tick
        # (grasp and release are the end events of those intervals) and a drop-check period.
        for obj, robot in ALTERNATING:
            pick = next(p for p in timeline if p.kind == "pick" and p.obj == obj)
            place = next(p for p in timeline if p.kind == "place" and p.obj == obj)
            held = [t for t, *hands in starts if hands[robot] == obj]
            assert abs(held[0] - pick.end) < 2 / 240 and place.start < held[-1] <= place.end + 1 / 240
    finally:
        env.close()


@pytest.mark.parametrize("schedule", ["sync", "async"])
def test_low_friction_object_slips_is_a_drop_and_the_env_replans(schedule):
    scene = with_object(fig3a(), 1, friction=0.01)
    env = make(schedule)
    try:
        env.reset(seed=0, options={"scene": scene})
        _, _, terminated, _, info = env.step(env.unwrapped.encode(1, 0))
        assert info["dropped"] and not terminated
        assert 1 in info["scene"].present, "the dropped object is back in the clutter"
        assert (0, 1) in info["scene"].failed and not info["action_mask"][env.unwrapped.encode(1, 0)]
        assert env.unwrapped.metrics()["drops"] == 1 and env.unwrapped.metrics()["replans"] == 1
        assert env.unwrapped.metrics()["relocated"] == 0
        slots = env.unwrapped._executor.planner.slots
        assert all(1 not in row for row in slots), (
            "its place slot is free again (it is an obstacle, not a placed object)"
        )
        assert env.unwrapped._executor.planner.placed == [0, 0]
        o = info["scene"].objects[1]
        assert (o.x, o.y) != (fig3a().objects[1].x, fig3a().objects[1].y), "its simulated pose is in the scene"
        # The task's place and return are gone from the schedule; the episode goes on.
        assert [kind for _, kind, obj, *_ in env.unwrapped.schedule.gantt() if obj == 1] == ["pick", "standby"]
        info = step_first_valid(env)
        assert not info["dropped"] and env.unwrapped.metrics()["arm_contacts"] == 0
    finally:
        env.close()


def step_first_valid(env) -> dict:
    """Step the first unmasked action; its info."""
    return env.step(int(np.flatnonzero(env.unwrapped.action_masks())[0]))[-1]


def test_weld_holds_what_friction_cannot():
    scene = with_object(fig3a(), 1, friction=0.01)
    env = make(grasp="weld")
    try:
        env.reset(seed=0, options={"scene": scene})
        _, _, _, _, info = env.step(env.unwrapped.encode(1, 0))
        assert not info["dropped"] and 1 not in info["scene"].present
    finally:
        env.close()


def push_and_step(scene: Scene, velocity, obj: int = 3):
    """Reset on ``scene``, push ``obj`` (a scripted contact), relocate o1 with robot 0."""
    env = make()
    try:
        env.reset(seed=0, options={"scene": scene})
        env.unwrapped._executor.push(obj, velocity)
        _, _, terminated, _, info = env.step(env.unwrapped.encode(1, 0))
        return info, {**env.unwrapped.metrics(), "terminated": terminated}
    finally:
        env.close()


def test_pushed_neighbour_is_displaced_in_info_scene():
    # A slender cylinder on a grippy floor tips when pushed (friction decelerates its
    # foot faster than g r / (h / 2)); on a slippery one it slides.
    scene = with_object(fig3a(), 3, friction=0.2)
    info, metrics = push_and_step(scene, (-0.3, 0.0, 0.0))
    before, after = scene.objects[3], info["scene"].objects[3]
    assert 3 in info["scene"].present
    assert np.hypot(after.x - before.x, after.y - before.y) > 0.01 and after.x < before.x
    assert metrics["displaced"] == 1 and metrics["toppled"] == 0


def test_toppled_neighbour_is_taken_out_of_play():
    info, metrics = push_and_step(fig3a(), (-0.6, 0.0, 0.0))
    assert 3 not in info["scene"].present and metrics["toppled"] == 1
    assert info["scene"].target_present and not metrics["terminated"], "the episode goes on without it"


def test_toppled_target_ends_the_episode_as_a_failure():
    info, metrics = push_and_step(fig3a(), (-0.6, 0.0, 0.0), obj=0)
    assert metrics["toppled"] == 1 and metrics["terminated"]
    assert info["metrics"]["success"] is False


@pytest.mark.parametrize("schedule", ["sync", "async"])
def test_same_seed_same_episode_in_physics(schedule):
    runs = []
    for _ in range(2):
        env = gym.make("DualRetrieval-v0", motion="physics", n_objects=5, schedule=schedule)
        try:
            obs, info = env.reset(seed=3)
            done, trace = False, []
            while not done:
                a = int(np.flatnonzero(info["action_mask"])[0])
                obs, r, term, trunc, info = env.step(a)
                trace.append((a, r, info["execution_time"], info["scene"]))
                done = term or trunc
            m = {k: v for k, v in info["metrics"].items() if not k.startswith("planning_time")}
            assert m["arm_contacts"] == 0
            runs.append((trace, m, obs["ee_positions"].tolist()))
        finally:
            env.close()
    assert runs[0] == runs[1]


@pytest.mark.slow
def test_async_physics_at_twenty_objects_keeps_to_the_timeline():
    """Sampled N = 20 scenes, the Search policy: no arm contact, the makespan executed as planned."""
    from baselines import make_policy
    from baselines.bench.instances import sample_instances
    from dual_retrieval_env.episode import play_episode

    env = gym.make("DualRetrieval-v1", motion="physics", n_objects=20)
    try:
        for instance in sample_instances([20], 4, 0):
            m = play_episode(env, make_policy("search"), instance.seed, {"scene": instance.scene}).metrics
            assert m["arm_contacts"] == 0, (instance.episode, m)
            assert m["makespan"] <= m["execution_time"] <= ASYNC_FACTOR * m["makespan"], (instance.episode, m)
    finally:
        env.close()


@pytest.mark.parametrize(
    "field, value, name",
    [("mass", -1.0, "objects[1].mass"), ("mass", 0.0, "objects[1].mass"), ("friction", 0.0, "objects[1].friction")],
)
def test_bad_physics_parameters_raise_naming_the_field(field, value, name):
    d = fig3a().to_dict()
    d["objects"][1][field] = value
    with pytest.raises(ValueError, match=name.replace("[", r"\[").replace("]", r"\]")):
        Scene.from_dict(d)
    d["objects"][1][field] = "heavy"
    with pytest.raises(ValueError, match=name.replace("[", r"\[").replace("]", r"\]")):
        Scene.from_dict(d)


def test_physics_fields_round_trip_and_bad_grasp_raises():
    scene = with_object(fig3a(), 2, mass=0.5, friction=0.4)
    assert Scene.from_dict(scene.to_dict()) == scene
    assert "mass" not in fig3a().to_dict()["objects"][0], "old files keep their fields"
    with pytest.raises(ValueError, match="grasp"):
        make(grasp="glue")


def test_self_collisions_switched_back_give_the_planner_the_same_contacts():
    """Stepping switches the arms' self-collisions off (speed); planning must see them as before."""
    env = make()
    try:
        env.reset(seed=0, options={"scene": fig3a()})
        ex = env.unwrapped._executor
        arm, rng = ex.robots[0], np.random.default_rng(0)
        qs = [rng.uniform(arm.lower, arm.upper) for _ in range(150)]

        def contacts():
            out = []
            for q in qs:
                arm.set_q(q)
                out.append(
                    sorted((a, la, b, lb, round(d, 6)) for a, la, b, lb, d in ex.sim.contacts_fast([arm.body], 0.004))
                )
            return out

        before = contacts()
        ex.dynamics.self_collisions(False)
        off = contacts()
        ex.dynamics.self_collisions(True)
        assert contacts() == before
        assert off != before, "switching off changed something (the test can fail)"
    finally:
        env.close()

"""``motion="physics"``: plan as ``planned`` does, then execute every MMAS step dynamically.

:class:`PhysicsExecutor` is a :class:`~dual_retrieval_env.mmas.executors.PlannedExecutor`
whose tasks are planned by the same motion layer on the same scenes, so the plans, the
conflicts and the schedule are those of ``planned`` mode. What differs is execution:
instead of posing bodies along the trajectories, the schedule's steps are run with
``stepSimulation`` (:class:`~dual_retrieval_env.mmas.dynamic_execution.Dynamics`: torque-limited
tracking, fingers closed under 70 N, objects held by friction), and the scene the
T-graph and ``info["scene"]`` see is read back from the simulated poses.

One pybullet client per env serves both: the planner poses bodies kinematically in it
(plans, conflict checks), so the simulated state is kept in memory (``saveState``)
after every execution and restored before the next one, before a frame is rendered and
before end-effector positions are read.

When steps run: a step is executed once no later task can add an action to it, i.e.
the steps up to the carry-out of the task just added (``Schedule.fixed_steps``); the
rest (its place and return) run with the next task's pick, as MMAS overlaps them, or
at the episode's end. An asynchronous schedule (:class:`~dual_retrieval_env.mmas.timeline.Timeline`)
runs the same way in continuous time: up to ``Timeline.fixed_time`` (when the task's
object has left the shelf, before which nothing changes any more), the rest at the
episode's end, each arm following its own intervals from their own start times
(:meth:`~dual_retrieval_env.mmas.dynamic_execution.Dynamics.run_timeline`).

What is read back after each execution (objects first come to rest, for at most 1 s of
simulated time that does not count as execution time: the robots would not wait). After
a synchronised step every arm stands still; in the middle of a timeline the arms are
moving, so the objects come to rest in a copy of the simulated state (``saveState``),
the arms frozen where they are, and the simulation goes on from the state before it
(no arm is in the shelf then: the next pick waits for the object just carried out to
have left it):

* **drop**: the carried object left the fingers (``dynamics.DROP_DISTANCE``). During
  the pick or the carry-out the task fails: the object stays in the scene where it
  lies, the pair (robot, object) is marked failed (retried after the next relocation),
  the T-graph replans. During the place it is counted only: the object has left the
  shelf. So is a drop in the rest of a carry-out that a timeline runs after the object
  has left the shelf.
* **displaced**: a present object moved more than 1 cm or tilted more than 10 deg; its
  new centre (x, y) goes into the scene, as an upright cylinder.
* **toppled**: tilted more than 45 deg (it lies, or leans on a neighbour). The arms only
  side-grasp upright cylinders, so it cannot be picked: it is taken out of play (its
  body removed, as if an operator cleared it, and the object marked removed in the
  scene) and counted. A toppled target ends the episode as a failure, as does a target
  that left the shelf other than in a hand (a drop in front of the opening).
* an object that fell off the shelf floor is out of play the same way.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from dual_retrieval_env.mmas.executors import PlannedExecutor, TaskOutcome, TaskResult
from dual_retrieval_env.mmas.schedule import Schedule
from dual_retrieval_env.mmas.timeline import Timeline
from dual_retrieval_env.world.scene import Scene

#: An object is displaced when it moved more than this (m) ...
DISPLACED_DISTANCE = 0.01
#: ... or tilted more than this (deg); toppled beyond :data:`TOPPLED_TILT`.
DISPLACED_TILT = 10.0
TOPPLED_TILT = 45.0
#: Objects below this height (m) have fallen off the shelf floor.
FALLEN_Z = -0.05
#: How the carried object is held: by friction and contact (default), or welded to the hand.
GRASPS = ("friction", "weld")


@dataclass
class PhysicsReport:
    """What one execution did to the episode.

    Attributes:
        scene: The scene after it, read from the simulation.
        dropped: The task's own object left the fingers before leaving the shelf.
        drops: Objects that left the fingers (any action).
        displaced: Objects displaced (new poses in ``scene``).
        toppled: Objects toppled (taken out of play).
        fell: Objects that left the shelf other than in a hand (out of play).
        target_lost: The target toppled or left the shelf other than in a hand.
    """

    scene: Scene
    dropped: bool = False
    drops: list[int] = field(default_factory=list)
    displaced: list[int] = field(default_factory=list)
    toppled: list[int] = field(default_factory=list)
    fell: list[int] = field(default_factory=list)
    target_lost: bool = False


class PhysicsExecutor(PlannedExecutor):
    """Planned motions, executed with ``stepSimulation`` (module docs).

    It keeps the episode's tally of what the simulation did and reports it through the
    :class:`~dual_retrieval_env.mmas.executors.Executor` hooks: ``dropped`` and
    ``execution_time`` in every step's info, ``execution_time``, ``drops``,
    ``displaced``, ``toppled``, ``fell`` and ``arm_contacts`` in the episode metrics.
    It runs a synchronised :class:`~dual_retrieval_env.mmas.schedule.Schedule` step by
    step and an asynchronous :class:`~dual_retrieval_env.mmas.timeline.Timeline` by
    time (module docs).

    Attributes:
        dynamics: The stepping engine (its ``time`` is the simulated time).
        execution_time: Simulated seconds of the executed MMAS steps (or timeline) this episode.
        wall_time: Wall-clock seconds spent stepping (real-time factor = execution_time / wall_time).
        drops, displaced, toppled, fell: Counts this episode (objects, per event; :class:`PhysicsReport`).
    """

    def __init__(self, scene: Scene, speed: float, *, grasp: str = "friction", **kwargs) -> None:
        from dual_retrieval_env.mmas.dynamic_execution import Dynamics  # pybullet, only when physics runs

        if grasp not in GRASPS:
            raise ValueError(f"grasp must be one of {list(GRASPS)}, got {grasp!r}")
        super().__init__(scene, speed, **kwargs)
        self.dynamics = Dynamics(self.sim, self.robots, weld=grasp == "weld")
        self._state: int | None = None
        self._done = 0
        self._booked = (0, 0)  # (robot, slot) the last task booked
        self._n_objects = scene.n_objects
        self.execution_time = self.wall_time = 0.0
        self.drops = self.displaced = self.toppled = self.fell = 0

    # -- the simulated state between executions -------------------------------
    def _save(self) -> None:
        self._forget()
        self._state = self.sim.save_state()

    def _restore(self) -> None:
        if self._state is not None:
            self.sim.restore_state(self._state)

    def _forget(self) -> None:
        if self._state is not None and self.sim.is_open:
            self.sim.remove_state(self._state)
        self._state = None

    # -- Executor --------------------------------------------------------------
    def reset(self, scene: Scene) -> None:
        """New episode: the scene posed, masses and frictions set, the clock and the counts at 0."""
        from dual_retrieval_env.mmas.dynamic_execution import DEFAULT_FRICTION, DEFAULT_MASS

        self._forget()
        super().reset(scene)
        bodies = {
            body: (o.mass or DEFAULT_MASS, o.friction or DEFAULT_FRICTION)
            for i, o in enumerate(scene.objects)
            if (body := self.sim.object_body(i)) is not None  # a scene may start with objects removed
        }
        self.dynamics.reset(bodies, {i: o.radius for i, o in enumerate(scene.objects)})
        self._done, self.execution_time, self.wall_time = 0, 0.0, 0.0
        self._n_objects = scene.n_objects
        self.drops = self.displaced = self.toppled = self.fell = 0
        self._save()

    def execute(
        self, schedule: Schedule | Timeline, scene: Scene, robot: int, obj: int, outcome: TaskOutcome
    ) -> TaskResult:
        """Book the task's place slot (as ``planned`` does), run what no later task can change.

        The task fails (``TaskResult.failed``, ``info["dropped"]``) when its object left
        the fingers before it left the shelf: the object stays where it lies in the
        result's scene, and its place slot is free again.
        """
        self._book(robot, obj, outcome.task_motion.slot)
        return self._result(self._advance(schedule, scene, obj))

    def finish(self, schedule: Schedule | Timeline, scene: Scene) -> TaskResult:
        """The episode ended: run the rest of the schedule (the last place and return)."""
        return self._result(self._advance(schedule, scene, None, final=True))

    def info(self) -> dict[str, Any]:
        """``dropped`` (False unless this step's task was dropped) and ``execution_time`` so far."""
        return {"dropped": False, "execution_time": self.execution_time}

    def metrics(self) -> dict[str, Any]:
        """The simulated execution time and the counts of what the simulation did.

        ``arm_contacts`` counts the simulation ticks with an arm touching another arm
        or what another arm holds (:attr:`Dynamics.arm_contacts
        <dual_retrieval_env.mmas.dynamic_execution.Dynamics.arm_contacts>`); 0 in a
        correct execution.
        """
        return {
            "execution_time": self.execution_time,
            "drops": self.drops,
            "displaced": self.displaced,
            "toppled": self.toppled,
            "fell": self.fell,
            "arm_contacts": self.dynamics.arm_contacts,
        }

    def _book(self, robot: int, obj: int, slot: int) -> None:
        """Book ``robot``'s place ``slot`` for ``obj`` in the simulated state."""
        self._restore()
        planner = self.planner
        old = planner.slots[robot][slot]
        if old is not None and old != obj:  # long placed: cleared away, as in planned mode
            self.sim.remove_object(old)
        planner.slots[robot][slot] = obj
        planner.placed[robot] += 1
        self._booked = (robot, slot)
        self._save()

    def _result(self, report: PhysicsReport) -> TaskResult:
        """Count what one execution did; the env's view of it."""
        self.drops += len(report.drops)
        self.displaced += len(report.displaced)
        self.toppled += len(report.toppled)
        self.fell += len(report.fell)
        return TaskResult(report.scene, report.dropped, report.target_lost, {"dropped": report.dropped})

    def _advance(
        self, schedule: Schedule | Timeline, scene: Scene, obj: int | None, final: bool = False
    ) -> PhysicsReport:
        """Run what no later task can change (all of it if ``final``) and read the world back.

        Args:
            schedule: The episode's schedule (its last task is ``obj``'s, when given).
            scene: The scene before ``obj`` was relocated.
            obj: The task's object (None: no new task, e.g. at the end).
            final: Run everything that remains.
        """
        self._restore()
        wall = time.perf_counter()
        self.dynamics.self_collisions(False)
        try:
            drops = self._run(schedule, final)
            lost_in_shelf = obj is not None and any(o == obj and kind != "place" for o, kind in drops)
            if lost_in_shelf:  # the slot was booked for nothing: the object is back in the clutter
                robot, slot = self._booked
                self.planner.slots[robot][slot] = None
                self.planner.placed[robot] -= 1
            after = scene if lost_in_shelf or obj is None else scene.after_relocation(obj)
            bodies = [b for i in after.present if (b := self.sim.object_body(i)) is not None]
            poses = self._rest_poses(bodies, copy=isinstance(schedule, Timeline) and not final)
        finally:
            self.dynamics.self_collisions(True)
        self.wall_time += time.perf_counter() - wall
        report = self._observe(after, [o for o, _ in drops], lost_in_shelf, poses)
        self._save()
        return report

    def _run(self, schedule: Schedule | Timeline, final: bool) -> list[tuple[int, str]]:
        """Step the simulation through what is fixed of ``schedule`` (all if ``final``); the drops."""
        drops: list[tuple[int, str]] = []
        if isinstance(schedule, Timeline):
            until = None if final else schedule.fixed_time
            result = self.dynamics.run_timeline(schedule.timeline, until, self.sim.object_body)
            self.execution_time += result.duration
            return result.dropped
        upto = len(schedule.steps) if final else schedule.fixed_steps
        for k in range(self._done, upto):
            result = self.dynamics.run_step(schedule.steps[k].actions, self.sim.object_body)
            self.execution_time += result.duration
            drops += result.dropped
        self._done = upto
        return drops

    def _rest_poses(self, bodies: list[int], copy: bool) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        """Every object's pose once ``bodies`` came to rest (module docs), by object index.

        Args:
            bodies: The bodies to wait for (the present objects').
            copy: Let them come to rest in a copy of the state, the arms frozen, and go
                on from the state before (the arms are moving); else in the simulation.
        """
        state, clock = (self.sim.save_state(), self.dynamics.time) if copy else (None, 0.0)
        self.dynamics.settle_objects(bodies, freeze=copy)
        poses = {
            i: self.sim.get_pose(body) for i in range(self._n_objects) if (body := self.sim.object_body(i)) is not None
        }
        if state is not None:
            self.sim.restore_state(state)
            self.sim.remove_state(state)
            self.dynamics.time = clock
        return poses

    def push(self, obj: int, velocity: tuple[float, float, float]) -> None:
        """A scripted contact: give object ``obj`` a velocity (m/s) in the simulated state.

        It takes effect when the next steps run (the next :meth:`execute` or
        :meth:`finish`), and what it does to the clutter is read back like any other
        displacement.
        """
        body = self.sim.object_body(obj)
        if body is None:
            raise ValueError(f"object {obj} has no body in the simulation")
        self._restore()
        self.sim.set_base_velocity(body, velocity)
        self._save()

    def render(self, scene: Scene) -> np.ndarray:
        """A frame of the simulated state."""
        self._restore()
        return super().render(scene)

    def ee_positions(self, scene: Scene) -> np.ndarray:
        """Simulated end-effector positions."""
        self._restore()
        return super().ee_positions(scene)

    def close(self) -> None:
        """Disconnect the simulator (idempotent)."""
        self._forget()
        super().close()

    # -- reading the world back -------------------------------------------------
    def _observe(
        self, scene: Scene, drops: list[int], dropped: bool, poses: dict[int, tuple[np.ndarray, np.ndarray]]
    ) -> PhysicsReport:
        """What the execution did, from the objects' ``poses`` at rest (:meth:`_rest_poses`)."""
        report = PhysicsReport(scene, dropped=dropped, drops=drops)
        moved: dict[int, tuple[float, float]] = {}
        gone: set[int] = set()
        for i in sorted(scene.present):
            o = scene.objects[i]
            if i not in poses:
                raise RuntimeError(f"object {i} is in the scene but has no body in the simulation")
            pos, quat = poses[i]
            axis = self.sim.matrix_from_quat(quat)[:, 2]
            tilt = math.degrees(math.acos(min(1.0, abs(float(axis[2])))))
            fell = pos[2] < FALLEN_Z or not _inside(scene, pos)
            if tilt > TOPPLED_TILT or fell:  # out of play (module docs)
                (report.fell if fell else report.toppled).append(i)
                gone.add(i)
                self.sim.remove_object(i)
            elif math.dist(pos[:2], (o.x, o.y)) > DISPLACED_DISTANCE or tilt > DISPLACED_TILT:
                moved[i] = (float(pos[0]), float(pos[1]))
                if i not in drops:
                    report.displaced.append(i)
        for i in set(drops) - scene.present:  # dropped outside the shelf: gone if it fell off the tables too
            if i in poses and poses[i][0][2] < FALLEN_Z:
                self.sim.remove_object(i)
        report.target_lost = scene.target in gone
        report.scene = _updated(scene, moved, gone)
        return report


def _inside(scene: Scene, pos: np.ndarray) -> bool:
    """Whether a centre lies over the shelf floor."""
    hw = scene.shelf.width / 2
    return -hw <= pos[0] <= hw and 0.0 <= pos[1] <= scene.shelf.depth


def _updated(scene: Scene, moved: dict[int, tuple[float, float]], gone: set[int]) -> Scene:
    """``scene`` with objects moved (as upright cylinders at their new centres) and ``gone`` removed.

    A centre is kept inside the shelf by the radius, and a moved cylinder that would
    overlap a present one (a leaning cylinder's centre) is pushed out along the line
    between the centres: the scene's rule that present cylinders do not overlap.
    """
    objects = list(scene.objects)
    hw, depth = scene.shelf.width / 2, scene.shelf.depth
    present = sorted(scene.present - gone)
    for i, (x, y) in moved.items():
        o = objects[i]
        x, y = min(max(x, -hw + o.radius), hw - o.radius), min(max(y, o.radius), depth - o.radius)
        for j in present:
            if j == i:
                continue
            p = objects[j]
            d = math.dist((x, y), (p.x, p.y))
            need = o.radius + p.radius + 1e-6
            if d < need:
                ux, uy = ((x - p.x) / d, (y - p.y) / d) if d > 1e-9 else (0.0, -1.0)
                x, y = p.x + ux * need, p.y + uy * need
        objects[i] = replace(o, x=x, y=y)
    removed = scene.removed | gone
    return Scene(scene.shelf, scene.robots, tuple(objects), scene.target, frozenset(removed), scene.failed)

"""How the env carries out relocation tasks: the executors' interface, geometry only, planned arms.

``GeometricExecutor`` (``motion="geometric"``) takes durations from the fitted
:class:`~dual_retrieval_env.mmas.time_model.TimeModel`; nothing moves and no simulator is
started until a frame is rendered. ``PlannedExecutor`` (``motion="planned"``)
plans the pick / standby / place / standby joint trajectories with the motion
layer, moves the PyBullet bodies along them, and supplies the arm-against-arm
conflict predicate to the sequencer. ``PhysicsExecutor``
(:mod:`~dual_retrieval_env.mmas.physics`, ``motion="physics"``) plans as
``PlannedExecutor`` and runs the schedule in a dynamic simulation.

All three implement :class:`Executor`, and the env calls the same hooks in every mode:
:meth:`~Executor.plan` a task, add it to the schedule, :meth:`~Executor.execute` it
and take the next scene from the :class:`TaskResult`, :meth:`~Executor.finish` when the
episode ends, and merge :meth:`~Executor.info` and :meth:`~Executor.metrics` into its
own. What a mode adds (physics: drops, simulated time) stays inside its executor, so the
env and the policies see the same spaces in every mode. Frames come from one
:class:`SceneView` (a simulator showing the scene, the arms at standby).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np

from dual_retrieval_env import tgraph
from dual_retrieval_env.mmas.schedule import Action, Hold, Schedule
from dual_retrieval_env.mmas.time_model import TimeModel, actions_conflict, actions_conflict_at, task_motions
from dual_retrieval_env.world.scene import Scene


@dataclass(frozen=True)
class TaskOutcome:
    """What planning one task produced.

    Attributes:
        ok: Whether motions were found (always True in geometric mode).
        reason: Why planning failed, else None.
        durations: Durations of pick, standby, place, standby (s).
        motions: Per-action motion payloads for the conflict predicate, or None.
        collision_checks: Collision queries spent.
        used_rrt: Whether RRTConnect was needed.
        task_motion: The motion layer's full result (planned mode), for execution.
        shelf_exit: When the object has left the shelf, in seconds into the carry-out
            (the asynchronous shelf rule); None: at the carry-out's end.
    """

    ok: bool
    reason: str | None
    durations: tuple[float, ...] = ()
    motions: tuple[Any, ...] | None = None
    collision_checks: int = 0
    used_rrt: bool = False
    task_motion: Any = None
    shelf_exit: float | None = None


@dataclass(frozen=True)
class TaskResult:
    """What carrying out a task (or the rest of an episode's schedule) did to the episode.

    Attributes:
        scene: The scene after it: the state the T-graph plans on next and ``info["scene"]``.
        failed: The task did not happen after all, though it was planned and executed
            (physics: the object slipped from the fingers inside the shelf). The env
            takes it out of the schedule and marks the pair failed, as after a motion
            failure; the object stays in ``scene`` where it lies.
        target_lost: The target left play other than in a hand (physics: it toppled or
            fell); the episode ends as a failure.
        info: Per-step info keys of this step, over those of :meth:`Executor.info`.
    """

    scene: Scene
    failed: bool = False
    target_lost: bool = False
    info: dict[str, Any] = field(default_factory=dict)


class Executor(Protocol):
    """How the env carries out relocation tasks (``motion="geometric"``, ``"planned"`` or ``"physics"``).

    The env owns the schedule and the scene: an executor reads them and reports what
    changed in a :class:`TaskResult`.
    """

    def reset(self, scene: Scene) -> None:
        """Start a new episode on ``scene``."""

    def plan(self, scene: Scene, robot: int, obj: int) -> TaskOutcome:
        """Durations (and motions) of task (robot, obj), or why it cannot be done."""

    def execute(self, schedule: Schedule, scene: Scene, robot: int, obj: int, outcome: TaskOutcome) -> TaskResult:
        """Carry out a planned task (``outcome.ok``), the last one of ``schedule``; ``scene`` is from before it."""

    def finish(self, schedule: Schedule, scene: Scene) -> TaskResult:
        """The episode has ended: carry out what remains of ``schedule``."""

    def info(self) -> dict[str, Any]:
        """Info keys this mode adds to every step (their values when no task was executed)."""

    def metrics(self) -> dict[str, Any]:
        """Episode metrics this mode adds to ``info["metrics"]``."""

    def conflict(self, a: Action, b: Action) -> bool:
        """Whether two robots' actions started together collide (the synchronised schedule's predicate)."""

    def conflict_at(self, a: Action, start_a: float, b: Action, start_b: float) -> bool:
        """Whether two robots' actions collide while both run, started at these times (the timeline's)."""

    def ee_positions(self, scene: Scene) -> np.ndarray:
        """(R, 3) end-effector positions at decision time."""

    def render(self, scene: Scene) -> np.ndarray:
        """An RGB frame of the current state."""

    def close(self) -> None:
        """Release the simulator, if any (idempotent)."""


class SceneView:
    """The one renderer: a DIRECT (or GUI) simulator showing a scene from a fixed camera.

    Attributes:
        camera: Which of the fixed cameras frames are taken from (``Sim.render_rgb``).
        sim: The simulator.
        robots: Its arms, re-based and at standby on every :meth:`reset`.
    """

    def __init__(self, scene: Scene, gui: bool = False, render_size=(640, 480), camera: str = "front") -> None:
        from dual_retrieval_env.motion.robots import make_robots
        from dual_retrieval_env.sim.client import Sim

        self.sim = Sim(scene.shelf, gui=gui)
        self.robots = make_robots(self.sim, scene)
        self.render_size = tuple(render_size)
        self.camera = camera

    def reset(self, scene: Scene) -> None:
        """Show ``scene``, the arms re-based and at standby."""
        self.sim.set_scene(scene)
        for r, arm in enumerate(self.robots):
            arm.set_base(scene.robots[r])
            arm.reset()

    def frame(self) -> np.ndarray:
        """An RGB frame of what the simulator shows now."""
        width, height = self.render_size
        return self.sim.render_rgb(width, height, self.camera)

    def close(self) -> None:
        """Disconnect the simulator (idempotent)."""
        self.sim.close()


class ExecutorBase:
    """The defaults of :class:`Executor`'s episode hooks: what was planned is what happens.

    A task never fails once planned (:meth:`execute` returns the scene of
    :meth:`Scene.after_relocation`, the transition the planners simulate too), nothing is
    left to run when the episode ends, and the mode adds no info keys or metrics.
    :class:`~dual_retrieval_env.mmas.physics.PhysicsExecutor` overrides all of them.
    """

    def finish(self, schedule: Schedule, scene: Scene) -> TaskResult:
        """Nothing remains to run: the scene stays as it is."""
        return TaskResult(scene)

    def info(self) -> dict[str, Any]:
        """No info keys of its own."""
        return {}

    def metrics(self) -> dict[str, Any]:
        """No metrics of its own."""
        return {}


class GeometricExecutor(ExecutorBase):
    """Geometry-only execution with the fitted time model."""

    def __init__(
        self, speed: float, time_model: TimeModel | None = None, render_size=(640, 480), camera: str = "front"
    ) -> None:
        self.speed = speed
        self.time_model = time_model or TimeModel()
        self._render_size, self._camera = render_size, camera
        self._view: SceneView | None = None  # built lazily, only to render
        self._slots: list[int] = []
        self._scene: Scene | None = None
        self._standby: np.ndarray | None = None  # the episode's standby points (its layout's)

    def reset(self, scene: Scene) -> None:
        """Start a new episode on ``scene``."""
        self._slots = [0] * scene.num_robots
        # The standby points are fixed by the layout: made again only when it changed.
        if self._scene is None or scene.robots != self._scene.robots or scene.shelf != self._scene.shelf:
            self._standby = np.array([self.time_model.standby_point(scene, r) for r in range(scene.num_robots)])
        self._scene = scene  # the bases, for the conflict rule
        if self._view is not None:
            self._view.reset(scene)

    def plan(self, scene: Scene, robot: int, obj: int) -> TaskOutcome:
        """Durations of task (robot, obj) from the time model, and the payloads of
        :func:`~dual_retrieval_env.mmas.time_model.task_motions` (the pick's entry x, for
        :meth:`conflict`; the carry-out, place and return legs with the place slot, for
        :meth:`conflict_at`)."""
        durations, out = self.time_model.task_timing(scene, robot, obj, self._slots[robot], self.speed)
        return TaskOutcome(True, None, durations, task_motions(scene, robot, obj, self._slots[robot]), shelf_exit=out)

    def execute(self, schedule: Schedule, scene: Scene, robot: int, obj: int, outcome: TaskOutcome) -> TaskResult:
        """Nothing moves; only the robot's next place slot advances."""
        self._slots[robot] += 1
        if self._view is not None:
            self._view.sim.set_scene(scene.without(obj))
        return TaskResult(scene.after_relocation(obj))

    def conflict(self, a: Action, b: Action) -> bool:
        """The time model's rule (:func:`~dual_retrieval_env.mmas.time_model.pick_conflict`): a pick and the other
        robot's place or return from its slot, when the pick enters on that robot's side."""
        return actions_conflict(self._scene, a, b)

    def conflict_at(self, a: Action, start_a: float, b: Action, start_b: float) -> bool:
        """The time model's time-window rule: the two actions conflict when each is in the other's
        way at the same time (:func:`~dual_retrieval_env.mmas.time_model.actions_conflict_at`)."""
        return actions_conflict_at(self._scene, a, start_a, b, start_b)

    def ee_positions(self, scene: Scene) -> np.ndarray:
        """Every robot is at its standby point when a decision is made."""
        if self._standby is None or self._scene is None or scene.robots != self._scene.robots:
            return np.array([self.time_model.standby_point(scene, r) for r in range(scene.num_robots)])
        return self._standby.copy()  # the shelf and the bases are the episode's: computed at reset

    def render(self, scene: Scene) -> np.ndarray:
        """A frame of the current scene, arms at standby (starts a DIRECT sim once)."""
        if self._view is None:
            self._view = SceneView(scene, render_size=self._render_size, camera=self._camera)
            self._view.reset(scene)
        self._view.sim.set_scene(scene)
        return self._view.frame()

    def close(self) -> None:
        """Release the render sim if one was started."""
        if self._view is not None:
            self._view.close()
            self._view = None


class PlannedExecutor(ExecutorBase):
    """PyBullet execution: planned, collision-checked arm motions.

    ``speed`` and ``accel_scaling`` are the velocity and acceleration scaling
    factors in (0, 1] over the Panda datasheet limits (see
    :mod:`~dual_retrieval_env.arm.time_parameterisation`).
    """

    def __init__(
        self,
        scene: Scene,
        speed: float,
        *,
        accel_scaling: float = 1.0,
        gui: bool = False,
        render_size=(640, 480),
        camera: str = "front",
        rrt_checks: int = 20000,
        seed: int = 0,
        max_approaches: int = 3,
    ) -> None:
        from dual_retrieval_env.motion import MotionPlanner

        self.view = SceneView(scene, gui=gui, render_size=render_size, camera=camera)
        self.sim, self.robots = self.view.sim, self.view.robots
        self.planner = MotionPlanner(
            self.sim, self.robots, speed=speed, accel_scaling=accel_scaling, rrt_checks=rrt_checks, seed=seed
        )
        self.max_approaches = max_approaches

    def reset(self, scene: Scene) -> None:
        """Re-pose bodies for a new episode (URDFs are not reloaded)."""
        self.planner.reset(scene)

    def plan(self, scene: Scene, robot: int, obj: int) -> TaskOutcome:
        """Plan the four motions of task (robot, obj), trying clear approaches in turn.

        The approaches come from :func:`tgraph.approach_paths` (the hand follows each
        at the grasp height, most arm-friendly first); at most ``max_approaches`` are
        tried, and the failure reason is the first one's. A pair the T-graph blocks
        is tried once, straight in along the robot's bearing.
        """
        paths = tgraph.approach_paths(scene, robot, obj)[: self.max_approaches] or [None]
        checks, used_rrt, first = 0, False, None
        for path in paths:
            motion = self.planner.plan_task(scene, robot, obj, approach_path=path)
            checks += motion.collision_checks
            used_rrt |= motion.used_rrt
            if motion.ok:
                durations = tuple(a.duration for a in motion.actions)
                out = self.planner.shelf_exit(motion.actions[1], float(scene.radii[obj]))
                return TaskOutcome(True, None, durations, tuple(motion.actions), checks, used_rrt, motion, out)
            first = first or motion.reason
        return TaskOutcome(False, first, collision_checks=checks, used_rrt=used_rrt)

    def execute(self, schedule: Schedule, scene: Scene, robot: int, obj: int, outcome: TaskOutcome) -> TaskResult:
        """Move the bodies along the planned trajectories."""
        self.planner.execute(scene, outcome.task_motion)
        return TaskResult(scene.after_relocation(obj))

    def conflict(self, a: Action, b: Action) -> bool:
        """Arm-against-arm collision of two actions started together (a wait: its held pose)."""
        ta, tb = _trajectory(a.motion), _trajectory(b.motion)
        if ta is None or tb is None:
            return False
        return self.planner.conflict(ta, tb)

    def conflict_at(self, a: Action, start_a: float, b: Action, start_b: float) -> bool:
        """Arm-against-arm collision while both actions run, each on its own clock.

        Only the window in which both run is sampled (a wait's held pose lasts as long
        as the wait), ``a``'s configuration at ``t - start_a`` against ``b``'s at
        ``t - start_b``.
        """
        lo, hi = max(start_a, start_b), min(start_a + a.duration, start_b + b.duration)
        ta, tb = _trajectory(a.motion), _trajectory(b.motion)
        if hi <= lo or ta is None or tb is None:
            return False
        return self.planner.conflict(ta, tb, offset=start_b - start_a, span=(lo - start_a, hi - start_a))

    def ee_positions(self, scene: Scene) -> np.ndarray:
        """Current end-effector positions."""
        return np.array([r.ee_position() for r in self.robots])

    def render(self, scene: Scene) -> np.ndarray:
        """An RGB frame from the chosen camera."""
        return self.view.frame()

    def close(self) -> None:
        """Disconnect the simulator (idempotent)."""
        self.view.close()


def _trajectory(payload: Any):
    """The trajectory the conflict check samples: a :class:`Hold` becomes its held pose.

    A held pose is a trajectory of one sample, the last configuration of the action
    before the wait, carrying what the action after it carries at its start (the
    object stays in the hand between the pick and the carry-out standby).
    """
    if not isinstance(payload, Hold):
        return payload
    before, after = payload.before, payload.after
    if before is None or after is None:
        return None
    return replace(
        before, action="wait", q=before.q[-1:], t=np.zeros(1), hold=0.0, carry=after.carry, carry_drop=after.carry_drop
    )


def gui_possible() -> bool:
    """Whether the pybullet GUI can open; if not, warn (naming DISPLAY) that none will open.

    Why a fallback and not an error: pybullet's GUI connect on a machine without a
    display exits the process with no message, and Gymnasium's ``check_env`` makes the
    env in every render mode of ``metadata``, so ``human`` must not fail there.
    """
    from dual_retrieval_env.sim.bullet import display_available  # pybullet is imported only now

    if display_available():
        return True
    warnings.warn(
        "render_mode='human' needs a display and there is none (DISPLAY is unset or does not answer): "
        "the env runs headless (DIRECT) and render() returns None; use render_mode='rgb_array' for frames",
        stacklevel=4,
    )
    return False

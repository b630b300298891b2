"""``DualRetrieval-v0`` and ``-v1``: the Gymnasium environment (one allocation per turn)."""

from __future__ import annotations

import warnings
from collections.abc import Generator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from dual_retrieval_env import observations, tgraph
from dual_retrieval_env.arm.time_parameterisation import check_scaling
from dual_retrieval_env.bank.settings import BankSettings
from dual_retrieval_env.bank.source import AUTO, BankSource
from dual_retrieval_env.mmas.executors import (
    Executor,
    GeometricExecutor,
    PlannedExecutor,
    TaskResult,
    gui_possible,
)
from dual_retrieval_env.mmas.physics import GRASPS, PhysicsExecutor
from dual_retrieval_env.mmas.schedule import Schedule
from dual_retrieval_env.mmas.timeline import Timeline
from dual_retrieval_env.sampling import check_args, finish, scene_stages
from dual_retrieval_env.sim.bodies import CAMERAS
from dual_retrieval_env.world.checks import check_choice, check_int
from dual_retrieval_env.world.pairs import ActionCodec, as_action
from dual_retrieval_env.world.scene import (
    DEFAULT_HEIGHT_RANGE,
    DEFAULT_MAX_ATTEMPTS,
    DEFAULT_MIN_GAP,
    DEFAULT_RADIUS_RANGE,
    DEFAULT_ROBOTS,
    Scene,
    Shelf,
)
from dual_retrieval_env.world.wall_clock import Stopwatch, WallClock

MOTIONS = ("planned", "geometric", "physics")
#: Former names of the motion modes, still accepted with a ``DeprecationWarning``.
MOTION_ALIASES = {"tgraph": "geometric"}
REWARDS = ("makespan", "turn_taking")
INVALID_ACTIONS = ("penalty", "raise")
#: MMAS in synchronised steps (the paper's) or in continuous time (:mod:`~.mmas.timeline`).
SCHEDULES = ("sync", "async")


class DualRetrievalEnv(gym.Env):
    """Two Franka Panda arms retrieve a target cylinder from a cluttered shelf.

    ## Description
    The retrieval problem of Ahn, Kim and Nam (ICRA 2022) as a turn-based allocation
    game. Each step the agent chooses one relocation task, an (object, robot) pair. The
    T-graph (ORP) tells which objects each robot can pick; the task is then carried
    out by the executor of the ``motion`` mode, and the MMAS sequencer overlaps one
    robot's pick with the other's place unless their motions would collide:

    * ``motion="planned"``: the motion layer plans the pick / standby / place / standby
      joint trajectories (PyBullet, OMPL RRTConnect) and the arms' trajectories decide
      the conflicts.
    * ``motion="geometric"``: a fitted time model prices the motions without a simulator,
      and its rule (:func:`~dual_retrieval_env.mmas.time_model.pick_conflict`) decides
      the conflicts.
    * ``motion="physics"``: plans exactly as ``planned`` and executes the MMAS schedule
      with ``stepSimulation`` at 240 Hz (:mod:`dual_retrieval_env.mmas.physics`): joint
      position control under the Panda's torque limits, fingers closed under 70 N,
      objects held by friction (``grasp="weld"``: welded to the hand). A step (with
      ``schedule="async"``: a stretch of the timeline, each arm from its own start
      times) is executed once no later task can change it. What the simulation does comes back:
      a **drop** before the object left the shelf fails the task (the object stays
      where it fell, the pair is marked failed, the T-graph replans,
      ``info["dropped"]``); a **displaced** object (> 1 cm, > 10 deg) gets its new
      centre in ``info["scene"]``; a **toppled** one (> 45 deg) cannot be
      side-grasped and is taken out of play (removed). Objects' ``mass`` and
      ``friction`` come from the scene (defaults 0.3 kg, 0.6).

    How the actions are timed (``schedule``):

    * ``"sync"`` (``DualRetrieval-v0``): the paper's MMAS
      (:class:`~dual_retrieval_env.mmas.schedule.Schedule`). Actions run in synchronised
      steps that all start together and last as long as their longest action;
      colliding actions go to different steps.
    * ``"async"`` (``DualRetrieval-v1``): the same actions and precedence in continuous
      time (:class:`~dual_retrieval_env.mmas.timeline.Timeline`). Each arm starts its
      next action as soon as it is free, the previous object has left the shelf (for a
      pick) and its motion clears every overlapping motion or held pose of the other
      arm at their time offsets; actions are delayed only at their start, and the other
      arm's place and return yield to a new pick where that ends sooner (it waits at
      standby or at its slot). ``schedule.gantt()`` gives
      rows ``(robot, kind, obj, start, end)`` in both.

    Every step's ``info`` holds ``action_mask``, ``scene`` (an immutable snapshot),
    ``plans``, ``last_robot``, ``turn_taking``, ``motion_failed``, ``invalid_action``,
    ``makespan`` (s so far), ``planning_time`` and ``schedule_mode`` (``"sync"`` or
    ``"async"``: how the actions are timed, for planners that predict the makespan;
    ``env.schedule`` is the schedule itself); physics mode adds ``dropped`` and
    ``execution_time`` (simulated s so far). The last step's ``info["metrics"]``
    (also :meth:`metrics`) holds ``turn_takings``, ``turn_taking_rate``,
    ``relocated``, ``replans``, ``success``, ``planning_time``,
    ``planning_time_per_task``, ``makespan``, ``makespan_lower_bound`` (no schedule of
    the same tasks is shorter), ``idle_fraction`` (the share of arm time spent not
    acting), ``conflict_delay`` (seconds the arm-against-arm conflicts added) and
    ``allocation``; physics mode adds
    ``execution_time`` (every executed step, the span ``makespan`` prices), ``drops``,
    ``displaced``, ``toppled``, ``fell`` (objects off the shelf) and ``arm_contacts``
    (simulation ticks with an arm touching the other or what it holds; 0 when the
    execution keeps to the plans).

    ``info["planning_time"]`` is wall-clock TAMP compute (the T-graph, the arm motions
    and the sequencing with its conflict checks) for reporting only; it never changes a
    decision or a reward. It is a
    :class:`~dual_retrieval_env.world.wall_clock.WallClock` float, equal to any other, so
    same-seed comparisons of infos are exact everywhere else.

    Rendering: ``rgb_array`` gives frames from the chosen ``camera`` (TinyRenderer, no
    display needed); ``human`` opens the pybullet GUI. Without a display (Linux:
    ``DISPLAY`` unset or not answering) the GUI cannot open -- pybullet would exit the
    process -- so the env warns (naming ``DISPLAY``), runs headless and ``render()``
    returns None; this is what Gymnasium's ``check_env`` meets when it makes the env in
    every render mode.

    ## Action Space
    ``Discrete(max_objects * num_robots)``; ``a = robot * max_objects + obj``
    (:meth:`encode` / :meth:`decode`). :meth:`action_masks` (also
    ``info["action_mask"]``) is True exactly for accessible (object, robot) pairs.

    ## Observation Space
    A ``Dict`` of float32 ``Box`` spaces with fixed shapes (M = ``max_objects``,
    R = ``num_robots``): ``positions`` (M, 2), ``radii`` (M,), ``heights`` (M,),
    ``in_shelf`` (M,), ``target`` (M,) one-hot, ``valid`` (M,) real object slots,
    ``access`` (R, M), ``plan_next`` (R, M) one-hot first object of each robot's
    relocation plan, ``plan_member`` (R, M), ``plan_length`` (R,), ``last_robot``
    (R,) one-hot (zeros before the first task), ``ee_positions`` (R, 3),
    ``failed`` (R, M) pairs whose motion failed.

    ## Rewards
    ``reward="makespan"`` (default): minus this task's makespan increment (s), so the
    return is minus the makespan. ``reward="turn_taking"``: +1 when the robot differs
    from the previous task's robot (a turn-taking, the paper's objective). An invalid
    (masked) action gives ``-invalid_penalty`` (default 10 for makespan, 1 for
    turn-taking) and changes nothing; a motion failure gives 0. A drop in physics mode
    counts no turn-taking, and with ``reward="makespan"`` costs the pick and carry-out
    it took.

    ## Starting State
    A scene sampled from ``self.np_random`` with ``n_objects`` cylinders (neither
    trivial nor infeasible), or ``options={"scene": Scene | dict | path}``; a seeded
    reset reads the same scene from a scene bank when one holds its seed
    (``scene_bank``). The arms stand at their standby poses.

    ## Episode End
    Terminated when the target has left the shelf (success), or when no accessible
    pair remains after motion failures (failure); in physics mode also when the target
    toppled or left the shelf other than in a hand (failure). A failed pair stays
    failed (masked) until the next successful relocation changes the clutter; then it
    may be tried again. Truncation only via ``max_episode_steps`` at registration:
    :data:`dual_retrieval_env.MAX_EPISODE_STEPS` (160 = 4 steps per object for up to
    40 objects, whatever ``max_objects`` is). ``info["metrics"]`` is added on the last
    step.

    ## Arguments
    | Argument | Type | Default | Meaning |
    |---|---|---|---|
    | ``n_objects`` | int | 12 | Cylinders in a sampled scene, the target included (>= 2). |
    | ``max_objects`` | int or None | None | Object slots of the spaces (>= ``n_objects``; None: ``n_objects``). |
    | ``num_robots`` | int | 2 | Arms (only 2 for now). |
    | ``shelf`` | Shelf, dict or None | None | The interior (m); None: ``Shelf()``, 1.10 wide, 0.50 deep, 0.85 high. |
    | ``radius_range`` | (float, float) | (0.025, 0.040) | Sampled cylinder radii (m). |
    | ``height_range`` | (float, float) | (0.18, 0.25) | Sampled cylinder heights (m), at most the shelf's. |
    | ``min_gap`` | float | 0.03 | Least gap between sampled cylinders (m): a finger fits beside each. |
    | ``motion`` | str | "planned" | "planned", "geometric" or "physics": how tasks are carried out (Description). |
    | ``schedule`` | str | "sync" | MMAS: "sync", the paper's synchronised steps, or "async", continuous time (below). |
    | ``reward`` | str | "makespan" | "makespan" or "turn_taking" (Rewards). |
    | ``invalid_action`` | str | "penalty" | What a masked action does: "penalty" or "raise" (``ValueError``). |
    | ``invalid_penalty`` | float or None | None | Its penalty; None: 10 with ``reward="makespan"``, else 1. |
    | ``speed`` | float | 1.0 | Velocity scaling factor in (0, 1] (below). |
    | ``accel_scaling`` | float | 1.0 | Acceleration and jerk scaling factor in (0, 1] (below). |
    | ``rrt_checks`` | int | 20000 | RRTConnect's budget per query in collision checks (planned, physics). |
    | ``render_mode`` | str or None | None | None, "rgb_array" or "human" (Description). |
    | ``render_size`` | (int, int) | (640, 480) | Width and height of ``rgb_array`` frames (pixels). |
    | ``camera`` | str | "front" | The ``rgb_array`` camera: "front", "top" or "side" (below). |
    | ``grasp`` | str | "friction" | How physics mode holds a carried object: "friction" or "weld" (below). |
    | ``scene_bank`` | str, path or None | "auto" | Where seeded resets read scenes: "auto", a path or None (below). |

    ``speed`` scales the Panda datasheet joint velocity limits, as MoveIt's
    ``max_velocity_scaling_factor``; in geometric mode it scales the time model's
    end-effector speed. ``accel_scaling`` scales the datasheet acceleration and jerk
    limits, as MoveIt's ``max_acceleration_scaling_factor`` (planned and physics modes).
    The "top" camera looks down into the clutter from under the ceiling, "side" in
    through the opening from the right. ``grasp="friction"`` holds the object by the
    fingers' contact forces only, ``"weld"`` by a constraint to the hand.

    ``scene_bank`` only saves time: a bank (:mod:`dual_retrieval_env.bank`, built with
    ``dual-retrieval bank build``) holds, for seeds 0..K-1, exactly the scene
    ``reset(seed=k)`` samples and the state ``np_random`` is left in, so episodes are
    the same either way. ``"auto"`` reads the bank of this env's sampling settings in
    ``$DUAL_RETRIEVAL_BANKS`` (default ``~/.cache/dual-retrieval-env/banks``) when
    there is one; a directory reads the bank there, a file that bank (it must match the
    settings, else ``ValueError``); None always samples. A seed the bank lacks,
    ``reset()`` without a seed and ``options["scene"]`` sample (or take the scene) as
    without a bank, and a damaged bank warns (``BankWarning``) and is not used.
    :attr:`scene_source` says where the last reset's scene came from.

    ## Version History
    * v0: initial version: one (object, robot) allocation per step, T-graph access
      masks, MMAS sequencing, ``motion="planned"`` (PyBullet + OMPL) or ``"geometric"``
      (fitted time model). Changes since, under the same id:

      * The T-graph takes the forearm's grasp footprint into account (fewer pairs
        accessible, other sampled scenes for some seeds), and geometric mode serialises
        arm-against-arm conflicts by the time model's rule (other makespans); spaces
        and info keys are unchanged.
      * The package was split into the layers of ``docs/design.md``; no behaviour
        changed.
      * :meth:`sample_scene` and the registration's ``vector_entry_point``
        (:mod:`dual_retrieval_env.vector.vector_env`) were added; episodes are unchanged.
      * ``motion="physics"``, ``camera`` and ``grasp`` were added without changing the
        other modes.
      * ``schedule`` replaces ``sequencing`` (whose only value, ``"synchronized"``, is
        ``schedule="sync"``); the metrics ``makespan_lower_bound``, ``idle_fraction``
        and ``conflict_delay`` and the info key ``schedule_mode`` were added; episodes
        are unchanged.
      * ``scene_bank`` was added; episodes are unchanged.

    * v1: asynchronous MMAS by default (``schedule="async"``); everything else as v0.
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 2}

    def __init__(
        self,
        n_objects: int = 12,
        max_objects: int | None = None,
        num_robots: int = 2,
        shelf: Shelf | dict | None = None,
        radius_range: tuple[float, float] = DEFAULT_RADIUS_RANGE,
        height_range: tuple[float, float] = DEFAULT_HEIGHT_RANGE,
        min_gap: float = DEFAULT_MIN_GAP,
        motion: str = "planned",
        schedule: str = "sync",
        reward: str = "makespan",
        invalid_action: str = "penalty",
        invalid_penalty: float | None = None,
        speed: float = 1.0,
        accel_scaling: float = 1.0,
        rrt_checks: int = 20000,
        render_mode: str | None = None,
        render_size: tuple[int, int] = (640, 480),
        camera: str = "front",
        grasp: str = "friction",
        scene_bank: str | Path | None = AUTO,
    ) -> None:
        check_int("n_objects", n_objects, 2)
        max_objects = n_objects if max_objects is None else max_objects
        check_int("max_objects", max_objects, n_objects)
        if num_robots != 2:
            raise ValueError(f"num_robots must be 2 for now, got {num_robots!r}")
        motion = resolve_motion(motion)
        check_choice("schedule", schedule, SCHEDULES)
        check_choice("reward", reward, REWARDS)
        check_choice("invalid_action", invalid_action, INVALID_ACTIONS)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        check_choice("camera", camera, CAMERAS)
        check_choice("grasp", grasp, GRASPS)
        speed = check_scaling("speed", speed)
        accel_scaling = check_scaling("accel_scaling", accel_scaling)
        self.shelf = Shelf(**shelf) if isinstance(shelf, dict) else (shelf or Shelf())
        if not isinstance(self.shelf, Shelf):
            raise ValueError(f"shelf must be a Shelf or a dict, got {type(shelf).__name__}")
        self.n_objects, self.max_objects, self.num_robots = n_objects, max_objects, num_robots
        self.sample_kwargs = dict(radius_range=tuple(radius_range), height_range=tuple(height_range), min_gap=min_gap)
        # Fail now, not at the first reset, when the sampling arguments are impossible.
        check_args(
            n_objects, self.sample_kwargs["radius_range"], self.sample_kwargs["height_range"], min_gap, 1, self.shelf
        )
        self.motion, self.reward_mode, self.invalid_action = motion, reward, invalid_action
        self.schedule_mode = schedule
        default_penalty = 10.0 if reward == "makespan" else 1.0
        self.invalid_penalty = float(invalid_penalty if invalid_penalty is not None else default_penalty)
        self.speed, self.accel_scaling, self.rrt_checks = speed, accel_scaling, int(rrt_checks)
        self.render_mode, self.render_size, self.camera = render_mode, tuple(render_size), camera
        self._gui = render_mode == "human" and gui_possible()
        self.codec = ActionCodec(max_objects, num_robots)
        self.action_space = gym.spaces.Discrete(self.codec.n)
        self.observation_space = observations.space(max_objects, num_robots)
        self.grasp = grasp
        self._settings: tuple[tuple, BankSettings] | None = None  # sample_settings(), with what it was made of
        self._bank = None if scene_bank is None else BankSource(scene_bank, self.sample_settings())
        self._executor: Executor | None = None
        self.scene: Scene | None = None
        #: Where the last reset's scene came from: "sampled", "bank" or "given" (``options["scene"]``).
        self.scene_source: str | None = None

    # -- action encoding -----------------------------------------------------------
    def encode(self, obj: int, robot: int) -> int:
        """The action relocating ``obj`` by ``robot`` (:class:`~dual_retrieval_env.world.pairs.ActionCodec`)."""
        return self.codec.encode(obj, robot)

    def decode(self, action: int) -> tuple[int, int]:
        """(obj, robot) of an action."""
        return self.codec.decode(action)

    def action_masks(self) -> np.ndarray:
        """Flat bool mask over actions: True for accessible (object, robot) pairs."""
        if self.scene is None:
            raise RuntimeError("call reset() before action_masks()")
        return self._mask.copy()

    def sample_scene(self) -> Scene:
        """The scene an unseeded :meth:`reset` samples, drawn from ``self.np_random``.

        ``reset(options={"scene": env.sample_scene()})`` is the same episode as
        ``reset()``: :class:`~dual_retrieval_env.vector.vector_env.BatchedVectorEnv`'s workers sample
        the next scene while they would wait for the other workers.
        """
        scene, _ = finish(self.sample_scene_stages())
        return scene

    def sample_scene_stages(self) -> Generator[None, None, tuple[Scene, int]]:
        """:meth:`sample_scene` in stages (:func:`~dual_retrieval_env.sampling.scene_stages`):
        a generator that yields between the sampler's stages and returns ``(scene, attempts)``.

        Run to its end, it draws what :meth:`sample_scene` draws; a batched vector env's
        worker pauses it between stages to answer a command.
        """
        settings = self.sample_settings()
        return scene_stages(settings.n_objects, self.np_random, **settings.sample_kwargs(DEFAULT_MAX_ATTEMPTS))

    def sample_settings(self) -> BankSettings:
        """What :meth:`sample_scene` draws with besides ``np_random`` (the settings a scene bank is keyed by).

        Equal settings and an equal generator state give the same scene, so a scene
        sampled ahead of time is still the one a reset would sample while these are
        unchanged (a wrapper may change ``n_objects`` between episodes).
        """
        # Made again only when they changed: every reset from a bank compares them.
        args = (self.n_objects, self.shelf, self.sample_kwargs)
        if self._settings is None or self._settings[0] != args:
            made = BankSettings(self.n_objects, self.shelf, DEFAULT_ROBOTS, **self.sample_kwargs)
            self._settings = ((self.n_objects, self.shelf, dict(self.sample_kwargs)), made)
        return self._settings[1]

    # -- gym API -------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode on a sampled scene or ``options["scene"]``."""
        super().reset(seed=seed)
        scene, self.scene_source = None, "given"
        if options and options.get("scene") is not None:
            scene = _scene_from_options(options)
        elif seed is not None and self._bank is not None and self._bank.settings == self.sample_settings():
            # (a wrapper may have changed n_objects since: then the bank is not this env's)
            scene, self.scene_source = self._bank.lookup(seed, self.np_random), "bank"
        if scene is None:
            scene, self.scene_source = self.sample_scene(), "sampled"
        elif scene.n_objects > self.max_objects or scene.num_robots != self.num_robots:
            raise ValueError(
                f"scene has {scene.n_objects} objects and {scene.num_robots} robots; this env holds at most "
                f"{self.max_objects} objects and exactly {self.num_robots} robots"
            )
        self._start_episode(scene)
        return self._observe(), self._info()

    def step(self, action):
        """Carry out one relocation task; see the class docs."""
        if self.scene is None:
            raise RuntimeError("call reset() before step()")
        if self._done:
            raise RuntimeError("the episode has ended; call reset()")
        obj, robot = self.decode(action)
        flags = {"turn_taking": False, "motion_failed": False, "invalid_action": False}
        if not self._mask[as_action(action)]:
            if self.invalid_action == "raise":
                raise ValueError(f"action {action} = (object {obj}, robot {robot}) is masked out (not accessible)")
            flags["invalid_action"] = True
            return self._observe(), -self.invalid_penalty, False, False, self._info(**flags)
        with self._clock:
            outcome = self._executor.plan(self.scene, robot, obj)
        reward, executed = 0.0, {}
        if not outcome.ok:
            flags["motion_failed"] = True
            self._fail(robot, obj)
        else:
            before = self._schedule.makespan
            with self._clock:  # sequencing is TAMP too (its conflict checks plan the arms' timing)
                self._schedule.add_task(robot, obj, outcome.durations, outcome.motions, outcome.shelf_exit)
            result = self._executor.execute(self._schedule, self.scene, robot, obj, outcome)
            self._take(result)
            executed = result.info
            if result.failed:  # it did not happen after all: a failed pair, though its cost was paid
                self._schedule.abandon_last()
                self._fail(robot, obj)
            else:
                flags["turn_taking"] = self._last_robot not in (-1, robot)
                self._turn_takings += flags["turn_taking"]
                self._last_robot = robot
            increment = self._schedule.makespan - before
            reward = -increment if self.reward_mode == "makespan" else float(flags["turn_taking"])
        with self._clock:
            self._refresh()
        terminated = not self.scene.target_present or not self._mask.any()
        self._done = terminated
        if terminated:
            # The executor runs what is left of the schedule (physics: the last place and
            # return); masks and plans stay those of the last decision.
            self._take(self._executor.finish(self._schedule, self.scene))
        info = self._info(**flags, executed=executed)
        if terminated:
            info["metrics"] = self.metrics()
        return self._observe(), float(reward), terminated, False, info

    def render(self):
        """An RGB frame (``rgb_array``); the GUI updates itself in ``human``."""
        if self.render_mode is None or self.scene is None:
            return None
        if self.render_mode == "rgb_array":
            return self._executor.render(self.scene)
        return None

    def close(self) -> None:
        """Release the simulator; safe to call twice."""
        if self._executor is not None:
            self._executor.close()
            self._executor = None

    # -- episode bookkeeping -------------------------------------------------------
    def _fail(self, robot: int, obj: int) -> None:
        """The pair (robot, obj) failed: it is masked until the next successful relocation."""
        self._replans += 1
        self.scene = self.scene.with_failed(robot, obj)

    def _take(self, result: TaskResult) -> None:
        """Adopt an execution's scene (and whether it lost the target)."""
        self.scene = result.scene
        self._target_lost |= result.target_lost

    def _start_episode(self, scene: Scene) -> None:
        if self._executor is None:
            self._executor = self._make_executor(scene)
        self._executor.reset(scene)
        self.scene = scene
        if self.schedule_mode == "sync":
            self._schedule = Schedule(self.num_robots, self._executor.conflict)
        else:
            self._schedule = Timeline(self.num_robots, self._executor.conflict_at)
        self._last_robot, self._turn_takings, self._replans = -1, 0, 0
        self._target_lost = False
        self._clock, self._done = Stopwatch(), False
        with self._clock:
            self._refresh()

    def _make_executor(self, scene: Scene) -> Executor:
        """The executor of ``motion`` (the only place the env tells the modes apart).

        With the GUI open, geometric mode is carried out by the planned executor: the time
        model moves no arms for the GUI to show.
        """
        if self.motion == "geometric" and not self._gui:
            return GeometricExecutor(self.speed, render_size=self.render_size, camera=self.camera)
        kind, extra = (PhysicsExecutor, {"grasp": self.grasp}) if self.motion == "physics" else (PlannedExecutor, {})
        return kind(
            scene,
            self.speed,
            accel_scaling=self.accel_scaling,
            gui=self._gui,
            render_size=self.render_size,
            camera=self.camera,
            rrt_checks=self.rrt_checks,
            **extra,
        )

    def _refresh(self) -> None:
        """Recompute plans and access after every change (the paper's replanning)."""
        s = self.scene
        if s.target_present:
            self._plans, self._access = tgraph.plans_and_access(s)
        else:
            self._plans, self._access = [[] for _ in range(self.num_robots)], [set() for _ in range(self.num_robots)]
        self._mask = self.codec.mask(self._access)

    def _observe(self) -> dict[str, np.ndarray]:
        return observations.encode(
            self.scene,
            self.max_objects,
            self._plans,
            self._access,
            self._last_robot,
            self._executor.ee_positions(self.scene),
        )

    def _info(
        self,
        turn_taking: bool = False,
        motion_failed: bool = False,
        invalid_action: bool = False,
        executed: dict[str, Any] | None = None,
    ) -> dict[str, Any]:
        """The step's info: the env's keys, then the executor's (``executed``: this step's task's)."""
        return {
            "action_mask": self._mask.copy(),
            "scene": self.scene,
            "plans": [list(p) for p in self._plans],
            "last_robot": self._last_robot,
            "turn_taking": turn_taking,
            "motion_failed": motion_failed,
            "invalid_action": invalid_action,
            "makespan": self._schedule.makespan,
            "planning_time": self._clock.seconds,
            "schedule_mode": self.schedule_mode,
            **self._executor.info(),
            **(executed or {}),
        }

    def metrics(self) -> dict[str, Any]:
        """Episode metrics (the paper's measures) so far."""
        done = [t for k, t in enumerate(self._schedule.tasks) if k not in self._schedule.abandoned]
        tasks = len(done)
        metrics = {
            "turn_takings": self._turn_takings,
            "turn_taking_rate": self._turn_takings / (tasks - 1) if tasks > 1 else 0.0,
            "relocated": tasks,
            "replans": self._replans,
            "success": not self.scene.target_present and not self._target_lost,
            "planning_time": self._clock.seconds,
            "planning_time_per_task": WallClock(self._clock.total / tasks if tasks else 0.0),
            "makespan": self._schedule.makespan,
            "makespan_lower_bound": self._schedule.lower_bound(),
            "idle_fraction": self._schedule.idle_fraction(),
            "conflict_delay": self._schedule.conflict_delay(),
            # The public contract's order: (object, robot).
            "allocation": [(task.obj, task.robot) for task in done],
        }
        return {**metrics, **self._executor.metrics()}

    @property
    def schedule(self) -> Schedule | Timeline:
        """The MMAS schedule of the current episode (for Gantt charts)."""
        return self._schedule


def resolve_motion(motion: str) -> str:
    """The current name of a motion mode.

    A former name (:data:`MOTION_ALIASES`: ``"tgraph"`` is ``"geometric"``, renamed
    because the T-graph runs in every mode; what sets this one apart is that it
    plans no arm motion) warns with a ``DeprecationWarning`` and maps to its new name.

    Raises:
        ValueError: If ``motion`` names no mode.
    """
    if motion in MOTION_ALIASES:
        new = MOTION_ALIASES[motion]
        warnings.warn(f"motion={motion!r} is deprecated, use motion={new!r} (the same mode)", DeprecationWarning, 3)
        return new
    check_choice("motion", motion, MOTIONS)
    return motion


def _scene_from_options(options: dict[str, Any]) -> Scene:
    s = options["scene"]
    if isinstance(s, Scene):
        return s
    if isinstance(s, dict):
        return Scene.from_dict(s)
    if isinstance(s, (str, Path)):
        return Scene.load(s)
    raise ValueError(f"options['scene'] must be a Scene, a dict or a path, got {type(s).__name__}")

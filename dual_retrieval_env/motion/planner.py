"""Planning one relocation task: pick, standby, place, standby of one object by one arm.

:class:`MotionPlanner` is the motion layer's entry point (module docs of
:mod:`dual_retrieval_env.motion`): it plans a task's four actions along the T-graph's
approach path (:meth:`~MotionPlanner.plan_task`), times them (:mod:`~dual_retrieval_env.arm.time_parameterisation`),
and, through its bases, checks segments (:class:`~dual_retrieval_env.motion.segments.Segments`)
and executes tasks (:class:`~dual_retrieval_env.motion.kinematic_execution.Execution`).
"""

from __future__ import annotations

import time

import numpy as np

from dual_retrieval_env.arm import time_parameterisation as tp
from dual_retrieval_env.motion import robots as rb
from dual_retrieval_env.motion.kinematic_execution import Execution
from dual_retrieval_env.motion.robots import ArmLayout, Panda
from dual_retrieval_env.motion.segments import Segments, certified_hit
from dual_retrieval_env.motion.separation import Separation
from dual_retrieval_env.motion.trajectory import (
    ENTRY_Y,
    LIFT,
    MIN_ENTRY_COS,
    PRE,
    PlanningFailed,
    TaskMotion,
    Trajectory,
)
from dual_retrieval_env.sim.bodies import TABLE_Z
from dual_retrieval_env.sim.client import Sim
from dual_retrieval_env.world.scene import Scene

__all__ = ["MotionPlanner"]


class MotionPlanner(Segments, Execution):
    """Plans and executes relocation tasks for the arms of one :class:`Sim`."""

    def __init__(
        self,
        sim: Sim,
        robots: list[Panda],
        *,
        speed: float = 1.0,
        accel_scaling: float = 1.0,
        grasp_time: float | None = None,
        rrt_checks: int = 20000,
        seed: int = 0,
        separation: bool = True,
    ) -> None:
        """Build a planner over the arms of ``sim``.

        Args:
            sim: The simulator.
            robots: Its arms.
            speed: Velocity scaling factor in (0, 1] over the Panda datasheet joint
                velocity limits (MoveIt's ``max_velocity_scaling_factor``).
            accel_scaling: Acceleration (and jerk) scaling factor in (0, 1] over the
                datasheet limits (MoveIt's ``max_acceleration_scaling_factor``).
            grasp_time: Fixed gripper close (pick) and open (place) time in seconds;
                None: finger travel / Franka Hand finger speed (:mod:`~dual_retrieval_env.arm.time_parameterisation`).
            rrt_checks: Bound on the validity checks of one RRTConnect query.
            seed: Feeds the per-query OMPL seeds.
            separation: Separation certificates (:mod:`~dual_retrieval_env.motion.separation`)
                on segments, RRT edges, Cartesian lines and arm-arm conflict checks: the
                same verdicts with far fewer contact queries. False: every sample is queried.

        Raises:
            ValueError: If a scaling factor is outside (0, 1] or grasp_time < 0.
        """
        self.sim, self.robots = sim, robots
        self.speed = tp.check_scaling("speed", speed)
        self.accel_scaling = tp.check_scaling("accel_scaling", accel_scaling)
        if grasp_time is not None and not (np.isfinite(grasp_time) and grasp_time >= 0):
            raise ValueError(f"grasp_time must be None or a non-negative number, got {grasp_time!r}")
        self.grasp_time, self.rrt_checks, self.seed = grasp_time, rrt_checks, seed
        self._separation = Separation(sim, robots) if separation else None
        self.slots: list[list[int | None]] = [[None] * rb.N_SLOTS for _ in robots]
        self.placed = [0] * len(robots)
        self._rrt = False
        self._layout, self._layouts = None, []

    def reset(self, scene: Scene | None = None) -> None:
        """New episode: forget slot occupancy; with ``scene``, show it in the Sim.

        With a scene, ``Sim.set_scene`` re-poses everything (bodies left in slots by
        the previous episode are deleted), the arms are re-based and sent to standby,
        and each arm's :class:`~dual_retrieval_env.motion.robots.ArmLayout` (its
        capability map, its slots) is resolved for the episode's tasks.
        """
        self.slots = [[None] * rb.N_SLOTS for _ in self.robots]
        self.placed = [0] * len(self.robots)
        if scene is not None:
            self.sim.set_scene(scene)
            for r, arm in enumerate(self.robots):
                arm.set_base(scene.robots[r])
                arm.reset()
            self._arm_layouts(scene, fresh=True)

    # -- validity ------------------------------------------------------------------
    def _in_slots(self) -> set[int]:
        return {o for row in self.slots for o in row if o is not None}

    def _prepare(self, scene: Scene) -> None:
        """Sync the world with ``scene``: objects posed, every arm at standby."""
        self.sim.set_scene(scene, keep=self._in_slots())
        for r in self.robots:
            r.reset()
        self._skip = {b for i in self._in_slots() if (b := self.sim.object_body(i)) is not None}
        if self._separation is not None:
            self._separation.reset()

    # -- timing --------------------------------------------------------------------
    def _traj(
        self, robot: int, action: str, obj: int, q: np.ndarray, hold: float, carry: int | None, drop: float = 0.0
    ) -> Trajectory:
        q = tp.drop_repeats(q)  # a zero-length step would need zero time
        timed = tp.time_path(
            q, max_velocity_scaling_factor=self.speed, max_acceleration_scaling_factor=self.accel_scaling
        )
        return Trajectory(robot, action, obj, q, timed.t, hold, carry, drop, timed.qd)

    def gripper_times(self, radius: float) -> tuple[float, float]:
        """Close (after pick) and open (after place) times for a cylinder of ``radius``."""
        if self.grasp_time is not None:
            return self.grasp_time, self.grasp_time
        return tp.close_time(radius), tp.open_time(radius)

    # -- planning ------------------------------------------------------------------
    def plan_task(
        self,
        scene: Scene,
        robot: int,
        obj: int,
        approach_from: tuple[float, float] | None = None,
        approach_path: np.ndarray | None = None,
    ) -> TaskMotion:
        """Plan pick, standby, place, standby of ``obj`` by ``robot``.

        The hand enters the shelf horizontally at the grasp height along the approach
        path, from its first point in front of the opening to the object, and carries
        the object back out along it, lifted by ``LIFT`` (see :meth:`approach_waypoints`):
        the arm may not reach over the clutter.

        Args:
            scene: The current scene (``obj`` must be present).
            robot: Robot index.
            obj: Object index.
            approach_from: A point the hand approaches from: the hand comes straight
                in from the opening along the direction from this point to the object.
                None: along the robot's base-to-object bearing.
            approach_path: (K, 2) waypoints from in front of the opening to the object
                (the T-graph's access path); overrides ``approach_from``.

        Returns:
            A TaskMotion; ``ok`` False with a ``reason`` if no motion was found.
        """
        if obj not in scene.present:
            raise ValueError(f"object {obj} is not in the shelf")
        wall0, c0, ik0 = time.perf_counter(), self.sim.counters["collision"], self.sim.counters["ik"]
        self._rrt, actions, reason, slot = False, (), None, -1
        try:
            layout = self._arm_layouts(scene)[robot]
            path = self.approach_waypoints(scene, robot, obj, approach_from, approach_path)
            actions, slot = self._plan(scene, robot, layout, obj, path)
        except PlanningFailed as e:
            reason = str(e)
        finally:
            self.sim.unfocus_collisions()  # dynamics (physics mode) and other callers see the default filters
            for r in self.robots:
                r.reset()
        self.sim.set_scene(scene, keep=self._in_slots())
        return TaskMotion(
            robot,
            obj,
            reason is None,
            reason,
            tuple(actions),
            self.sim.counters["collision"] - c0,
            self.sim.counters["ik"] - ik0,
            self._rrt,
            time.perf_counter() - wall0,
            slot,
        )

    def approach_waypoints(
        self, scene: Scene, robot: int, obj: int, approach_from=None, approach_path=None
    ) -> np.ndarray:
        """(K, 2) approach waypoints ending at the object, starting at ``y = ENTRY_Y``.

        Raises:
            PlanningFailed: When the direction does not come in through the opening.
        """
        target = scene.positions[obj]
        if approach_path is not None:
            path = np.asarray(approach_path, dtype=float).reshape(-1, 2)
            if len(path) < 2 or not np.allclose(path[-1], target) or path[0, 1] >= 0:
                raise ValueError("approach_path must run from in front of the opening (y < 0) to the object")
            # Start where the hand has just left the shelf, on the first segment.
            d = path[1] - path[0]
            if path[1, 1] > ENTRY_Y > path[0, 1] and abs(d[1]) > 1e-9:
                path = path.copy()
                path[0] = path[0] + (ENTRY_Y - path[0, 1]) / d[1] * d
            return path
        src = np.asarray(approach_from if approach_from is not None else self.robots[robot].base[:2], dtype=float)
        a = target - src
        if np.linalg.norm(a) < 1e-6:
            a = target - self.robots[robot].base[:2]
        a = a / np.linalg.norm(a)
        if a[1] < MIN_ENTRY_COS:
            raise PlanningFailed("approach: direction does not come in through the opening")
        return np.vstack([target - (target[1] - ENTRY_Y) / a[1] * a, target])

    def _plan(
        self, scene: Scene, robot: int, layout: ArmLayout, obj: int, path: np.ndarray
    ) -> tuple[list[Trajectory], int]:
        self._prepare(scene)
        arm, o = self.robots[robot], scene.objects[obj]
        body = self.sim.object_body(obj)
        free = self._check(arm)
        near = self._check(arm, ignore=body)
        arm.set_fingers(tp.pregrasp_opening(o.radius))
        z = rb.grasp_height(o.height)
        dirs = np.diff(path, axis=0)
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        quats = [rb.side_grasp_quat(d) for d in dirs]
        a = dirs[-1]
        gpos, gquat = np.array([o.x, o.y, z]), quats[-1]
        # Seed the IK with the posture the capability map measured there, so the arm
        # takes the configuration the T-graph's verdict was based on.
        cmap = layout.capability
        yaws = np.degrees(np.arctan2(dirs[:, 0], dirs[:, 1]))
        bx = arm.base[0]
        q_grasp = self._ik(arm, gpos, gquat, "grasp", near, seed=cmap.seed(o.x - bx, o.y, z, yaws[-1]))
        # The hand comes in along the path at the grasp height up to the stand-off,
        # then onto the object; it goes out the same way, lifted.
        pre = min(PRE, float(np.linalg.norm(path[-1] - path[-2])) - 1e-3)
        inner = np.vstack([path[:-1], path[-1] - pre * a])
        pts3 = np.column_stack([inner, np.full(len(inner), z)])
        entry_seed = cmap.seed(pts3[0, 0] - bx, pts3[0, 1], z, yaws[0])
        q_entry = self._ik(arm, pts3[0], quats[0], "entry", free, seed=q_grasp if entry_seed is None else entry_seed)
        way_in = self._polyline(arm, pts3, quats, q_entry, free, "approach")
        q_pre = way_in[-1]
        if certified_hit(near, self.densify(q_pre, q_grasp))[0] is not None:
            raise PlanningFailed("collision: grasp approach")
        sb = arm.standby_q
        pick = np.concatenate(
            [self._connect(arm, free, sb, q_entry, f"{obj}:pick"), self._path(way_in)[1:], self.densify(q_pre, q_grasp)]
        )
        # carry out: attach at the grasp pose, lift, retrace the approach lifted
        arm.set_q(q_grasp)
        arm.set_fingers(tp.contact_opening(o.radius))
        drop = z - o.height / 2
        arm.attach(body, drop)
        shelf = self.sim.bodies["shelf"]
        lifting = self._check(arm, carry_free=shelf)
        q_lift = self._ik(arm, gpos + [0, 0, LIFT], gquat, "lift", near, seed=q_grasp)
        out1 = self._checked(lifting, q_grasp, q_lift, "collision: lift")
        back3 = np.vstack([gpos + [0, 0, LIFT], pts3[::-1] + [0, 0, LIFT]])
        way_out = self._polyline(arm, back3, [gquat] + quats[::-1], q_lift, free, "retreat")
        out3 = self._connect(arm, free, way_out[-1], sb, f"{obj}:out")[1:]
        carry_out = np.concatenate([q_grasp[None], out1, self._path(way_out)[1:], out3])
        place, back, slot = self._plan_place(scene, arm, layout, obj, free)
        arm.release()
        close, open_ = self.gripper_times(o.radius)
        tr = [
            self._traj(robot, "pick", obj, pick, close, None),
            self._traj(robot, "standby", obj, carry_out, 0.0, obj, drop),
            self._traj(robot, "place", obj, place, open_, obj, drop),
            self._traj(robot, "standby", obj, back, 0.0, None),
        ]
        return tr, slot

    def shelf_exit(self, carry_out: Trajectory, radius: float) -> float:
        """When the carried object has left the shelf: seconds into ``carry_out``.

        The first time stamp at which the carried cylinder lies wholly in front of the
        opening (the grasp frame is on its axis, ``y + radius <= 0``); the end of the
        motion if it never does. The object moves between stamps, so this is never early.
        """
        arm = self.robots[carry_out.robot]
        try:
            for t, q in zip(carry_out.t, carry_out.q):
                arm.set_q(q)
                if arm.ee_position()[1] + radius <= 0.0:
                    return float(t)
        finally:
            arm.reset()
        return carry_out.duration

    def _plan_place(
        self, scene: Scene, arm: Panda, layout: ArmLayout, obj: int, free
    ) -> tuple[np.ndarray, np.ndarray, int]:
        """Standby -> slot (carrying) and slot -> standby (empty)."""
        slot = self.placed[arm.index] % rb.N_SLOTS
        sx, sy = layout.slots[slot]
        o = scene.objects[obj]
        a = np.array([sx, sy]) - arm.base[:2]
        a /= np.linalg.norm(a)
        ppos, pquat = arm.grasp_pose(o.__class__(sx, sy, o.radius, o.height), a)
        ppos[2] += TABLE_Z
        pedestal = self.sim.bodies[f"table_{arm.index}"]
        lowering = self._check(arm, carry_free=pedestal)
        arm.set_q(arm.standby_q)
        q_above = self._ik(arm, ppos + [0, 0, LIFT], pquat, "place", free)
        q_pre = self._ik(arm, ppos - PRE * np.r_[a, 0] + [0, 0, LIFT], pquat, "preplace", free, seed=q_above)
        q_put = self._ik(arm, ppos, pquat, "place down", lowering, seed=q_above)
        go = self._connect(arm, free, arm.standby_q, q_pre, f"{obj}:place:{slot}")
        place = np.concatenate(
            [
                go,
                self._checked(free, q_pre, q_above, "collision: place approach"),
                self._checked(lowering, q_above, q_put, "collision: place down"),
            ]
        )
        arm.release()
        ignore = self.sim.object_body(obj)
        empty = self._check(arm, ignore=ignore)
        back = np.concatenate(
            [
                q_put[None],
                self._checked(empty, q_put, q_pre, "collision: place retreat"),
                self._connect(arm, empty, q_pre, arm.standby_q, f"{obj}:home:{slot}")[1:],
            ]
        )
        return place, back, slot

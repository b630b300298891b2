"""Collision-checked joint trajectories for one relocation task (pick/standby/place/standby).

Why: the T-graph only promises that the hand fits through a 2-D corridor; whether
the whole 7-DoF arm (and the cylinder it carries) gets there is decided here, with
pybullet contact queries. Each segment is tried as a straight joint-space line first
and falls back to OMPL RRTConnect (the planner the paper used through MoveIt) with
the same validity checker, then shortcut-simplified.

Validity of a configuration: no contact closer than ``MARGIN`` between the arm (or
the carried cylinder) and the shelf, slot pedestals, present objects (except the one
being grasped) and the other arms (held at standby while planning); no self-contact
except between links that always touch (link7-hand, finger-finger). Segments are
sampled so that no point of the arm moves more than ``STEP`` = 2 * MARGIN between
samples (``LEVER`` bounds each joint's lever arm), so a segment whose samples are
all valid is valid in between as well.

Determinism: no wall clock enters any result. OMPL is reseeded with a seed derived
from (seed, robot, object, segment) right before each fresh ``SimpleSetup``, and it
terminates on a budget of validity checks, not on time. ``planning_time`` is reported
but never used.

Durations are a real Panda's (:mod:`dual_retrieval_env.timeparam`): each dense path is
timed rest to rest under the datasheet velocity, acceleration and jerk limits, with
``speed`` and ``accel_scaling`` as MoveIt's velocity and acceleration scaling factors,
stopping at every corner of the collision-checked polyline so the executed path is
exactly the checked one. Gripper closing and opening take the finger travel over the
Franka Hand's finger speed.
"""

from __future__ import annotations

import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from dual_retrieval_env import capability
from dual_retrieval_env import robots as rb
from dual_retrieval_env import timeparam as tp
from dual_retrieval_env.robots import Panda
from dual_retrieval_env.rrt import rrt_connect
from dual_retrieval_env.scene import Scene
from dual_retrieval_env.sim import TABLE_Z, Sim

MARGIN = 0.004  #: clearance (m) required at every sample
STEP = 2 * MARGIN  #: max Cartesian displacement (m) of any arm point between samples
LEVER = np.array([1.15, 1.15, 0.9, 0.8, 0.6, 0.45, 0.3])  #: lever arm bound per joint (m)
PRE = 0.12  #: pre-grasp / pre-place stand-off along the approach (m)
ENTRY_Y = capability.ENTRY_Y  #: the approach starts here, just in front of the opening (as the capability map's)
MIN_ENTRY_COS = 0.15  #: an approach must head at most ~81 deg off +y to come in through the opening
LINE_TOL = 0.015  #: largest distance (m) of the grasp frame from the Cartesian approach line
LIFT = 0.02  #: lift height after grasping (m)
SELF_SKIP = frozenset({(6, 8), (8, 6), (9, 10), (10, 9), (8, 9), (9, 8), (8, 10), (10, 8)})


@dataclass(frozen=True)
class Trajectory:
    """One action primitive of one robot.

    Attributes:
        robot, action, obj: Who, which primitive ("pick"|"standby"|"place"), what.
        q: (K, 7) dense joint waypoints (rad), rest to rest.
        t: (K,) strictly increasing time stamps from 0 (s).
        hold: Time spent at the last pose (gripper closing/opening).
        carry: Index of the object carried during this action, or None.
        carry_drop: Depth of the carried cylinder's centre below the grasp frame.
        qd: (K, 7) joint velocities at the stamps (rad/s), zero at both ends; when
            not given (hand-made trajectories), central finite differences.
    """

    robot: int
    action: str
    obj: int
    q: np.ndarray = field(repr=False)
    t: np.ndarray = field(repr=False)
    hold: float = 0.0
    carry: int | None = None
    carry_drop: float = 0.0
    qd: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.qd is None:
            qd = np.zeros_like(self.q, dtype=float)
            if len(self.t) > 2:
                qd[1:-1] = np.gradient(self.q, self.t, axis=0)[1:-1]
            object.__setattr__(self, "qd", qd)

    @property
    def duration(self) -> float:
        """Motion time plus grasp/release time."""
        return float(self.t[-1]) + self.hold

    def at(self, time_s: float) -> np.ndarray:
        """Configuration at ``time_s`` (linear interpolation, last pose held)."""
        return np.array([np.interp(time_s, self.t, self.q[:, j]) for j in range(self.q.shape[1])])


@dataclass(frozen=True)
class TaskMotion:
    """The four actions of a relocation task, or why they could not be planned."""

    robot: int
    obj: int
    ok: bool
    reason: str | None
    actions: tuple[Trajectory, ...]
    collision_checks: int
    ik_calls: int
    used_rrt: bool
    planning_time: float
    slot: int = -1

    @property
    def duration(self) -> float:
        """Sum of the action durations (executed alone)."""
        return sum(a.duration for a in self.actions)


class _Fail(Exception):
    """Internal: planning failed with a reason."""


class MotionPlanner:
    """Plans and executes relocation tasks for the arms of one :class:`Sim`."""

    def __init__(
        self, sim: Sim, robots: list[Panda], *, speed: float = 1.0, accel_scaling: float = 1.0,
        grasp_time: float | None = None, rrt_checks: int = 20000, seed: int = 0,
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
                None: finger travel / Franka Hand finger speed (:mod:`timeparam`).
            rrt_checks: Bound on the validity checks of one RRTConnect query.
            seed: Feeds the per-query OMPL seeds.

        Raises:
            ValueError: If a scaling factor is outside (0, 1] or grasp_time < 0.
        """
        self.sim, self.robots = sim, robots
        self.speed = tp.check_scaling("speed", speed)
        self.accel_scaling = tp.check_scaling("accel_scaling", accel_scaling)
        if grasp_time is not None and not (np.isfinite(grasp_time) and grasp_time >= 0):
            raise ValueError(f"grasp_time must be None or a non-negative number, got {grasp_time!r}")
        self.grasp_time, self.rrt_checks, self.seed = grasp_time, rrt_checks, seed
        self.slots: list[list[int | None]] = [[None] * rb.N_SLOTS for _ in robots]
        self.placed = [0] * len(robots)
        self._rrt = False

    def reset(self, scene: Scene | None = None) -> None:
        """New episode: forget slot occupancy; with ``scene``, show it in the Sim.

        With a scene, ``Sim.set_scene`` re-poses everything (bodies left in slots by
        the previous episode are deleted) and the arms are re-based and sent to standby.
        """
        self.slots = [[None] * rb.N_SLOTS for _ in self.robots]
        self.placed = [0] * len(self.robots)
        if scene is not None:
            self.sim.set_scene(scene)
            for r, arm in enumerate(self.robots):
                arm.set_base(scene.robots[r])
                arm.reset()

    # -- validity ------------------------------------------------------------------
    def _in_slots(self) -> set[int]:
        return {o for row in self.slots for o in row if o is not None}

    def _prepare(self, scene: Scene) -> None:
        """Sync the world with ``scene``: objects posed, every arm at standby."""
        self.sim.sync_objects(scene, keep=self._in_slots())
        for r in self.robots:
            r.reset()
        self._skip = {b for i in self._in_slots() if (b := self.sim.object_body(i)) is not None}

    def valid(self, arm: Panda, q: np.ndarray, ignore: int | None = None, carry_free: int | None = None) -> bool:
        """Whether ``arm`` at ``q`` (with its carried object) is collision-free.

        Args:
            ignore: Body excluded entirely (the object being grasped).
            carry_free: Body the carried object may touch (the floor it is lifted
                from / the pedestal it is lowered on).
        """
        arm.set_q(q)
        carried = arm.attached
        bodies = [arm.body] if carried is None else [arm.body, carried]
        for a, la, b, lb, d in self.sim.contacts_fast(bodies, margin=MARGIN):
            if b in self._skip or b == ignore or (carried is not None and {a, b} == {arm.body, carried}):
                continue
            if a == arm.body and b == arm.body:
                if (la, lb) not in SELF_SKIP and d < 0:
                    return False
                continue
            if a == carried and b == carry_free:
                continue
            return False
        return True

    def densify(self, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        """Samples of the straight segment q0 -> q1 (q0 excluded) at ``STEP``."""
        n = max(1, int(np.ceil(float(np.abs(q1 - q0) @ LEVER) / STEP)))
        s = np.arange(1, n + 1)[:, None] / n
        return q0 + s * (q1 - q0)

    def _straight(self, check: Callable[[np.ndarray], bool], q0: np.ndarray, q1: np.ndarray) -> np.ndarray | None:
        pts = self.densify(q0, q1)
        return pts if all(check(q) for q in pts) else None

    def _path(self, waypoints: list[np.ndarray]) -> np.ndarray:
        """Dense (K, 7) path through ``waypoints`` (first included)."""
        return np.concatenate([waypoints[0][None]] + [self.densify(a, b) for a, b in zip(waypoints, waypoints[1:])])

    def _connect(self, arm: Panda, check, q0: np.ndarray, q1: np.ndarray, key: str) -> np.ndarray:
        """Straight line if valid, else RRTConnect + simplify; dense path incl. q0."""
        seg = self._straight(check, q0, q1)
        if seg is not None:
            return np.concatenate([q0[None], seg])
        for via in self._vias(q0, q1):  # cheap deterministic detours before RRT
            a = self._straight(check, q0, via)
            b = None if a is None else self._straight(check, via, q1)
            if b is not None:
                return np.concatenate([q0[None], a, b])
        self._rrt = True
        path = self._rrt_connect(arm, check, q0, q1, key)
        if path is None:
            raise _Fail(f"collision: straight and rrt failed ({key})")
        dense = self._path(path)
        if not all(check(q) for q in dense[1:-1]):
            raise _Fail(f"collision: rrt path invalid when densified ({key})")
        return dense

    @staticmethod
    def _vias(q0: np.ndarray, q1: np.ndarray) -> list[np.ndarray]:
        """Turn-then-reach and reach-then-turn waypoints (joint 1 moved alone)."""
        a, b = q0.copy(), q1.copy()
        a[0], b[0] = q1[0], q0[0]
        return [a, b]

    def _rrt_connect(self, arm: Panda, check, q0, q1, key: str) -> list[np.ndarray] | None:
        seed = int(zlib.crc32(f"{self.seed}:{arm.index}:{key}".encode()))
        counter = lambda: self.sim.counters["collision"]  # the budget counts checks, not seconds
        return rrt_connect(
            arm.lower, arm.upper, check, lambda a, b: self._straight(check, a, b) is not None,
            q0, q1, seed=seed, checks=counter, budget=self.rrt_checks,
        )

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
    def _ik(self, arm: Panda, pos, quat, what: str, check, seed=None) -> np.ndarray:
        """First valid IK solution over the seeds (``seed`` first, if given)."""
        seeds = ([np.asarray(seed)] if seed is not None else []) + arm.ik_seeds(np.asarray(pos), np.asarray(quat))
        found = False
        for s in seeds:
            q = arm.ik(pos, quat, seed=s)
            if q is not None:
                found = True
                if check(q):
                    return q
        raise _Fail(f"collision: {what} pose" if found else f"ik_failed: {what}")

    def plan_task(
        self, scene: Scene, obj: int, robot: int, approach_from: tuple[float, float] | None = None,
        approach_path: np.ndarray | None = None,
    ) -> TaskMotion:
        """Plan pick, standby, place, standby of ``obj`` by ``robot``.

        The hand enters the shelf horizontally at the grasp height along the approach
        path, from its first point in front of the opening to the object, and carries
        the object back out along it, lifted by ``LIFT`` (see :meth:`approach_waypoints`):
        the arm may not reach over the clutter.

        Args:
            scene: The current scene (``obj`` must be present).
            obj: Object index.
            robot: Robot index.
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
            path = self.approach_waypoints(scene, obj, robot, approach_from, approach_path)
            actions, slot = self._plan(scene, obj, robot, path)
        except _Fail as e:
            reason = str(e)
        finally:
            for r in self.robots:
                r.reset()
        self.sim.sync_objects(scene, keep=self._in_slots())
        return TaskMotion(
            robot, obj, reason is None, reason, tuple(actions), self.sim.counters["collision"] - c0,
            self.sim.counters["ik"] - ik0, self._rrt, time.perf_counter() - wall0, slot,
        )

    def approach_waypoints(
        self, scene: Scene, obj: int, robot: int, approach_from=None, approach_path=None
    ) -> np.ndarray:
        """(K, 2) approach waypoints ending at the object, starting at ``y = ENTRY_Y``.

        Raises:
            _Fail: When the direction does not come in through the opening.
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
            raise _Fail("approach: direction does not come in through the opening")
        return np.vstack([target - (target[1] - ENTRY_Y) / a[1] * a, target])

    def _line(self, arm: Panda, p0, p1, quat, q0: np.ndarray, check, what: str, depth: int = 0) -> list[np.ndarray]:
        """Joint waypoints (q0 excluded) moving the grasp frame straight from p0 to p1.

        IK at p1 seeded with q0; where the joint-space segment strays more than
        ``LINE_TOL`` from the Cartesian line, it is split at the midpoint. Every dense
        sample is collision-checked.
        """
        q1 = arm.ik(p1, quat, seed=q0, iters=4, null_space=False)  # near the seed: plain IK converges
        if q1 is None or not check(q1):
            q1 = self._ik(arm, p1, quat, what, check, seed=q0)
        pts = self.densify(q0, q1)
        d = np.asarray(p1, float) - np.asarray(p0, float)
        dd = max(float(d @ d), 1e-12)
        worst = 0.0
        for q in pts:
            if not check(q):
                raise _Fail(f"collision: {what}")
            e = arm.ee_position() - p0
            worst = max(worst, float(np.linalg.norm(e - np.clip(e @ d / dd, 0.0, 1.0) * d)))
        if worst <= LINE_TOL or depth >= 3:
            return [q1]
        mid = 0.5 * (np.asarray(p0, float) + np.asarray(p1, float))
        first = self._line(arm, p0, mid, quat, q0, check, what, depth + 1)
        return first + self._line(arm, mid, p1, quat, first[-1], check, what, depth + 1)

    def _polyline(
        self, arm: Panda, pts3: np.ndarray, quats: list, q0: np.ndarray, check, what: str
    ) -> list[np.ndarray]:
        """Joint waypoints along a Cartesian polyline; ``quats[k]`` is segment k's hand pose."""
        out = [q0]
        for k in range(len(pts3) - 1):
            if k > 0 and not np.allclose(quats[k], quats[k - 1]):  # turn the hand at the waypoint
                out.append(self._ik(arm, pts3[k], quats[k], what, check, seed=out[-1]))
                if not all(check(q) for q in self.densify(out[-2], out[-1])):
                    raise _Fail(f"collision: {what} turn")
            out += self._line(arm, pts3[k], pts3[k + 1], quats[k], out[-1], check, what)
        return out

    def _plan(self, scene: Scene, obj: int, robot: int, path: np.ndarray) -> tuple[list[Trajectory], int]:
        self._prepare(scene)
        arm, o = self.robots[robot], scene.objects[obj]
        body = self.sim.object_body(obj)
        free = lambda q: self.valid(arm, q)
        near = lambda q: self.valid(arm, q, ignore=body)
        arm.set_fingers(tp.pregrasp_opening(o.radius))
        z = rb.grasp_height(o.height)
        dirs = np.diff(path, axis=0)
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        quats = [rb.side_grasp_quat(d) for d in dirs]
        a = dirs[-1]
        gpos, gquat = np.array([o.x, o.y, z]), quats[-1]
        # Seed the IK with the posture the capability map measured there, so the arm
        # takes the configuration the T-graph's verdict was based on.
        cmap = capability.for_robot(scene, robot)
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
        if not all(near(q) for q in self.densify(q_pre, q_grasp)):
            raise _Fail("collision: grasp approach")
        sb = arm.standby_q
        pick = np.concatenate([self._connect(arm, free, sb, q_entry, f"{obj}:pick"), self._path(way_in)[1:],
                               self.densify(q_pre, q_grasp)])
        # carry out: attach at the grasp pose, lift, retrace the approach lifted
        arm.set_q(q_grasp)
        arm.set_fingers(tp.contact_opening(o.radius))
        drop = z - o.height / 2
        arm.attach(body, drop)
        shelf = self.sim.bodies["shelf"]
        lifting = lambda q: self.valid(arm, q, carry_free=shelf)
        q_lift = self._ik(arm, gpos + [0, 0, LIFT], gquat, "lift", near, seed=q_grasp)
        out1 = self._checked(lifting, q_grasp, q_lift, "collision: lift")
        back3 = np.vstack([gpos + [0, 0, LIFT], pts3[::-1] + [0, 0, LIFT]])
        way_out = self._polyline(arm, back3, [gquat] + quats[::-1], q_lift, free, "retreat")
        out3 = self._connect(arm, free, way_out[-1], sb, f"{obj}:out")[1:]
        carry_out = np.concatenate([q_grasp[None], out1, self._path(way_out)[1:], out3])
        place, back, slot = self._plan_place(scene, arm, obj, free)
        arm.release()
        close, open_ = self.gripper_times(o.radius)
        tr = [
            self._traj(robot, "pick", obj, pick, close, None),
            self._traj(robot, "standby", obj, carry_out, 0.0, obj, drop),
            self._traj(robot, "place", obj, place, open_, obj, drop),
            self._traj(robot, "standby", obj, back, 0.0, None),
        ]
        return tr, slot

    def _checked(self, check, q0, q1, reason: str) -> np.ndarray:
        """Straight segment (q0 excluded) or failure with ``reason``."""
        if (seg := self._straight(check, q0, q1)) is None:
            raise _Fail(reason)
        return seg

    def _plan_place(self, scene: Scene, arm: Panda, obj: int, free) -> tuple[np.ndarray, np.ndarray, int]:
        """Standby -> slot (carrying) and slot -> standby (empty)."""
        slot = self.placed[arm.index] % rb.N_SLOTS
        sx, sy = rb.slot_positions(scene, arm.index)[slot]
        o = scene.objects[obj]
        a = np.array([sx, sy]) - arm.base[:2]
        a /= np.linalg.norm(a)
        ppos, pquat = arm.grasp_pose(o.__class__(sx, sy, o.radius, o.height), a)
        ppos[2] += TABLE_Z
        pedestal = self.sim.bodies[f"table_{arm.index}"]
        lowering = lambda q: self.valid(arm, q, carry_free=pedestal)
        arm.set_q(arm.standby_q)
        q_above = self._ik(arm, ppos + [0, 0, LIFT], pquat, "place", free)
        q_pre = self._ik(arm, ppos - PRE * np.r_[a, 0] + [0, 0, LIFT], pquat, "preplace", free, seed=q_above)
        q_put = self._ik(arm, ppos, pquat, "place down", lowering, seed=q_above)
        go = self._connect(arm, free, arm.standby_q, q_pre, f"{obj}:place:{slot}")
        place = np.concatenate([go, self._checked(free, q_pre, q_above, "collision: place approach"),
                                self._checked(lowering, q_above, q_put, "collision: place down")])
        arm.release()
        ignore = self.sim.object_body(obj)
        empty = lambda q: self.valid(arm, q, ignore=ignore)
        back = np.concatenate([q_put[None], self._checked(empty, q_put, q_pre, "collision: place retreat"),
                               self._connect(arm, empty, q_pre, arm.standby_q, f"{obj}:home:{slot}")[1:]])
        return place, back, slot

    # -- execution -----------------------------------------------------------------
    def execute(self, scene: Scene, task: TaskMotion, on_sample: Callable[[], None] | None = None) -> None:
        """Move the bodies along the task's trajectories.

        The object ends upright in its place slot (a previous occupant of that slot
        is cleared away), the arm at standby. ``on_sample`` is called after every
        sample (for rendering); without it only the action end poses are applied.
        """
        if not task.ok:
            raise ValueError(f"cannot execute a failed task: {task.reason}")
        arm, body = self.robots[task.robot], self.sim.object_body(task.obj)
        for tr in task.actions:
            if tr.carry is not None and arm.attached is None:
                arm.set_q(tr.q[0])
                arm.attach(body, tr.carry_drop)
            samples = tr.q if on_sample is not None or self.sim.gui else tr.q[-1:]
            for q in samples:
                arm.set_q(q)
                if on_sample is not None:
                    on_sample()
            if tr.action == "place":
                arm.release()
        old = self.slots[task.robot][task.slot]
        if old is not None and old != task.obj:
            self.sim.remove_object(old)
        self.slots[task.robot][task.slot] = task.obj
        self.placed[task.robot] += 1
        sx, sy = rb.slot_positions(scene, task.robot)[task.slot]
        self.sim.set_pose(body, (sx, sy, TABLE_Z + scene.objects[task.obj].height / 2))
        arm.reset()

    def conflict(self, a: Trajectory, b: Trajectory) -> bool:
        """Whether two robots' actions started together collide (arm vs arm).

        Both are sampled at the union of their time stamps; the shorter holds its
        last pose. Carried objects count as part of their arm.
        """
        if a.robot == b.robot:
            raise ValueError("conflict() compares two different robots")
        ra, rb_ = self.robots[a.robot], self.robots[b.robot]
        carried = {i: body for i in (a.carry, b.carry)
                   if i is not None and (body := self.sim.object_body(i)) is not None}
        saved = {i: self.sim.get_pose(body) for i, body in carried.items()}
        try:
            for tr, arm in ((a, ra), (b, rb_)):
                arm.set_q(tr.q[0])
                if tr.carry in carried:
                    arm.attach(carried[tr.carry], tr.carry_drop)
            for t in np.union1d(a.t, b.t):
                ra.set_q(a.at(t))
                rb_.set_q(b.at(t))
                if self._arms_touch(ra, rb_):
                    return True
            return False
        finally:
            for arm in (ra, rb_):
                arm.reset()
            for i, (p, q) in saved.items():
                self.sim.set_pose(carried[i], p, q)

    def _arms_touch(self, ra: Panda, rb_: Panda) -> bool:
        self.sim.counters["collision"] += 1
        parts_a = [ra.body] + ([ra.attached] if ra.attached is not None else [])
        parts_b = [rb_.body] + ([rb_.attached] if rb_.attached is not None else [])
        return any(d < 0 for x in parts_a for y in parts_b if x != y for _, _, d in self.sim.closest(x, y, 0.0))

"""Running MMAS schedules in a dynamic simulation: torque-limited arms, force-closed fingers.

:class:`Dynamics` executes planned trajectories with ``stepSimulation`` at the fixed
:data:`TIME_STEP` and reports what the simulation did (drops, simulated seconds, arm
contacts): one synchronised MMAS step at a time (:meth:`Dynamics.run_step`), or an
asynchronous timeline up to a given time (:meth:`Dynamics.run_timeline`). Both drive
the arms tick by tick with the same tracking code. The physics executor
(:mod:`dual_retrieval_env.mmas.physics`) decides what the outcomes mean for the episode.

Choices (documented defaults; ``docs/design.md``, "Physics"):

* Time step 1/240 s (Bullet's default, the finest the real-time-factor target of 5
  at N = 20 allows on 2 cores), :data:`SOLVER_ITERATIONS` solver iterations, gravity 9.81.
* Arms: joint position control with velocity feed-forward (pybullet ``POSITION_CONTROL``
  with ``targetVelocities``) along the time-parameterised trajectory, each joint's
  motor capped at the Panda's torque limit :data:`PANDA_TORQUE` (87/87/87/87/12/12/12 N m).
  An idle arm holds its last commanded pose.
* Fingers: each finger's motor drives towards closed under a force cap of
  :data:`GRASP_FORCE` = 70 N (the Franka Hand's continuous force) at the hand's finger
  speed, so the object is squeezed with 70 N and held by friction and contact only.
  ``weld=True`` (the env's ``grasp="weld"``) adds a fixed constraint hand-object once the fingers have closed
  (named as such, off by default), for users who want kinematic-quality carrying.
* A step ends when every action in it has run its trajectory and its grasp/release
  time, and every arm that acted has settled (every joint within :data:`SETTLE_Q` of
  its final pose, slower than :data:`SETTLE_QD`), or :data:`SETTLE_TIMEOUT` after
  that (then it ends anyway).
* Timeline (asynchronous MMAS): every interval runs from its own start time on the
  simulated clock, which is the timeline's clock (tick ``n`` is ``n * TIME_STEP`` s):
  an action tracks its trajectory, a hold (``"wait"``) and an idle arm hold the pose
  the arm's last action ended in (the standby pose between tasks). Nothing waits for
  an arm to settle, because the timeline's conflict checks hold for its offsets
  between the arms only; an action's grasp or release happens at the latest when its
  interval ends. After the last interval the arms settle as at the end of a step.
* A drop: the held object's centre leaves its grasp pose in the hand frame by more
  than :data:`DROP_DISTANCE`.
* Arm contacts: the ticks of execution in which PyBullet reports a contact point at
  distance <= 0 between two arms, or between an arm and an object another arm holds
  (:attr:`Dynamics.arm_contacts`; ``Sim.touching``). A correct execution has none: the
  plans keep the arms from touching, so a contact means the executed motions left the
  planned ones.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from dual_retrieval_env.arm import time_parameterisation as tp
from dual_retrieval_env.mmas.schedule import Action
from dual_retrieval_env.mmas.timeline import Placed
from dual_retrieval_env.motion.robots import ARM_JOINTS, EE_LINK, FINGER_JOINTS, Panda
from dual_retrieval_env.sim.client import Sim

#: Fixed simulation time step (s): 240 Hz.
TIME_STEP = 1.0 / 240.0
#: Constraint solver iterations per step.
SOLVER_ITERATIONS = 20
#: Panda joint torque limits (N m), datasheet.
PANDA_TORQUE = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)
#: Franka Hand continuous grasp force (N), each finger's force cap.
GRASP_FORCE = 70.0
#: Default object mass (kg): a 0.2 m bottle or can.
DEFAULT_MASS = 0.3
#: Default lateral friction of objects, shelf and tables (Bullet multiplies the two bodies').
DEFAULT_FRICTION = 0.6
#: Lateral friction of the finger pads (rubber).
FINGER_FRICTION = 1.0
#: Torsional (spinning) friction of finger pads and cylinders (Bullet multiplies the two
#: bodies' values: 0.1 x 0.1 = 0.01 m, the radius of a rubber pad's contact patch). A
#: pad pinching a cylinder resists its turning about the finger axis, which a
#: point contact does not: without it the cylinder swings in the grip under its own
#: weight (the grasp is 2.5 cm below its top, far above its centre of mass).
SPIN_FRICTION = 0.1
#: Position and velocity gains of the arm motors.
KP, KD = 0.2, 1.0
#: Settling: largest joint error (rad) and speed (rad/s) of a settled arm.
SETTLE_Q, SETTLE_QD = 0.01, 0.05
#: Longest wait for an arm to settle after its action's nominal end (s).
SETTLE_TIMEOUT = 1.0
#: The held object has left the fingers when its centre moved this far in the hand frame (m).
DROP_DISTANCE = 0.03
#: Drops are checked every this many time steps (20 Hz).
CHECK_EVERY = 12


@dataclass
class _Hand:
    """One arm's simulated state between ticks."""

    q: np.ndarray  # commanded (held) joint target
    opening: float = tp.FINGER_MAX_OPENING  # commanded finger travel
    held: int | None = None  # object index held
    body: int | None = None  # its body id
    rel: np.ndarray | None = None  # its centre in the grasp frame at grasp time
    weld: int | None = None


class _Lane(NamedTuple):
    """One timeline interval on the tick grid: it runs in ticks ``start <= n < end``."""

    start: int
    end: int
    row: Placed


def _tick_of(t: float) -> int:
    """The first tick at or after ``t`` (s); intervals that meet share their boundary tick."""
    return math.ceil(t / TIME_STEP - 1e-6)


@dataclass
class StepResult:
    """What one MMAS step (or one stretch of a timeline) did in the simulation.

    Attributes:
        duration: Simulated seconds the step took (until every arm settled).
        dropped: Objects that left the fingers during the step, with the action then running.
        unsettled: Robots that had not settled when :data:`SETTLE_TIMEOUT` ran out.
    """

    duration: float
    dropped: list[tuple[int, str]] = field(default_factory=list)
    unsettled: list[int] = field(default_factory=list)


class Dynamics:
    """Dynamic execution of MMAS steps on the arms of one :class:`Sim`.

    Attributes:
        sim: The simulator (its world also serves the planner, kinematically).
        robots: Its arms.
        weld: Whether a fixed constraint holds the object once the fingers closed (off by default).
        time: Simulated seconds so far this episode.
        arm_contacts: Ticks this episode in which an arm touched another arm or an object
            another arm held (module docs).
        radii: Object index -> radius.
        on_tick: Called with the simulated time after every time step of an MMAS step
            (e.g. to record frames), or None.
    """

    def __init__(self, sim: Sim, robots: list[Panda], weld: bool = False) -> None:
        self.sim, self.robots, self.weld = sim, robots, bool(weld)
        # The Franka Hand's fingers are driven by one motor through a rack: they move
        # symmetrically, so a grasp centres the object. Two independent finger motors
        # of equal force would let the object drift to one finger's limit.
        for arm in robots:
            sim.gear(arm.body, FINGER_JOINTS[0], FINGER_JOINTS[1], -1.0, 2 * GRASP_FORCE)
        self.time = 0.0
        self.arm_contacts = 0
        self._ticks = 0  # timeline ticks run this episode (run_timeline)
        self.hands = [_Hand(arm.standby_q.copy()) for arm in robots]
        self.radii: dict[int, float] = {}
        self.on_tick: Callable[[float], None] | None = None
        self._sent = [-1.0] * len(robots)  # the finger opening last commanded, per arm
        # Every pair of an arm's links (the base is -1).
        self._self_pairs: dict[int, list[tuple[int, int]]] = {}
        for arm in robots:
            links = [-1, *sorted(sim.link_parents(arm.body))]
            self._self_pairs[arm.body] = [(a, b) for a in links for b in links if a < b]

    def self_collisions(self, enable: bool) -> None:
        """Switch the arms' self-collisions on (planning) or off (stepping).

        Why: the planner checks self-contacts, so the arms are loaded with
        self-collision, but tracking a planned, self-collision-free trajectory
        needs none, and Bullet's self-collision pairs cost three quarters of a step
        (1.6 ms against 0.4 ms at N = 20). Switched back on, the planner's contact
        queries give what they gave before (``tests/test_physics.py`` compares them
        over random configurations; planned-mode episodes are unchanged).
        """
        for body, pairs in self._self_pairs.items():
            self.sim.collide_links(body, pairs, enable)

    def reset(self, bodies: dict[int, tuple[float, float]], radii: dict[int, float]) -> None:
        """New episode: gravity and time step, every body's friction.

        Args:
            bodies: Object body id -> (mass, friction).
            radii: Object index -> radius (the fingers' pre-grasp opening).
        """
        self.radii = dict(radii)
        sim = self.sim
        sim.setup_dynamics(TIME_STEP, SOLVER_ITERATIONS)
        for name, body in sim.bodies.items():
            if name == "shelf" or name.startswith("table_"):
                sim.set_dynamics(body, -1, lateralFriction=DEFAULT_FRICTION)
        for arm in self.robots:
            for j in FINGER_JOINTS:
                sim.set_dynamics(arm.body, j, lateralFriction=FINGER_FRICTION, spinningFriction=SPIN_FRICTION)
        for body, (mass, friction) in bodies.items():
            sim.set_dynamics(
                body,
                -1,
                mass=mass,
                lateralFriction=friction,
                spinningFriction=SPIN_FRICTION,
            )
            # Resting cylinders sleep (an arm's contact wakes them): a step with 20
            # awake cylinders costs three times one with them asleep.
            sim.allow_sleep(body)
        for hand in self.hands:  # a weld left from an episode cut short
            if hand.weld is not None:
                sim.remove_constraint(hand.weld)
        self.time = 0.0
        self.arm_contacts = self._ticks = 0
        self.hands = [_Hand(arm.standby_q.copy()) for arm in self.robots]
        self._sent = [-1.0] * len(self.robots)
        for arm in self.robots:
            arm.reset()

    # -- one MMAS step ---------------------------------------------------------
    def run_step(self, actions: dict[int, Action], body_of) -> StepResult:
        """Run one synchronised step: every action starts now; returns when all settled.

        Args:
            actions: Robot -> action (its ``motion`` a planned trajectory).
            body_of: Object index -> body id (None if the body is gone).
        """
        result = StepResult(0.0)
        self._start(actions)
        ends = {r: a.motion.duration for r, a in actions.items()}
        done: set[int] = set()
        tick = 0
        while len(done) < len(actions):
            t = tick * TIME_STEP  # counted in ticks: no rounding drift over an episode
            tick = self._tick({r: (a, t) for r, a in actions.items() if r not in done}, body_of, tick, actions, result)
            done |= {r for r in actions if r not in done and self._finished(r, tick * TIME_STEP, ends[r], result)}
        self._check_drops(actions, result)
        result.duration = tick * TIME_STEP
        self.time += result.duration
        return result

    # -- an asynchronous timeline ----------------------------------------------
    def run_timeline(self, rows: Sequence[Placed], until: float | None, body_of) -> StepResult:
        """Run a timeline from where the last call stopped up to ``until`` (module docs).

        Each call continues the simulated clock (tick 0 is the episode's start); the
        intervals that start before ``until`` must not change afterwards
        (``Timeline.fixed_time``), the later ones may.

        Args:
            rows: Every interval of the timeline (``Timeline.timeline``), holds included.
            until: Run the ticks before this time (s); None: every interval, then until
                every arm settled (at most :data:`SETTLE_TIMEOUT` more), the episode's end.
            body_of: Object index -> body id (None if the body is gone).

        Returns:
            The simulated seconds run by this call, and the drops during them (with the
            kind of the interval then running, "wait" for a hold or an idle arm).
        """
        lanes: list[list[_Lane]] = [[] for _ in self.robots]
        for row in rows:  # by start: each robot's intervals in their order
            lanes[row.robot].append(_Lane(_tick_of(row.start), _tick_of(row.end), row))
        last = max((lane[-1].end for lane in lanes if lane), default=0)
        stop = last if until is None else _tick_of(until)
        first = n = self._ticks
        # Intervals that ended before this call had their end events then.
        cursors = [next((i for i, x in enumerate(lane) if x.end >= first), len(lane)) for lane in lanes]
        result = StepResult(0.0)
        current: dict[int, Action] = {}
        while n < stop:
            current, active = self._enter(lanes, cursors, n, first, body_of)
            n = first + self._tick(active, body_of, n - first, current, result)
        if until is None:  # the last end events, then every arm settles
            current, _ = self._enter(lanes, cursors, n, first, body_of)
            timeout = stop + round(SETTLE_TIMEOUT / TIME_STEP)
            while unsettled := [r for r in range(len(self.robots)) if not self._settled(r)]:
                if n >= timeout:
                    result.unsettled = unsettled
                    break
                n = first + self._tick({}, body_of, n - first, current, result)
        self._check_drops(current, result)
        result.duration = (n - first) * TIME_STEP
        self._ticks = n
        self.time += result.duration
        return result

    def _enter(
        self, lanes: list[list[_Lane]], cursors: list[int], n: int, first: int, body_of
    ) -> tuple[dict[int, Action], dict[int, tuple[Action, float]]]:
        """Tick ``n`` of a timeline, robot by robot: end events, starts, holds.

        An action whose interval ended has its end events now if its last tick fell
        just short of them (rounding to the tick grid). A pick starting now opens the
        fingers to the pre-grasp opening, as a step does; a hold or an idle arm starting
        now (or at the call's first tick, after the planner posed the bodies) holds the
        pose the arm's last action ended in.

        Returns:
            (robot -> the action or hold running, robot -> (action, its local time)).
        """
        current: dict[int, Action] = {}
        active: dict[int, tuple[Action, float]] = {}
        for r, lane in enumerate(lanes):
            hand, i, ended = self.hands[r], cursors[r], False
            while i < len(lane) and lane[i].end <= n:
                if lane[i].row.kind != "wait":
                    a = lane[i].row.action
                    self._command(r, a, a.duration, body_of)
                ended, i = True, i + 1
            cursors[r] = i
            lane_now = lane[i] if i < len(lane) and lane[i].start <= n else None
            if lane_now is None or lane_now.row.kind == "wait":
                if ended or n == first or (lane_now is not None and lane_now.start == n):
                    self._drive(r, hand.q, np.zeros(7))
            else:
                a = lane_now.row.action
                if a.kind == "pick" and lane_now.start == n:
                    hand.opening = tp.pregrasp_opening(self.radii[a.obj])
                active[r] = (a, n * TIME_STEP - lane_now.row.start)
            if lane_now is not None:
                current[r] = lane_now.row.action
            if n == first:
                self._fingers(r, hand.opening)
        return current, active

    # -- the tracking, tick by tick --------------------------------------------
    def _tick(
        self, active: dict[int, tuple[Action, float]], body_of, tick: int, running: dict[int, Action], result
    ) -> int:
        """One time step: every running action's command at its local time, then the checks.

        Shared by steps and timelines: after ``stepSimulation`` the arm contacts are
        counted, ``on_tick`` is called, and every :data:`CHECK_EVERY` ticks the drops.

        Args:
            active: Robot -> (action, seconds since it started); the other arms keep
                their last command.
            body_of: Object index -> body id.
            tick: Ticks run so far in this step (or this stretch of a timeline).
            running: Robot -> the action or hold it runs (the kind a drop is reported with).
            result: Where drops go.

        Returns:
            ``tick + 1``.
        """
        for r, (a, t) in active.items():
            self._command(r, a, t, body_of)
        self.sim.step()
        self.arm_contacts += self._arms_touch()
        tick += 1
        if self.on_tick is not None:
            self.on_tick(self.time + tick * TIME_STEP)
        if tick % CHECK_EVERY == 0:
            self._check_drops(running, result)
        return tick

    def _arms_touch(self) -> bool:
        """Whether two arms, or an arm and an object another arm holds, touch after the last step."""
        arms = [arm.body for arm in self.robots]
        for k, a in enumerate(arms):
            if any(self.sim.touching(a, b) for b in arms[k + 1 :]):
                return True
        for r, hand in enumerate(self.hands):
            if hand.body is not None and any(self.sim.touching(b, hand.body) for q, b in enumerate(arms) if q != r):
                return True
        return False

    def _start(self, actions: dict[int, Action]) -> None:
        """Idle arms hold their pose; a pick starts with the fingers at the pre-grasp opening."""
        for r, hand in enumerate(self.hands):
            if r not in actions:
                self._drive(r, hand.q, np.zeros(7))
            elif actions[r].kind == "pick":
                hand.opening = tp.pregrasp_opening(self.radii[actions[r].obj])
            self._fingers(r, hand.opening)

    def _finished(self, r: int, t: float, end: float, result: StepResult) -> bool:
        """Whether robot ``r``'s action is over at ``t``: run, and settled (or out of time)."""
        if t < end:
            return False
        if self._settled(r):
            return True
        if t >= end + SETTLE_TIMEOUT:
            result.unsettled.append(r)
            return True
        return False

    def settle_objects(
        self, bodies: list[int], timeout: float = 1.0, speed: float = 0.01, freeze: bool = False
    ) -> float:
        """Step (arms holding) until ``bodies`` move slower than ``speed`` (m/s), at most ``timeout`` s.

        The arms hold their last targets, or with ``freeze`` the joint positions they
        have now (stopped in the middle of a motion; for a copy of the state only).
        """
        t = 0.0
        for r, hand in enumerate(self.hands):
            q = self.sim.joint_states(self.robots[r].body, ARM_JOINTS)[0] if freeze else hand.q
            self._drive(r, q, np.zeros(7))
        while t < timeout:
            if all(np.linalg.norm(self.sim.base_velocity(b)[0]) < speed for b in bodies):
                break
            self.sim.step()
            t += TIME_STEP
        self.time += t
        return t

    # -- control ---------------------------------------------------------------
    def _command(self, r: int, a: Action, t: float, body_of) -> None:
        tr, hand = a.motion, self.hands[r]
        k = int(np.searchsorted(tr.t, t, side="right"))
        if k >= len(tr.t):
            q, qd = tr.q[-1], np.zeros(7)
        else:
            w = (t - tr.t[k - 1]) / (tr.t[k] - tr.t[k - 1])
            q = tr.q[k - 1] + w * (tr.q[k] - tr.q[k - 1])
            qd = tr.qd[k - 1] + w * (tr.qd[k] - tr.qd[k - 1])
        hand.q = tr.q[-1]
        self._drive(r, q, qd)
        moving = t < tr.t[-1]
        if a.kind == "pick" and not moving and hand.held is None and hand.opening > 0:
            hand.opening = 0.0  # close: the force cap squeezes the object
        if a.kind == "pick" and not moving and hand.held is None and t >= a.motion.duration - TIME_STEP:
            self._grasped(r, a.obj, body_of(a.obj))
        if a.kind == "place" and not moving and hand.held is not None:
            self._release(r)
        if a.kind == "standby" and tr.carry is None:
            hand.opening = tp.FINGER_MAX_OPENING
        if hand.opening != self._sent[r]:  # a motor keeps its command: send changes only
            self._fingers(r, hand.opening)

    def _drive(self, r: int, q: np.ndarray, qd: np.ndarray) -> None:
        self.sim.drive_joints(self.robots[r].body, ARM_JOINTS, q, qd, PANDA_TORQUE, KP, KD)

    def _fingers(self, r: int, opening: float) -> None:
        self._sent[r] = opening
        body = self.robots[r].body
        for j in FINGER_JOINTS:
            self.sim.drive_joint(body, j, opening, GRASP_FORCE, tp.FINGER_SPEED)

    def _settled(self, r: int) -> bool:
        q, qd = self.sim.joint_states(self.robots[r].body, ARM_JOINTS)
        return bool(np.all(np.abs(q - self.hands[r].q) < SETTLE_Q) and np.all(np.abs(qd) < SETTLE_QD))

    # -- grasp -----------------------------------------------------------------
    def _in_hand(self, r: int, body: int) -> np.ndarray:
        hp, hq = self.sim.link_pose(self.robots[r].body, EE_LINK)
        ip, iq = Sim.invert_transform(hp, hq)
        return Sim.multiply_transforms(ip, iq, self.sim.get_pose(body)[0], (0, 0, 0, 1))[0]

    def _grasped(self, r: int, obj: int, body: int | None) -> None:
        if body is None:
            return
        hand = self.hands[r]
        hand.held, hand.body, hand.rel = obj, body, self._in_hand(r, body)
        if self.weld:
            hp, hq = self.sim.link_pose(self.robots[r].body, EE_LINK)
            ip, iq = Sim.invert_transform(hp, hq)
            pos, quat = Sim.multiply_transforms(ip, iq, *self.sim.get_pose(body))
            hand.weld = self.sim.weld(self.robots[r].body, EE_LINK, body, pos, quat)

    def _release(self, r: int) -> None:
        hand = self.hands[r]
        if hand.weld is not None:
            self.sim.remove_constraint(hand.weld)
        hand.held = hand.body = hand.rel = hand.weld = None
        hand.opening = tp.FINGER_MAX_OPENING

    def _check_drops(self, actions: dict[int, Action], result: StepResult) -> None:
        for r, hand in enumerate(self.hands):
            if hand.held is None:
                continue
            if np.linalg.norm(self._in_hand(r, hand.body) - hand.rel) > DROP_DISTANCE:
                kind = actions[r].kind if r in actions else "wait"
                result.dropped.append((hand.held, kind))
                self._release(r)
                self.hands[r].opening = 0.0  # the fingers stay closed, as a real hand's would

"""Running MMAS steps in a dynamic simulation: torque-limited arms, force-closed fingers.

Motion layer (beside ``validation``): :class:`Dynamics` executes one synchronised MMAS
step of planned trajectories with ``stepSimulation`` at the fixed :data:`TIME_STEP`
and reports what the simulation did (drops, simulated seconds). The physics executor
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
* A drop: the held object's centre leaves its grasp pose in the hand frame by more
  than :data:`DROP_DISTANCE`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from dual_retrieval_env.arm import time_parameterisation as tp
from dual_retrieval_env.mmas.schedule import Action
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


@dataclass
class StepResult:
    """What one MMAS step did in the simulation.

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
            for r, a in actions.items():
                if r not in done:
                    self._command(r, a, t, body_of)
            self.sim.step()
            tick += 1
            if self.on_tick is not None:
                self.on_tick(self.time + tick * TIME_STEP)
            if tick % CHECK_EVERY == 0:
                self._check_drops(actions, result)
            done |= {r for r in actions if r not in done and self._finished(r, tick * TIME_STEP, ends[r], result)}
        self._check_drops(actions, result)
        result.duration = tick * TIME_STEP
        self.time += result.duration
        return result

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

    def settle_objects(self, bodies: list[int], timeout: float = 1.0, speed: float = 0.01) -> float:
        """Step (arms holding) until ``bodies`` move slower than ``speed`` (m/s), at most ``timeout`` s."""
        t = 0.0
        for r, hand in enumerate(self.hands):
            self._drive(r, hand.q, np.zeros(7))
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

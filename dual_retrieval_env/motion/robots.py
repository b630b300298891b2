"""One Franka Panda arm in a :class:`~dual_retrieval_env.sim.client.Sim`: IK, grasps, slots.

Why this module: motion planning needs a handful of arm facts -- horizontal side-grasp
poses, a robust IK that rejects joint-limit violations, a predefined standby pose
and predefined place slots -- and they are the same for every planner, so they live
here, next to the URDF, instead of inside the planner.

Conventions (documented choices):

* Base: ``franka_panda/panda.urdf`` fixed at (x, y, ``ROBOT_BASE_Z``) facing +y.
* End-effector frame: ``panda_grasptarget`` (link 11, 0.105 m in front of the hand
  origin, between the finger tips). Hand z = approach direction (horizontal), hand y =
  finger axis (horizontal, so fingers close horizontally), hand x = up (+z world); with
  x up the wrist's bulge stays above the hand instead of scraping the floor.
* Grasp height rule: the grasp frame sits ``GRASP_BELOW_TOP`` = 0.025 m below the
  object's top, but never below half its height: ``z = max(h - 0.025, h / 2)``. The
  finger pads (about 0.02 m tall) then hold the upper part of the cylinder and the
  hand (0.063 m tall, 0.2 m wide across the finger axis) sweeps the band
  ``[z - 0.032, z + 0.032]``; the wrist (links 5-6) hangs up to ~0.15 m below ``z``
  behind the hand, so grasps deep in the shelf need ``z >= MIN_GRASP_Z`` (0.15 m),
  i.e. cylinders at least 0.175 m tall.
* Reach: no fixed band. Where an arm can grasp, and from which yaw, is its measured
  capability map (:mod:`dual_retrieval_env.arm.capability`), which replaced the T-graph's
  former 0.40-0.86 m reach band (the one figure the docs quote for that band).
* Place slots: ``N_SLOTS`` slots per robot on an arc of radius ``SLOT_RADIUS`` around
  its base, on its outer side, outside the shelf, on slim pedestals (top z = 0.08)
  (raised so that even a 0.12 m cylinder's grasp height is within the arm's
  horizontal-grasp band at the slot distance). Slots are
  used round robin; when a slot comes round again the object standing there is
  cleared away (its body deleted), so any number of relocations per episode works.
  Objects standing in slots are not obstacles for planning (they are out of the way
  of the radial place approaches by construction).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from dual_retrieval_env.arm import capability
from dual_retrieval_env.sim.bodies import ROBOT_BASE_Z
from dual_retrieval_env.sim.client import Sim
from dual_retrieval_env.tgraph.corridor import DEFAULT_GEOMETRY
from dual_retrieval_env.world.places import (  # noqa: F401  (re-exported for the motion layer)
    N_SLOTS,
    SLOT_ANGLES,
    SLOT_RADIUS,
    STANDBY_BEARING,
    STANDBY_DIST,
    STANDBY_Z,
    bearing_dir,
    outer_side,
    slot_positions,
    standby_position,
)
from dual_retrieval_env.world.scene import Scene, SceneObject

PANDA_URDF = "franka_panda/panda.urdf"
ARM_JOINTS = tuple(range(7))
FINGER_JOINTS = (9, 10)
HAND_LINK = 8
EE_LINK = 11
#: Grasp frame depth below the object's top (m): one value shared with the T-graph.
GRASP_BELOW_TOP = DEFAULT_GEOMETRY.grasp_below_top
#: Lowest grasp height (m above the shelf floor) at which the Panda's wrist (link 6,
#: which hangs ~0.14 m below a horizontal hand because of joint 6's limit) clears the
#: shelf floor deep in the shelf. Measured: at 0.14 m 17 % of the shelf grid is
#: reachable collision-free, at 0.15 m 88 %.
MIN_GRASP_Z = 0.15
#: Rest pose: horizontal hand pointing forward, hand x up. With q1 = q3 = q5 = 0 the
#: hand is horizontal and forward when q6 = q2 - q4 + pi/2, and x is up when q7 = pi/4.
#: Joint 6's upper limit (3.82) then bounds how steeply the forearm may point down,
#: which is why horizontal grasps need the shoulder well below the grasp height.
REST_Q = np.array([0.0, 0.0, 0.0, -1.6, 0.0, 1.6 + math.pi / 2, math.pi / 4])


def grasp_height(height: float) -> float:
    """World z of the grasp frame for a cylinder of ``height`` standing at z = 0.

    ``max(h - GRASP_BELOW_TOP, h / 2)``. Cylinders shorter than
    ``MIN_GRASP_Z + GRASP_BELOW_TOP`` (0.175 m) get a grasp below ``MIN_GRASP_Z``
    which is only reachable near the opening (the wrist would hit the floor deeper in).
    """
    return float(DEFAULT_GEOMETRY.grasp_height(height))


def side_grasp_quat(approach_xy: Sequence[float]) -> np.ndarray:
    """Hand quaternion for a horizontal side grasp approaching along ``approach_xy``."""
    a = np.array([approach_xy[0], approach_xy[1], 0.0], dtype=float)
    n = np.linalg.norm(a)
    if n < 1e-9:
        raise ValueError("approach direction must be non-zero")
    z = a / n
    x = np.array([0.0, 0.0, 1.0])
    y = np.cross(z, x)
    return Sim.quat_from_matrix(np.stack([x, y, z], axis=1))


class Panda:
    """A Franka Panda arm with a fixed base, facing +y.

    Attributes:
        sim: The simulator holding the arm.
        index: Robot index in the scene.
        name: Body name in ``sim.bodies`` (``"panda_<index>"``).
        body: pybullet body id.
        lower, upper, vmax: (7,) arm joint limits and velocity limits (URDF; timing
            uses the datasheet limits of :mod:`dual_retrieval_env.arm.time_parameterisation` instead).
        standby_q: (7,) predefined standby configuration.
    """

    def __init__(
        self, sim: Sim, index: int, base_xy: Sequence[float], base_z: float | None = None, side: float | None = None
    ) -> None:
        """Load the arm (or re-pose it if ``panda_<index>`` exists in ``sim``).

        Args:
            sim: The simulator.
            index: Robot index (names the body).
            base_xy: Base position on the floor plane.
            base_z: Base height; ``ROBOT_BASE_Z`` (:mod:`dual_retrieval_env.sim.bodies`) if None.
            side: Outer side (-1 = -x, +1 = +x) for standby and slots; from the
                sign of ``base_xy[0]`` if None.
        """
        base_z = ROBOT_BASE_Z if base_z is None else base_z
        self.sim, self.index, self.name = sim, index, f"panda_{index}"
        if side is None:
            side = math.copysign(1.0, base_xy[0]) if abs(base_xy[0]) > 1e-9 else (-1.0 if index % 2 == 0 else 1.0)
        self.side = float(side)
        self.base = np.array([base_xy[0], base_xy[1], base_z], dtype=float)
        self.body = sim.load_robot(self.name, PANDA_URDF, self.base, self._base_quat())
        info = [j for j in sim.joint_info(self.body) if j["type"] != "fixed"]
        self.movable = [j["index"] for j in info]
        self._lo_all = np.array([j["lower"] for j in info])
        self._hi_all = np.array([j["upper"] for j in info])
        arm = [j for j in sim.joint_info(self.body) if j["index"] in ARM_JOINTS]
        self.lower = np.array([j["lower"] for j in arm])
        self.upper = np.array([j["upper"] for j in arm])
        self.vmax = np.array([j["vmax"] for j in arm])
        self._attached: tuple[int, np.ndarray, np.ndarray] | None = None
        self._table: np.ndarray | None = None
        self.standby_q = self._compute_standby()
        self.reset()

    @staticmethod
    def _base_quat() -> np.ndarray:
        return Sim.quat_from_matrix(np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]))  # local x -> world +y

    def set_base(self, base_xy: Sequence[float]) -> None:
        """Move the base (when a new scene has other robot positions)."""
        if np.allclose(base_xy, self.base[:2]):
            return
        self.base[:2] = base_xy
        self.sim.set_pose(self.body, self.base, self._base_quat())
        self.standby_q = self._compute_standby()
        self.reset()

    def standby_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Grasp-frame pose (pos, quat) of the standby configuration."""
        pos = standby_position(self.base[:2], self.side)
        return pos, side_grasp_quat(bearing_dir(self.side, STANDBY_BEARING))

    def _compute_standby(self) -> np.ndarray:
        self.release()
        pos, quat = self.standby_pose()
        q = self.ik(pos, quat)
        if q is None:
            raise RuntimeError(f"{self.name}: no IK for the standby pose at {pos}")
        return q

    # -- state ---------------------------------------------------------------------
    def reset(self) -> None:
        """Drop any carried object, open the fingers, go to standby."""
        self.release()
        self.set_q(self.standby_q)
        self.set_fingers(0.04)

    def set_q(self, q: Sequence[float]) -> None:
        """Set the 7 arm joints; a carried object follows the hand."""
        self.sim.set_joints(self.body, ARM_JOINTS, q)
        if self._attached is not None:
            body, rp, rq = self._attached
            hp, hq = self.sim.link_pose(self.body, EE_LINK)
            self.sim.set_pose(body, *Sim.multiply_transforms(hp, hq, rp, rq))

    def q(self) -> np.ndarray:
        """Current arm configuration (7,)."""
        return self.sim.get_joints(self.body, ARM_JOINTS)

    def set_fingers(self, opening: float) -> None:
        """Set each finger's travel (0 closed .. 0.04 open)."""
        self.sim.set_joints(self.body, FINGER_JOINTS, (opening, opening))

    def ee_position(self) -> np.ndarray:
        """World position of the grasp frame (between the finger tips)."""
        return self.sim.link_pose(self.body, EE_LINK)[0]

    def ee_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """World position and quaternion of the grasp frame."""
        return self.sim.link_pose(self.body, EE_LINK)

    # -- grasping ------------------------------------------------------------------
    @property
    def attached(self) -> int | None:
        """Body id of the carried object, or None."""
        return None if self._attached is None else self._attached[0]

    @property
    def attachment(self) -> tuple[int, np.ndarray, np.ndarray] | None:
        """The carried object and its pose in the grasp frame (body, position, quaternion), or None."""
        return self._attached

    def attach(self, body: int, drop: float | None = None) -> None:
        """Rigidly attach ``body`` to the hand.

        Args:
            body: The cylinder's body id.
            drop: If given, use the canonical side-grasp transform: the cylinder
                upright, its axis through the grasp frame, its centre ``drop`` metres
                below it (``grasp_height(h) - h / 2``). Otherwise keep the current
                relative pose.
        """
        if drop is not None:
            rel_q = Sim.quat_from_matrix(np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]]))  # cyl z -> hand x (up)
            self._attached = (body, np.array([-drop, 0.0, 0.0]), rel_q)
            self.set_q(self.q())
            return
        hp, hq = self.sim.link_pose(self.body, EE_LINK)
        ip, iq = Sim.invert_transform(hp, hq)
        rp, rq = Sim.multiply_transforms(ip, iq, *self.sim.get_pose(body))
        self._attached = (body, rp, rq)

    def release(self) -> None:
        """Let go of the carried object (it stays where it is)."""
        self._attached = None

    def grasp_pose(self, obj: SceneObject, approach_dir_xy: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
        """Grasp-frame pose for a horizontal side grasp of ``obj``.

        The grasp frame is on the cylinder's axis at :func:`grasp_height`, the hand
        pointing along ``approach_dir_xy`` with the fingers closing horizontally.
        """
        return np.array([obj.x, obj.y, grasp_height(obj.height)]), side_grasp_quat(approach_dir_xy)

    # -- inverse kinematics --------------------------------------------------------
    def ik(
        self,
        pos: Sequence[float],
        quat: Sequence[float],
        seed: Sequence[float] | None = None,
        pos_tol: float = 1e-3,
        ang_tol: float = 0.02,
        iters: int = 12,
        null_space: bool = True,
    ) -> np.ndarray | None:
        """A joint configuration putting the grasp frame at (pos, quat), or None.

        Deterministic: IK starts from ``seed`` if given, else from the seeds of
        :meth:`ik_seeds`; the first half of the rounds uses null-space arrays over all
        9 movable joints (bullet3 #3199: shorter arrays are ignored) to stay near the
        seed, the second half plain IK, which removes the few-mm residual the
        null-space pull leaves. Each round restarts from the previous result
        (``resetJointState``) until the position residual is below ``pos_tol`` and
        the orientation error below ``ang_tol``. Solutions outside the joint limits
        are rejected. The arm is left at the last configuration tried.

        ``null_space=False`` skips the null-space rounds: from a seed close to the
        answer (the previous point of a Cartesian line) plain IK converges in a round
        or two and stays on the seed's branch anyway.
        """
        pos, quat = np.asarray(pos, float), np.asarray(quat, float)
        seeds = [np.asarray(seed, dtype=float)] if seed is not None else self.ik_seeds(pos, quat)
        for s in seeds:
            q = self._ik_from(pos, quat, s, pos_tol, ang_tol, iters, iters // 2 if null_space else 0)
            if q is not None:
                return q
        return None

    def ik_seeds(self, pos: np.ndarray, quat: np.ndarray) -> list[np.ndarray]:
        """Deterministic IK seeds: planar-table guesses turned towards the target.

        The planar family (q1 = q3 = q5 = 0, hand horizontal) is tabulated once by
        forward kinematics; the entry nearest to the target's (distance, height) in
        the base frame, rotated by q1, is an excellent starting point.
        """
        rel = pos - self.base
        dist, height = math.hypot(rel[0], rel[1]), rel[2]
        radial = math.atan2(-rel[0], rel[1])  # yaw from the robot's forward (+y)
        appr = Sim.matrix_from_quat(quat)[:, 2]
        approach = math.atan2(-appr[0], appr[1])
        table = self._planar_table()
        out = []
        for yaw in (approach, radial, 0.5 * (approach + radial)):
            wrist = dist * math.cos(approach - radial) if yaw == approach else dist
            k = int(np.argmin(np.hypot(table[:, 0] - wrist, table[:, 1] - height)))
            q = REST_Q.copy()
            q[1], q[3], q[5] = table[k, 2], table[k, 3], table[k, 2] - table[k, 3] + math.pi / 2
            q[0] = float(np.clip(yaw, self.lower[0], self.upper[0]))
            out.append(q)
        out.append(REST_Q.copy())
        return out

    def _planar_table(self) -> np.ndarray:
        """(K, 4) rows (forward distance, height, q2, q4) of the planar family."""
        if getattr(self, "_table", None) is None:
            rows, saved = [], self.q()
            for q2 in np.arange(-0.6, 1.7, 0.05):
                for q4 in np.arange(-3.0, -0.1, 0.05):
                    q6 = q2 - q4 + math.pi / 2
                    if not self.lower[5] < q6 < self.upper[5]:
                        continue
                    self.sim.set_joints(self.body, ARM_JOINTS, [0, q2, 0, q4, 0, q6, math.pi / 4])
                    rel = self.ee_position() - self.base
                    rows.append((self._forward(rel), rel[2], q2, q4))
            self.sim.set_joints(self.body, ARM_JOINTS, saved)
            self._table = np.array(rows)
        return self._table

    def _forward(self, rel: np.ndarray) -> float:
        return float(rel[1])  # the base faces +y

    def _ik_from(self, pos, quat, seed, pos_tol, ang_tol, iters, null_rounds) -> np.ndarray | None:
        fingers = self.sim.get_joints(self.body, FINGER_JOINTS)
        rest = np.concatenate([seed, fingers])
        ranges = self._hi_all - self._lo_all
        self.set_q(seed)
        for it in range(iters):
            # null-space IK keeps the solution near the seed; the last rounds refine without it
            r = rest if it < null_rounds else None
            sol = self.sim.inverse_kinematics(self.body, EE_LINK, pos, quat, self._lo_all, self._hi_all, ranges, r)
            q = np.asarray(sol[:7])
            self.set_q(q)
            p, o = self.ee_pose()
            if np.linalg.norm(p - pos) < pos_tol and _quat_angle(o, quat) < ang_tol:
                if np.all(q >= self.lower - 1e-6) and np.all(q <= self.upper + 1e-6):
                    return q
                return None
        return None

    def ik_error(self, q: Sequence[float], pos: Sequence[float]) -> float:
        """Position error (m) of configuration ``q`` for target ``pos`` (test helper)."""
        self.set_q(q)
        return float(np.linalg.norm(self.ee_position() - np.asarray(pos)))


def _quat_angle(a: Sequence[float], b: Sequence[float]) -> float:
    """Rotation angle (rad) between two unit quaternions."""
    d = abs(float(np.dot(a, b)))
    return 2.0 * math.acos(min(1.0, d))


def make_robots(sim: Sim, scene: Scene, existing: list[Panda] | None = None) -> list[Panda]:
    """Create (or re-pose) one Panda per scene robot, reusing loaded arms."""
    robots = list(existing or [])
    for r, base in enumerate(scene.robots):
        if r < len(robots):
            robots[r].set_base(base)
            robots[r].reset()
        else:
            robots.append(Panda(sim, r, base))
    return robots[: scene.num_robots]


@dataclass(frozen=True, eq=False)
class ArmLayout:
    """What one arm's tasks read of its scene's layout (the shelf, its base among the others).

    The same for every task of an episode, so resolved once per layout
    (:func:`arm_layouts`) and handed to the planning of each task, not looked up again
    from the scene's robot index.

    Attributes:
        capability: The arm's capability map in the layout
            (:func:`~dual_retrieval_env.arm.capability.for_robot`): its measured postures
            seed the IK, so the arm takes the posture the T-graph's verdict was based on.
        slots: (N_SLOTS, 2) the arm's place slot centres (:func:`slot_positions`), read-only.
    """

    capability: capability.CapabilityMap
    slots: np.ndarray


def arm_layouts(scene: Scene) -> list[ArmLayout]:
    """Every robot's :class:`ArmLayout` in ``scene``'s layout, robot 0 first."""
    out = []
    for r in range(scene.num_robots):
        slots = slot_positions(scene, r)
        slots.flags.writeable = False  # shared by every task of the layout
        out.append(ArmLayout(capability.for_robot(scene, r), slots))
    return out

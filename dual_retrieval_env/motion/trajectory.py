"""What the motion layer produces: timed trajectories and task motions, and its constants.

A :class:`Trajectory` is one action primitive of one robot (pick, standby or place),
a :class:`TaskMotion` the four of a relocation task, or why they could not be planned.
The constants are the validity rule's (see :mod:`dual_retrieval_env.motion`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dual_retrieval_env.arm import capability

# The package (motion/__init__.py) re-exports these names; its __all__ is the list.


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

    def at_times(self, times: np.ndarray) -> np.ndarray:
        """(len(times), 7) configurations at ``times``: row i equals ``at(times[i])``."""
        return np.column_stack([np.interp(times, self.t, self.q[:, j]) for j in range(self.q.shape[1])])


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


class PlanningFailed(Exception):
    """Planning failed with a reason (caught by :meth:`MotionPlanner.plan_task`)."""

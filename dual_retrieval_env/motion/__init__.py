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

Most samples are far from everything: the separation certificates
(:mod:`~dual_retrieval_env.motion.separation`) prove that from the arm's convex hulls
without pybullet, a whole segment at a time, and only the samples they cannot prove are
queried. A certified sample is one the query would pass, so the verdicts are the
query's (``tests/test_separation.py``); ``MotionPlanner(separation=False)`` queries
every sample.

What the contact query enforces (``python -m benchmarks.separation_probe contacts``):
Bullet reports a pair of compound colliders only where the children's AABBs overlap,
so a pair closer than ``MARGIN`` is seen only when its AABBs overlap (a cylinder
2.9 mm from the hand, or 0.5 mm from a box body, is not reported and passes); the
rule above is the verdict of the reported contacts. Raising the contact breaking
threshold makes some of those pairs reported (arm against cylinder), so it would
change verdicts; it is left at Bullet's default.

Determinism: no wall clock enters any result. OMPL is reseeded with a seed derived
from (seed, robot, object, segment) right before each fresh ``SimpleSetup``, and it
terminates on a budget of validity checks, not on time. ``planning_time`` is reported
but never used.

Durations are a real Panda's (:mod:`dual_retrieval_env.arm.time_parameterisation`): each dense path is
timed rest to rest under the datasheet velocity, acceleration and jerk limits, with
``speed`` and ``accel_scaling`` as MoveIt's velocity and acceleration scaling factors,
stopping at every corner of the collision-checked polyline so the executed path is
exactly the checked one. Gripper closing and opening take the finger travel over the
Franka Hand's finger speed.

Modules: :mod:`~dual_retrieval_env.motion.trajectory` (what the layer produces, its
constants), :mod:`~dual_retrieval_env.motion.segments` (validity, joint segments, RRT,
Cartesian lines), :mod:`~dual_retrieval_env.motion.separation`, :mod:`~dual_retrieval_env.motion.shapes`
and :mod:`~dual_retrieval_env.motion.separation_kernel` (separation certificates, on by
default; the kernel computes their bounds, compiled with numba),
:mod:`~dual_retrieval_env.motion.kinematic_execution` (execution and arm-arm conflicts),
:mod:`~dual_retrieval_env.motion.planner` (:class:`MotionPlanner`: tasks).
"""

from __future__ import annotations

from dual_retrieval_env.motion.planner import MotionPlanner
from dual_retrieval_env.motion.trajectory import (
    ENTRY_Y,
    LEVER,
    LIFT,
    LINE_TOL,
    MARGIN,
    MIN_ENTRY_COS,
    PRE,
    SELF_SKIP,
    STEP,
    TaskMotion,
    Trajectory,
)

__all__ = [
    "ENTRY_Y",
    "LEVER",
    "LIFT",
    "LINE_TOL",
    "MARGIN",
    "MIN_ENTRY_COS",
    "PRE",
    "SELF_SKIP",
    "STEP",
    "MotionPlanner",
    "TaskMotion",
    "Trajectory",
]

"""Durations a real Panda takes: time parameterisation of collision-checked joint paths.

Pure numpy plus ``ruckig`` (no simulator). The motion layer checks collisions on a
joint-space *polyline*: dense samples (``MotionPlanner.densify``) along straight
segments between waypoints. The executed motion must be exactly that polyline, so
time is assigned here without changing the geometry:

1. The dense path is split at its corners (direction changes beyond
   ``corner_tol``) into maximal straight segments q = q0 + s (q1 - q0), s in [0, 1].
2. Each segment moves rest to rest. The joint limits map to 1-D limits on s:
   v_s = min_j v_j / |dq_j|, a_s = min_j a_j / |dq_j|, j_s = min_j jerk_j / |dq_j|,
   with v_j, a_j, jerk_j the Panda datasheet limits times the MoveIt-style scaling
   factors (``max_velocity_scaling_factor`` scales v; ``max_acceleration_scaling_factor``
   scales a and jerk, so the jerk ramps keep their length relative to the
   acceleration phase).
3. Ruckig computes the time-optimal jerk-limited rest-to-rest profile s(t) of that
   single DoF, so every joint stays within its velocity, acceleration and jerk limit
   and the motion is exactly straight.
4. Every dense sample gets its time stamp by inverting s(t) at the sample's s
   (``Trajectory.get_first_time_at_position``; s(t) is strictly increasing inside a
   rest-to-rest profile), and its joint velocity qd = s'(t) (q1 - q0).

Why ruckig per straight segment, not toppra: toppra parameterises a smooth (spline)
path through the vertices, which departs from the collision-checked polyline near
every corner, so the executed arm would sweep space that was never checked. A
polyline has no finite-acceleration way through a corner without stopping, so the
exact choice is to stop at each corner, and a 1-DoF ruckig profile per segment is
then time-optimal for that segment and keeps the path exact. Ruckig also enforces
jerk limits, which libfranka requires of commanded joint trajectories (toppra only
handles velocity and acceleration). Stopping at corners is conservative: a blended
path (MoveIt's usual output) would be slightly faster and slightly off the polyline.

No extra samples are added in long, slow intervals (acceleration/deceleration near
rest): ``MotionPlanner.conflict`` samples two trajectories at the union of their
time stamps, and between consecutive stamps of the union each arm moves at most
between two of its own consecutive dense samples, i.e. at most the collision-check
step in Cartesian space, however long the interval lasts. At rest phases (corners,
grasp holds) the arm does not move, so its pose is already known there.

Gripper: the Franka Hand's fingers move at most 0.05 m/s each, 0.1 m/s in opening
width (``max_speed = 0.1`` m/s of the width commanded through libfranka's
``Gripper::move(width, speed)``, frankx ``Gripper::max_speed``,
https://pantor.github.io/frankx/classfrankx_1_1_gripper.html). Closing and opening
times are finger travel / finger speed; the speed is not scaled by the arm's
scaling factors (MoveIt's scaling applies to the arm's joint trajectory only).
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import pairwise

import numpy as np
from ruckig import InputParameter, Result, Ruckig
from ruckig import Trajectory as RuckigTrajectory

#: Panda joint velocity limits (rad/s), datasheet ("Limits for Panda", libfranka docs).
PANDA_VMAX = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
#: Panda joint acceleration limits (rad/s^2), datasheet.
PANDA_AMAX = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
#: Panda joint jerk limits (rad/s^3), datasheet.
PANDA_JMAX = np.array([7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0])

#: Franka Hand: maximum speed of one finger (m/s); 0.1 m/s in opening width.
FINGER_SPEED = 0.05
#: Franka Hand: maximum travel of one finger (m); 0.08 m opening width.
FINGER_MAX_OPENING = 0.04
#: Clearance per finger (m) of the pre-grasp opening beyond the object's radius.
GRASP_CLEARANCE = 0.006

#: Default directional tolerance (norm of the difference of unit step directions).
CORNER_TOL = 1e-6


def check_scaling(name: str, value: float) -> float:
    """``value`` as a float if it is a scaling factor in (0, 1].

    Raises:
        ValueError: Naming ``name`` if ``value`` is not a finite number in (0, 1].
    """
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f"{name} must be a number in (0, 1], got {value!r}")  # noqa: TRY004 - one error type for callers
    if not (np.isfinite(value) and 0.0 < value <= 1.0):
        raise ValueError(f"{name} must be in (0, 1], got {value!r}")
    return float(value)


# -- gripper ---------------------------------------------------------------------
def pregrasp_opening(radius: float) -> float:
    """Finger travel (m) before a grasp: the radius plus clearance, at most fully open."""
    return min(FINGER_MAX_OPENING, radius + GRASP_CLEARANCE)


def contact_opening(radius: float) -> float:
    """Finger travel (m) at contact with a cylinder of ``radius``."""
    return min(FINGER_MAX_OPENING, radius)


def gripper_time(travel: float, finger_speed: float = FINGER_SPEED) -> float:
    """Seconds for the fingers to move ``travel`` metres each at ``finger_speed``."""
    if finger_speed <= 0:
        raise ValueError(f"finger_speed must be positive, got {finger_speed!r}")
    return abs(float(travel)) / finger_speed


def close_time(radius: float, finger_speed: float = FINGER_SPEED) -> float:
    """Closing from the pre-grasp opening to contact with a cylinder of ``radius``."""
    return gripper_time(pregrasp_opening(radius) - contact_opening(radius), finger_speed)


def open_time(radius: float, finger_speed: float = FINGER_SPEED) -> float:
    """Opening after placing: from contact back to the pre-grasp opening."""
    return close_time(radius, finger_speed)


#: Gripper close (= open) time for any radius up to FINGER_MAX_OPENING - GRASP_CLEARANCE.
DEFAULT_GRIPPER_TIME = GRASP_CLEARANCE / FINGER_SPEED


# -- arm -------------------------------------------------------------------------
@dataclass(frozen=True)
class Segment:
    """One straight rest-to-rest piece of a timed path.

    Attributes:
        q0, q1: (7,) end configurations. start: Start time (s).
        profile: Ruckig's 1-DoF profile of s in [0, 1].
    """

    q0: np.ndarray
    q1: np.ndarray
    start: float
    profile: RuckigTrajectory

    @property
    def duration(self) -> float:
        """Seconds from rest to rest."""
        return float(self.profile.duration)

    def state(self, time_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint position, velocity, acceleration at absolute ``time_s``."""
        tau = min(max(time_s - self.start, 0.0), self.duration)
        p, v, a = (x[0] for x in self.profile.at_time(tau))
        d = self.q1 - self.q0
        return self.q0 + p * d, v * d, a * d


@dataclass(frozen=True)
class TimedPath:
    """A dense joint path with time stamps and the continuous motion behind them.

    Attributes:
        t: (K,) strictly increasing time stamps from 0 (s).
        qd: (K, 7) joint velocities at the stamps (rad/s); zero at both ends.
        segments: The straight rest-to-rest pieces, in order.
    """

    t: np.ndarray
    qd: np.ndarray
    segments: tuple[Segment, ...]

    @property
    def duration(self) -> float:
        """Total motion time (s)."""
        return float(self.t[-1])

    def state(self, time_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Executed position, velocity, acceleration at ``time_s`` (clamped to the path)."""
        if not self.segments:
            raise ValueError("a single-sample path has no motion")
        k = int(np.searchsorted([s.start for s in self.segments], time_s, side="right")) - 1
        return self.segments[max(k, 0)].state(time_s)


def drop_repeats(path: np.ndarray, eps: float = 1e-12) -> np.ndarray:
    """``path`` without samples equal (within ``eps``) to their predecessor."""
    path = np.asarray(path, dtype=float)
    if len(path) < 2:
        return path
    keep = np.r_[True, np.abs(np.diff(path, axis=0)).max(axis=1) > eps]
    return path[keep]


def corners(path: np.ndarray, tol: float = CORNER_TOL) -> np.ndarray:
    """Indices of the samples that start a new straight segment, plus the ends.

    Returns:
        Sorted indices ``[0, ..., K - 1]``; consecutive entries bound one segment.
    """
    d = np.diff(path, axis=0)
    u = d / np.linalg.norm(d, axis=1, keepdims=True)
    bend = np.linalg.norm(np.diff(u, axis=0), axis=1) > tol  # bend[i]: at sample i + 1
    return np.r_[0, np.flatnonzero(bend) + 1, len(path) - 1]


def _profile(dq: np.ndarray, vmax: np.ndarray, amax: np.ndarray, jmax: np.ndarray) -> RuckigTrajectory:
    """Time-optimal rest-to-rest profile of s: 0 -> 1 along ``dq`` under joint limits."""
    mag = np.abs(dq)
    moving = mag > 0
    inp = InputParameter(1)
    inp.current_position, inp.target_position = [0.0], [1.0]
    # A joint that does not move does not limit s.
    inp.max_velocity = [float(np.min(vmax[moving] / mag[moving]))]
    inp.max_acceleration = [float(np.min(amax[moving] / mag[moving]))]
    inp.max_jerk = [float(np.min(jmax[moving] / mag[moving]))]
    traj = RuckigTrajectory(1)
    result = Ruckig(1).calculate(inp, traj)
    if result not in (Result.Working, Result.Finished):
        raise RuntimeError(f"ruckig failed: {result}")
    return traj


def _stamps(seg: np.ndarray, traj: RuckigTrajectory) -> tuple[np.ndarray, np.ndarray]:
    """Local time stamps and s-velocities of the samples ``seg`` of one straight segment."""
    q0, dq = seg[0], seg[-1] - seg[0]
    s = np.clip((seg - q0) @ dq / (dq @ dq), 0.0, 1.0)  # projection: exact for collinear samples
    T = float(traj.duration)
    t = np.empty(len(seg))
    t[0], t[-1] = 0.0, T  # exact ends: at rest
    for i in range(1, len(seg) - 1):
        found = traj.get_first_time_at_position(0, float(s[i]))
        t[i] = _bisect(traj, float(s[i]), T) if found is None else found
    v = np.array([traj.at_time(x)[1][0] for x in t])
    v[0] = v[-1] = 0.0
    return t, v


def _bisect(traj: RuckigTrajectory, s: float, T: float, iters: int = 60) -> float:
    """Time at which the nondecreasing profile reaches ``s`` (fallback for ruckig's root)."""
    lo, hi = 0.0, T
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if traj.at_time(mid)[0][0] < s else (lo, mid)
    return 0.5 * (lo + hi)


def time_path(
    path: np.ndarray,
    *,
    max_velocity_scaling_factor: float = 1.0,
    max_acceleration_scaling_factor: float = 1.0,
    vmax: np.ndarray = PANDA_VMAX,
    amax: np.ndarray = PANDA_AMAX,
    jmax: np.ndarray = PANDA_JMAX,
    corner_tol: float = CORNER_TOL,
) -> TimedPath:
    """Time stamps and velocities for every sample of a joint polyline, rest to rest.

    Args:
        path: (K, n) joint samples; consecutive samples must differ (see
            :func:`drop_repeats`).
        max_velocity_scaling_factor: Fraction of ``vmax`` allowed, in (0, 1].
        max_acceleration_scaling_factor: Fraction of ``amax`` and ``jmax``, in (0, 1].
        vmax, amax, jmax: (n,) joint limits (default: the Panda datasheet).
        corner_tol: Direction change (norm of the difference of unit step
            directions) above which a sample is a corner where the arm stops.

    Returns:
        A :class:`TimedPath`; ``t[0] = 0``, t strictly increasing, ``qd`` zero at
        the first and last sample (and at every corner).

    Raises:
        ValueError: On a scaling factor outside (0, 1], a path that is not (K, n),
            or repeated consecutive samples.
    """
    vs = check_scaling("max_velocity_scaling_factor", max_velocity_scaling_factor)
    acs = check_scaling("max_acceleration_scaling_factor", max_acceleration_scaling_factor)
    path = np.asarray(path, dtype=float)
    if path.ndim != 2 or len(path) == 0:
        raise ValueError(f"path must be (K, n) with K >= 1, got shape {path.shape}")
    if len(path) == 1:
        return TimedPath(np.zeros(1), np.zeros_like(path), ())
    if np.any(np.abs(np.diff(path, axis=0)).max(axis=1) <= 0):
        raise ValueError("path has repeated consecutive samples; drop them first (drop_repeats)")
    vmax, amax, jmax = np.asarray(vmax) * vs, np.asarray(amax) * acs, np.asarray(jmax) * acs
    t, qd, segments, start = np.zeros(len(path)), np.zeros_like(path), [], 0.0
    idx = corners(path, corner_tol)
    for a, b in pairwise(idx):
        seg = path[a : b + 1]
        traj = _profile(seg[-1] - seg[0], vmax, amax, jmax)
        ts, vs_ = _stamps(seg, traj)
        t[a : b + 1] = start + ts
        qd[a : b + 1] = vs_[:, None] * (seg[-1] - seg[0])
        segments.append(Segment(seg[0].copy(), seg[-1].copy(), start, traj))
        start += float(traj.duration)
    if np.any(np.diff(t) <= 0):  # cannot happen for distinct collinear samples; guard anyway
        raise RuntimeError("time stamps are not strictly increasing")
    return TimedPath(t, qd, tuple(segments))

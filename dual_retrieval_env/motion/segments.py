"""Collision-checked joint-space segments and Cartesian lines for one arm.

The validity rule (module docs of :mod:`dual_retrieval_env.motion`), the sampling of
straight joint segments at ``STEP``, their fallback to deterministic detours and OMPL
RRTConnect, IK under the validity rule, and the hand moved along a Cartesian line or
polyline. :class:`Segments` is a base of :class:`~dual_retrieval_env.motion.MotionPlanner`.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable

import numpy as np

from dual_retrieval_env.motion.robots import Panda
from dual_retrieval_env.motion.rrt import rrt_connect
from dual_retrieval_env.motion.separation import Separation
from dual_retrieval_env.motion.trajectory import LEVER, LINE_TOL, MARGIN, SELF_SKIP, STEP, PlanningFailed
from dual_retrieval_env.sim.client import Sim

__all__ = ["COARSE_STRIDE", "Check", "LazyBudget", "Segments", "certified_hit", "first_hit"]

#: Every how many samples the coarse pass of :func:`first_hit` checks a segment.
COARSE_STRIDE = 8


def first_hit(
    check: Callable[[np.ndarray], bool],
    pts: np.ndarray,
    stride: int = COARSE_STRIDE,
    clear: np.ndarray | None = None,
) -> tuple[int | None, int]:
    """A sample failing ``check``, found coarse to fine, and the queries made.

    The same verdict as checking ``pts`` one by one in order, over the same samples
    (the resolution is unchanged): a coarse pass checks every ``stride``-th sample in
    order and stops at its first hit; without one, the other samples are checked in
    order, the last sample last (so a valid segment leaves the arm where the in-order
    scan leaves it), and a hit there is the first in order. A collision spanning
    ``stride`` samples or more is found in about ``hit / stride`` queries instead of
    ``hit + 1``; a valid segment costs ``len(pts)``, as before. RRTConnect's budget
    counts the in-order scan's checks: :class:`LazyBudget` keeps that count.

    Samples ``clear`` certifies pass without a query: they are samples ``check``
    passes, so the verdict and the hit found are the same. When not given, the fine
    pass asks ``check.cleared`` (the separation certificates) once the coarse pass
    has passed: a colliding segment is mostly found by the coarse pass, for which a
    certificate would not pay.

    Args:
        check: Validity of one configuration.
        pts: (K, 7) samples in path order.
        stride: Coarse spacing in samples.
        clear: (K,) samples known to pass; None: ask ``check.cleared`` if it has it.

    Returns:
        (index of a failing sample, or None if there is none; number of ``check`` calls).
    """
    n = len(pts)
    hit, queries = _coarse_pass(check, pts, stride, clear)
    if hit is not None:
        return hit, queries
    if clear is None:  # asked only now: a colliding segment is mostly found by the coarse pass
        clear = _cleared(check, pts)
    for j in range(n):
        if (j % stride != stride - 1 or j == n - 1) and not clear[j]:  # the coarse samples passed already
            queries += 1
            if not check(pts[j]):
                return j, queries
    if n and clear[n - 1]:  # the in-order scan leaves the arm at the last sample
        check.arm.set_q(pts[n - 1])
    return None, queries


#: Segments shorter than this are checked plainly: asking for certificates has a fixed
#: cost (about 0.1 ms) that a few queries do not repay.
MIN_CERTIFIED = 16


def _cleared(check: Callable[[np.ndarray], bool], pts: np.ndarray) -> np.ndarray:
    """(K,) the samples ``check`` certifies without a query (none if it has no certificates
    or the segment is shorter than ``MIN_CERTIFIED``)."""
    cleared = getattr(check, "cleared", None)
    clear = cleared(pts) if cleared is not None and len(pts) >= MIN_CERTIFIED else None
    return np.zeros(len(pts), dtype=bool) if clear is None else clear


def _coarse_pass(
    check: Callable[[np.ndarray], bool], pts: np.ndarray, stride: int, clear: np.ndarray | None = None
) -> tuple[int | None, int]:
    """Every ``stride``-th sample but the last, in order, up to the first failing one:
    (its index or None; the queries made). The first pass of both fine passes below;
    samples ``clear`` certifies pass without a query."""
    queries = 0
    for c in range(stride - 1, len(pts) - 1, stride):
        if clear is not None and clear[c]:
            continue
        queries += 1
        if not check(pts[c]):
            return c, queries
    return None, queries


def certified_hit(
    check: Callable[[np.ndarray], bool], pts: np.ndarray, stride: int = COARSE_STRIDE
) -> tuple[int | None, int]:
    """A sample of ``pts`` failing ``check``, or None: the verdict of checking every sample.

    :func:`first_hit` with the separation certificates asked before the coarse pass:
    the callers' segments are expected valid (RRT edges, mostly colliding, ask after
    it). A valid segment leaves the arm at its last sample.

    Returns:
        (index of a failing sample or None; ``check`` calls made).
    """
    return first_hit(check, pts, stride, _cleared(check, pts))


class Check:
    """The validity of one arm's configurations under one exclusion rule, and its certificates.

    Calling it is :meth:`~dual_retrieval_env.motion.segments.Segments.valid`; :meth:`cleared`
    asks the separation certificates (:mod:`~dual_retrieval_env.motion.separation`) which
    samples of a segment the call would pass.

    Attributes:
        arm: The arm checked.
        excluded: Bodies no pair is read with (the skipped ones, the ignored one).
    """

    def __init__(
        self,
        valid: Callable[..., bool],
        arm: Panda,
        ignore: int | None,
        carry_free: int | None,
        skip: set[int],
        separation: Separation | None = None,
    ) -> None:
        self._valid, self.arm = valid, arm
        self._ignore, self._carry_free = ignore, carry_free
        self._separation = separation
        # Bodies no pair is read with: the skipped ones and the ignored one (the same for
        # every segment of the check, so the set is made once).
        self.excluded = frozenset(skip) | ({ignore} if ignore is not None else frozenset())

    def __call__(self, q: np.ndarray) -> bool:
        return self._valid(self.arm, q, ignore=self._ignore, carry_free=self._carry_free)

    def cleared(self, pts: np.ndarray) -> np.ndarray | None:
        """(K,) samples of ``pts`` that calling would certainly pass, or None without certificates."""
        if self._separation is None or len(pts) == 0:
            return None
        return self._separation.clear(self.arm, pts, self.excluded, self._carry_free)


class LazyBudget:
    """Coarse-to-fine edge checks for RRTConnect, with the in-order scan's check count.

    RRTConnect's budget counts validity checks, so its search depends on how many the
    in-order scan of each colliding edge makes (up to its first colliding sample).
    An edge is checked by :func:`first_hit`; when the coarse pass found the hit, the
    first colliding sample in order is not known yet, and :meth:`count` counts the
    hit's index + 1 (an upper bound). Only when the bound exceeds the budget does
    :meth:`tighten` find the exact first sample of a pending edge (checking the
    samples before the hit in order, which the in-order scan would have checked too),
    so the budget stops the search exactly where the in-order count stops it.

    Attributes:
        sim: The simulator whose collision counter the count builds on.
    """

    def __init__(self, sim: Sim, stride: int = COARSE_STRIDE) -> None:
        self.sim, self.stride = sim, stride
        self._offset = 0  # in-order count (bound) minus queries made, over all edges
        self._pending: list[tuple[Callable[[np.ndarray], bool], np.ndarray, int]] = []

    def count(self) -> int:
        """Checks so far, as the in-order scans would have made them (an upper bound while edges are pending)."""
        return self.sim.counters["collision"] + self._offset

    def new_phase(self) -> None:
        """Freeze the slack so far: later tightening only concerns edges checked from now on."""
        self._pending = []

    def edge_ok(self, check: Callable[[np.ndarray], bool], pts: np.ndarray) -> bool:
        """Whether every sample of an edge passes ``check`` (the in-order verdict)."""
        hit, queries = first_hit(check, pts, self.stride)
        bound = len(pts) if hit is None else hit + 1
        self._offset += bound - queries
        if hit is not None and hit % self.stride == self.stride - 1 and hit != len(pts) - 1:
            self._pending.append((check, pts, hit))  # found by the coarse pass: maybe not the first
        return hit is None

    def tighten(self) -> bool:
        """Make one pending edge's count exact; False if none is pending (the count is exact)."""
        if not self._pending:
            return False
        check, pts, hit = self._pending.pop()  # (found by the coarse pass: no certificate was asked)
        first, extra = hit, 0
        for k in range(hit):
            if k % self.stride != self.stride - 1:  # the coarse samples before the hit passed
                extra += 1
                if not check(pts[k]):
                    first = k
                    break
        self._offset += (first + 1) - (hit + 1) - extra
        return True


class Segments:
    """Segment planning over the arms of one :class:`Sim`.

    Attributes:
        sim: The simulator.
        rrt_checks: Bound on the validity checks of one RRTConnect query.
        seed: Feeds the per-query OMPL seeds.
    """

    sim: Sim
    rrt_checks: int
    seed: int
    _rrt: bool  # an RRT query ran during the current task
    _skip: set[int]  # bodies the checks ignore (objects already in place slots)
    _separation: Separation | None = None  # separation certificates (None: off), handed to every Check

    def _check(self, arm: Panda, ignore: int | None = None, carry_free: int | None = None) -> Check:
        """:meth:`valid` of ``arm`` under these exclusions, with the planner's separation certificates."""
        return Check(self.valid, arm, ignore, carry_free, self._skip, self._separation)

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
        # Only pairs with the arm or its load are read below, so the broadphase need not
        # pair anything else, nor the arm's always-touching links (the same contacts
        # read, at about half the query's cost; undone at the end of plan_task).
        self.sim.focus_collisions(bodies, SELF_SKIP)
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
        """The dense samples of q0 -> q1 (q0 excluded) if all pass ``check``, else None.

        Coarse to fine, with separation certificates where ``check`` has them
        (:func:`certified_hit`): the verdict of checking every sample in order, in
        fewer queries.
        """
        pts = self.densify(q0, q1)
        return pts if certified_hit(check, pts)[0] is None else None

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
            raise PlanningFailed(f"collision: straight and rrt failed ({key})")
        dense = self._path(path)
        if certified_hit(check, dense[1:-1])[0] is not None:
            raise PlanningFailed(f"collision: rrt path invalid when densified ({key})")
        return dense

    @staticmethod
    def _vias(q0: np.ndarray, q1: np.ndarray) -> list[np.ndarray]:
        """Turn-then-reach and reach-then-turn waypoints (joint 1 moved alone)."""
        a, b = q0.copy(), q1.copy()
        a[0], b[0] = q1[0], q0[0]
        return [a, b]

    def _rrt_connect(self, arm: Panda, check, q0, q1, key: str) -> list[np.ndarray] | None:
        seed = int(zlib.crc32(f"{self.seed}:{arm.index}:{key}".encode()))
        meter = LazyBudget(self.sim)  # the budget counts checks, not seconds
        return rrt_connect(
            arm.lower,
            arm.upper,
            check,
            lambda a, b: meter.edge_ok(check, self.densify(a, b)),
            q0,
            q1,
            seed=seed,
            checks=meter.count,
            budget=self.rrt_checks,
            tighten=meter.tighten,
            new_phase=meter.new_phase,
        )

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
        raise PlanningFailed(f"collision: {what} pose" if found else f"ik_failed: {what}")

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
        for q, clear in zip(pts, _cleared(check, pts)):
            if clear:  # certified: only the pose is needed, for the hand's position
                arm.set_q(q)
            elif not check(q):
                raise PlanningFailed(f"collision: {what}")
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
                if certified_hit(check, self.densify(out[-2], out[-1]))[0] is not None:
                    raise PlanningFailed(f"collision: {what} turn")
            out += self._line(arm, pts3[k], pts3[k + 1], quats[k], out[-1], check, what)
        return out

    def _checked(self, check, q0, q1, reason: str) -> np.ndarray:
        """Straight segment (q0 excluded) or failure with ``reason``."""
        if (seg := self._straight(check, q0, q1)) is None:
            raise PlanningFailed(reason)
        return seg

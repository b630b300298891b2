"""Clearance-certified samples: one distance query proves a stretch of a segment valid.

Why: a valid segment is checked at every dense sample (one pose and one contact
query each), and most checked samples lie on valid segments. If the moving set (the
arm and its load) is at distance d from every obstacle at sample q_k, no point of it
moves more than ``LEVER . |q - q_k|`` on the way to a sample q of the same straight
segment (``LEVER`` bounds each joint's lever arm, the carried cylinder included: the
same assumption the ``STEP`` guarantee rests on), so every q with
``LEVER . |q - q_k| <= d - MARGIN - EPS`` keeps a clearance of at least ``MARGIN``
and passes the validity check without a query.

The distance comes from ``getClosestPoints`` (:mod:`dual_retrieval_env.sim.clearance`:
the contact query of the check reports a positive distance only where the colliders'
AABBs overlap, so a missing pair bounds nothing),
over exactly the pairs the check reads (the same exclusions as
:meth:`~dual_retrieval_env.motion.segments.Segments.valid`), capped at ``REACH``, and
only against obstacles whose AABB comes within ``REACH`` of a moving link's. Self pairs
(validity rule: no penetration) use the relative motion of the two links, bounded by
the lever arms of the joints between them. Base-link pairs do not move.

The verdict is the plain check's: a certified sample is one the plain check passes
(``tests/test_motion_fast_paths.py`` checks it on random real segments with thin
plates planted near them), every other sample is checked as before, so a colliding
segment is still found colliding and a valid one valid. (A certificate asks more than
the plain check, which sees a pair only where its AABBs overlap: samples it passes with
less than ``MARGIN`` of true clearance are checked, not certified.) Only verdicts are
certified: callers that need the first colliding sample in order (RRTConnect's budget)
or the arm posed at every sample (the Cartesian lines) keep the plain checks.

Measured (``python -m benchmarks.clearance_probe ab``, ``benchmarks/RESULTS.md``,
session 7): about 85 % fewer contact queries on straight segments, but one distance
evaluation (a pose, the links' AABBs, one ``getClosestPoints`` per nearby obstacle
and per self pair that could bind) costs about ten contact queries and certifies
about six samples, so certified segments are slower: ``MotionPlanner(certify=False)``
is the default.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from dual_retrieval_env.motion.robots import Panda
from dual_retrieval_env.motion.trajectory import LEVER, MARGIN, SELF_SKIP
from dual_retrieval_env.sim.client import Sim

__all__ = ["EPS", "REACH", "Budget", "Check", "Clearance"]

#: Slack (m) for the accuracy of Bullet's distances: a certificate needs this much more than the margin.
EPS = 5e-4
#: Distance (m) up to which clearances are measured (farther pairs count as this far).
REACH = 0.05
#: The same for self pairs: measured once per segment where possible, so farther pays.
SELF_REACH = 0.15


@dataclass(frozen=True)
class Budget:
    """What one distance query at ``q`` certifies on a straight segment through it.

    Attributes:
        q: The configuration measured.
        world: Largest lever-arm motion (m) that keeps every obstacle pair at ``MARGIN`` or more.
        pairs: Self pairs as (first joint, last joint + 1, largest relative motion).
    """

    q: np.ndarray
    world: float
    pairs: tuple[tuple[int, int, float], ...]

    def covers(self, pts: np.ndarray) -> np.ndarray:
        """(K,) whether each sample of ``pts`` (on a straight segment through ``q``) is certified."""
        m = np.abs(pts - self.q) * LEVER
        ok = m.sum(axis=1) <= self.world
        if self.pairs:
            cum = np.concatenate([np.zeros((len(pts), 1)), np.cumsum(m, axis=1)], axis=1)
            for lo, hi, slack in self.pairs:
                ok &= cum[:, hi] - cum[:, lo] <= slack
        return ok


def _depth(link: int) -> int:
    """Index of the last arm joint that moves ``link`` (-1: the base; the hand and fingers: joint 7's)."""
    return min(link, 6)


class Clearance:
    """Per-task distance queries of one planner's arms (obstacle AABBs cached while the world stands still).

    Attributes:
        sim: The simulator.
        evals: Distance evaluations made (one per :meth:`budget` call).
    """

    def __init__(self, sim: Sim) -> None:
        self.sim, self.evals = sim, 0
        self._boxes: dict[int, np.ndarray] = {}  # body -> (2, 3) AABB of its collision links
        self._links: dict[int, list[int]] = {}  # body -> collision links (base -1 included)
        self._pairs: dict[int, tuple] = {}  # arm -> the self pairs the check reads: rows of its links, joint ranges
        self._sets: dict[tuple, tuple[list[int], np.ndarray]] = {}  # exclusion rule -> obstacles, AABBs
        self._carried: int | None = None
        self._live: list[int] | None = None

    def reset(self) -> None:
        """Forget the world's bodies and their AABBs (a new task: bodies were re-posed, added or removed)."""
        self._boxes, self._links, self._pairs, self._sets, self._live = {}, {}, {}, {}, None

    def _links_of(self, body: int) -> list[int]:
        if body not in self._links:
            self._links[body] = self.sim.collision_links(body)
        return self._links[body]

    def _box(self, body: int) -> np.ndarray:
        """(2, 3) AABB of a still body's collision links."""
        if body not in self._boxes:
            boxes = self.sim.link_aabbs(body, self._links_of(body))
            self._boxes[body] = np.stack([boxes[:, 0].min(axis=0), boxes[:, 1].max(axis=0)])
        return self._boxes[body]

    def _obstacles(self, key: tuple, excluded: set[int], moving: list[int]) -> tuple[list[int], np.ndarray]:
        """The bodies pairs are read with, and their (B, 2, 3) AABBs (cached per exclusion rule)."""
        if key not in self._sets:
            if self._live is None:
                self._live = self.sim.live_bodies()
            bodies = [b for b in self._live if b not in excluded and b not in moving and self._links_of(b)]
            boxes = np.stack([self._box(b) for b in bodies]) if bodies else np.zeros((0, 2, 3))
            self._sets[key] = (bodies, boxes)
        return self._sets[key]

    def budget(
        self, arm: Panda, q: np.ndarray, excluded: set[int], carry_free: int | None, memo: dict | None = None
    ) -> tuple[Budget | None, float]:
        """Pose ``arm`` at ``q`` and measure what a certificate there would cover.

        Branch and bound over AABBs: the gap between two AABBs is a lower bound on the
        distance of what they hold, so a pair is measured (``getClosestPoints``) only
        when its gap is below the smallest distance found so far.

        Args:
            arm: The moving arm (with its load, if any).
            q: Its configuration.
            excluded: Bodies no pair is read with (skipped, ignored).
            carry_free: The body the load may touch.
            memo: Self-pair distances (arrays "q", "d") measured at other samples: a
                pair's distance at ``q`` is at least d minus the pair's relative motion
                since, so a pair that cannot bind is not measured again (updated).

        Returns:
            (the budget, or None when ``q`` itself is not certified; the world clearance in m).
        """
        self.evals += 1
        self.sim.counters["clearance"] += 1
        carried = arm.attached
        if carried != self._carried:  # a body picked or put down: its cached AABB is stale
            self._boxes, self._sets, self._carried = {}, {}, carried
        arm.set_q(q)
        sim, body = self.sim, arm.body
        moving = [body] if carried is None else [body, carried]
        world, floor = REACH, np.inf  # moving-link clearance; base-link clearance (the base stands still)
        arm_links = self._links_of(body)  # base -1 first
        arm_boxes = sim.link_aabbs(body, arm_links)
        for mover in moving:
            free = carry_free if mover == carried else None
            obstacles, boxes = self._obstacles((mover, frozenset(excluded), free), excluded | {free}, moving)
            mine = arm_boxes if mover == body else sim.link_aabbs(mover, self._links_of(mover))
            gaps = _gaps(mine, boxes).min(axis=0)
            # Pairs at ``world`` or farther cannot lower it; a base pair that far is
            # farther than MARGIN + EPS whenever a certificate is given (world >= that).
            for k in np.argsort(gaps):
                if gaps[k] >= world:
                    break
                for la, _, d in sim.pair_distances(mover, obstacles[k], world):
                    if mover == body and la == -1:
                        floor = min(floor, d)
                    else:
                        world = min(world, d)
            if min(world, floor) < MARGIN + EPS:
                return None, world
        slack = world - MARGIN - EPS
        pairs = self._self_pairs(body, arm_links, arm_boxes, slack, np.asarray(q, float), {} if memo is None else memo)
        if any(s < 0 for _, _, s in pairs):
            return None, world
        return Budget(np.array(q, dtype=float), slack, pairs), world

    def _self_pairs(
        self, body: int, links: list[int], boxes: np.ndarray, needed: float, q: np.ndarray, memo: dict
    ) -> tuple[tuple[int, int, float], ...]:
        """The arm's self pairs the check reads that could bind, as (lo, hi, slack) of :class:`Budget`.

        A pair binds only if its slack is below ``needed`` (the world budget: no
        certificate covers more motion), so only pairs whose AABB gap is below it are
        measured, one ``getClosestPoints`` per pair (a whole-arm self query would also
        compute the penetration depth of every adjacent, always overlapping pair: 1.3 ms).
        """
        if body not in self._pairs:
            parent = self.sim.link_parents(body)
            rows = [
                (i, k)
                for i, a in enumerate(links)
                for k, b in enumerate(links)
                if a < b and (a, b) not in SELF_SKIP and parent.get(b) != a and parent.get(a) != b
            ]
            ia, ib = np.array(rows).T
            # the joints between the two links move one against the other: LEVER[lo:hi]
            lo = np.array([_depth(links[i]) + 1 for i in ia])
            hi = np.array([_depth(links[k]) + 1 for k in ib])
            self._pairs[body] = (ia, ib, lo, hi)
        ia, ib, lo, hi = self._pairs[body]
        if "d" not in memo:
            memo["q"], memo["d"] = np.zeros((len(ia), 7)), np.full(len(ia), -np.inf)
        gap = np.maximum(boxes[ia, 0] - boxes[ib, 1], boxes[ib, 0] - boxes[ia, 1]).max(axis=1)
        cum = np.concatenate([np.zeros((len(ia), 1)), np.cumsum(np.abs(q - memo["q"]) * LEVER, axis=1)], axis=1)
        rows = np.arange(len(ia))
        bound = np.maximum(gap, memo["d"] - (cum[rows, hi] - cum[rows, lo]))  # lower bounds on the distances
        out: dict[tuple[int, int], float] = {}
        for p in np.flatnonzero(bound - EPS < needed):
            found = self.sim.pair_distances(body, body, SELF_REACH, links[ia[p]], links[ib[p]])
            d = min((c[2] for c in found), default=SELF_REACH)
            memo["q"][p], memo["d"][p] = q, d
            if d - EPS < needed:
                key = (int(lo[p]), int(hi[p]))
                out[key] = min(out.get(key, np.inf), d - EPS)
        return tuple((a, b, slack) for (a, b), slack in sorted(out.items()))


def _gaps(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(len(a), len(b)) gap between AABB a[i] and b[k] (<= 0: they overlap), a lower bound on their distance."""
    return np.maximum(b[None, :, 0] - a[:, None, 1], a[:, None, 0] - b[None, :, 1]).max(axis=2)


class Check:
    """The validity of one arm's configurations under one exclusion rule, and its certificates.

    Calling it is :meth:`~dual_retrieval_env.motion.segments.Segments.valid`; :meth:`certify`
    measures a clearance budget instead (see the module docs); :meth:`cleared` asks the
    separation certificates (:mod:`~dual_retrieval_env.motion.separation`) which samples
    of a segment the call would pass.
    """

    def __init__(
        self,
        valid: Callable[..., bool],
        clearance: Clearance | None,
        arm: Panda,
        ignore,
        carry_free,
        skip,
        separation=None,
    ) -> None:
        self._valid, self._clearance, self.arm = valid, clearance, arm
        self._ignore, self._carry_free, self._skip = ignore, carry_free, skip
        self._separation = separation

    @property
    def certifies(self) -> bool:
        """Whether :meth:`certify` is available (a :class:`Clearance` was given)."""
        return self._clearance is not None

    def __call__(self, q: np.ndarray) -> bool:
        return self._valid(self.arm, q, ignore=self._ignore, carry_free=self._carry_free)

    def cleared(self, pts: np.ndarray) -> np.ndarray | None:
        """(K,) samples of ``pts`` that calling would certainly pass, or None without certificates."""
        if self._separation is None or len(pts) == 0:
            return None
        return self._separation.clear(self.arm, pts, self._excluded(), self._carry_free)

    def _excluded(self) -> frozenset[int]:
        """Bodies no pair is read with: the skipped ones and the ignored one."""
        return frozenset(self._skip) | ({self._ignore} if self._ignore is not None else frozenset())

    def certify(self, q: np.ndarray, memo: dict | None = None) -> tuple[Budget | None, float]:
        """A clearance budget at ``q`` (None if ``q`` is not certified) and the world clearance.

        ``memo``: self-pair distances measured earlier on the same segment (see :meth:`Clearance.budget`).
        """
        return self._clearance.budget(self.arm, q, set(self._excluded()), self._carry_free, memo)

"""Separation certificates: the samples of a segment far from everything, without pybullet.

Why: a straight segment is checked at every dense sample with one pose and one contact
query, and most samples are nowhere near an obstacle. If a moving
hull and an obstacle are farther apart than the check asks (``MARGIN``, plus
pybullet's collision margins, :data:`~dual_retrieval_env.arm.hulls.HULL_MARGIN` per
hull, plus :data:`SLACK` for rounding), pybullet's reported distance is above
``MARGIN`` and the plain check passes that pair. A sample where every pair the check
reads is that far apart is *certified*: the plain check would pass it, so it is not
queried.

The moving set is the arm's collision hulls (:mod:`dual_retrieval_env.arm.hulls`,
posed by numpy forward kinematics) and the cylinder it carries. The obstacles are what
the check reads, with the same exclusions as
:meth:`~dual_retrieval_env.motion.segments.Segments.valid`: every other body's
collision shapes (:meth:`~dual_retrieval_env.sim.client.Sim.collision_primitives`) and the
other arms' hulls; self pairs need only be apart (the rule forbids penetration there).

How a sample's *surplus* (its clearance beyond each pair's threshold, capped at
:data:`CAP`) is bounded from below (:mod:`~dual_retrieval_env.motion.separation_kernel`):
each piece's bounding sphere against each obstacle (exact point-to-shape distances),
and, only for the pairs that bound cannot clear, the separating-axis test over a few
candidate axes (the obstacle's axes, the piece's principal axes, the direction between
their closest points). Every step is exact or errs on the side of a smaller distance:
closest points on boxes and solid cylinders are exact; a hull's support along an axis
is bounded from above by its support table
(:func:`~dual_retrieval_env.arm.hulls.support_bound`), so the interval it spans is never
too narrow; and the separation of two sets along a unit axis never exceeds their
distance.

Between samples: from one sample to the next no point of the arm or its load moves
more than ``LEVER . |dq|`` (the bound the ``STEP`` guarantee rests on), and a pair's
relative motion is bounded by the same sum over the joints that move it; so a surplus
s at a sample certifies every sample within s of lever-arm travel along the path
(:func:`_covered`). :meth:`Separation.clear` evaluates every :data:`EVERY`-th
sample, certifies the samples their surpluses cover, and evaluates the rest.
``python -m benchmarks.separation_probe verdicts ab episodes`` measures the certified
share, the speed of the fine passes and of whole planned steps (``benchmarks/RESULTS.md``).

The surplus is computed by compiled loops (:mod:`~dual_retrieval_env.motion.separation_kernel`,
numba); ``tests/reference_separation.py`` holds the same computation in numpy, the
reference the loops are tested against.

Certified samples are samples the plain check passes; the others are checked as
before, so verdicts and episodes do not change (``tests/test_separation.py``).
"""

from __future__ import annotations

import functools

import numpy as np

from dual_retrieval_env.arm import kinematics
from dual_retrieval_env.arm.hulls import HULL_MARGIN, HullModel, hull_model, self_pairs
from dual_retrieval_env.motion.robots import ARM_JOINTS, EE_LINK, FINGER_JOINTS, Panda
from dual_retrieval_env.motion.shapes import Shapes
from dual_retrieval_env.motion.trajectory import LEVER, MARGIN, SELF_SKIP
from dual_retrieval_env.sim.client import Sim

__all__ = ["CAP", "EVERY", "GROUPS", "SLACK", "Separation"]

#: Rounding slack (m) on top of the margins: pybullet reports a hull's true distance less
#: its margin to within half of this (``test_pybullet_reports_a_hulls_distance_less_its_margin``).
SLACK = 5e-4
#: Largest surplus (m) measured: obstacles farther than this from the segment are not read.
#: Enough for the first pass's spacing: a sample is at most EVERY / 2 steps of STEP from one evaluated.
CAP = 0.03
#: Every how many samples the first pass evaluates the surplus.
EVERY = 3
#: Surplus columns: the pairs moved by joints g.. for g = 0..6, and by none (7).
GROUPS = 8


@functools.cache
def _kernel():
    """The compiled kernel's module, imported on first use: numba takes about 0.5 s and
    some 60 MiB to load, which geometric-mode runs never need."""
    from dual_retrieval_env.motion import separation_kernel

    return separation_kernel


def _empty(kind: str, margin: float) -> Shapes:
    return Shapes(
        kind, np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros((0, 3)), np.zeros(0, int), np.zeros(0, bool), margin
    )


def _stack(kind: str, rows: list[tuple], margin: float) -> Shapes:
    """Shapes from rows (centre, rotation, size, link, free)."""
    if not rows:
        return _empty(kind, margin)
    c, r, s, link, free = zip(*rows)
    return Shapes(kind, np.array(c), np.array(r), np.array(s), np.array(link, int), np.array(free, bool), margin)


class Separation:
    """Certified samples for one planner's arms (obstacles cached while the world stands still).

    Attributes:
        sim: The simulator.
        robots: Every arm (the others are obstacles of each).
        model: The arm's hull model.
    """

    def __init__(self, sim: Sim, robots: list[Panda]) -> None:
        self.sim, self.robots = sim, robots
        self._model: HullModel | None = None
        self._consts: tuple | None = None
        self._cache: dict[tuple, list[Shapes]] = {}
        self._carried: int | None = None
        self._loads: dict[tuple, tuple] = {}  # (body, its pose in the grasp frame) -> the load's shape

    @property
    def model(self) -> HullModel:
        """The arm's hull model (built on first use: geometric-mode envs never need it)."""
        if self._model is None:
            self._model = hull_model()
            self._self = np.array(self_pairs(SELF_SKIP), dtype=int).reshape(-1, 2)
            # A self pair's relative pose is moved only by the joints after its first link.
            first = np.array([self._model.links[i] for i in self._self[:, 0]], dtype=int)
            self._group = np.clip(first + 1, 0, GROUPS - 1)
        return self._model

    def reset(self) -> None:
        """Forget the obstacles (a new task: bodies were re-posed, added or removed)."""
        self._cache, self._carried, self._loads = {}, None, {}

    # -- obstacles -------------------------------------------------------------------
    def _obstacles(self, arm: Panda, excluded: frozenset[int], carry_free: int | None) -> list[Shapes]:
        if arm.attached != self._carried:  # a body picked or put down: it moved
            self._cache, self._carried = {}, arm.attached
        key = (arm.index, excluded, carry_free)
        if key not in self._cache:
            self._cache[key] = self._gather(arm, excluded, carry_free)
        return self._cache[key]

    def _packed(self, arm: Panda, excluded: frozenset[int], carry_free: int | None) -> tuple:
        """The obstacles as the compiled kernel's arrays (cached with them)."""
        families = self._obstacles(arm, excluded, carry_free)
        key = (arm.index, excluded, carry_free, "packed")
        if key not in self._cache:
            self._cache[key] = _kernel().pack_obstacles(*families)
        return self._cache[key]

    def _gather(self, arm: Panda, excluded: frozenset[int], carry_free: int | None) -> list[Shapes]:
        boxes, cylinders = [], []
        arms = {r.body for r in self.robots}
        for body in self.sim.live_bodies():
            if body in excluded or body in arms or body == arm.attached:
                continue
            for kind, c, r, dims in self.sim.collision_primitives(body):
                if kind == "box":
                    boxes.append((c, r, dims, 0, body == carry_free))
                else:  # a sphere is a cylinder of no height
                    cylinders.append(
                        (c, r, [dims[0], dims[1] if kind == "cylinder" else 0.0, 0.0], 0, body == carry_free)
                    )
        hulls = [row for other in self.robots if other is not arm for row in self._posed_arm(other)]
        return [_stack("box", boxes, 0.0), _stack("cylinder", cylinders, 0.0), _stack("hull", hulls, HULL_MARGIN)]

    def _frames(self, arm: Panda, q: np.ndarray, opening: float) -> tuple[np.ndarray, np.ndarray]:
        """World rotations (..., 13, 3, 3) and origins (..., 13, 3) of the link frames."""
        f = kinematics.all_link_frames(q, opening)
        rot = kinematics.BASE_ROTATION @ f[..., :3, :3]
        pos = f[..., :3, 3] @ kinematics.BASE_ROTATION.T + arm.base
        return rot, pos

    def _posed_arm(self, arm: Panda) -> list[tuple]:
        """An arm's hulls where it stands, as rows (bounding centre, rotation, size, link, free)."""
        q = self.sim.get_joints(arm.body, ARM_JOINTS)[None]
        links = self._hulls(*self._frames(arm, q, float(self.sim.get_joints(arm.body, FINGER_JOINTS)[0])))
        return [(links.centre[0, i], links.rot[0, i], links.size[i], i, False) for i in range(len(links.size))]

    # -- moving pieces -----------------------------------------------------------------
    def _hulls(self, rot: np.ndarray, pos: np.ndarray) -> Shapes:
        """The arm's hulls at world link frames ``rot`` (K, 13, 3, 3), ``pos`` (K, 13, 3) (centres (K, L, 3))."""
        m = self.model
        lrot, lpos = rot[:, m.rows], pos[:, m.rows]
        centre = (lrot @ m.centre[:, :, None])[..., 0] + lpos
        size = np.stack([m.radius, np.zeros_like(m.radius), np.zeros_like(m.radius)], axis=1)
        return Shapes("hull", centre, lrot, size, np.arange(len(m.links)), np.zeros(len(m.links), bool), HULL_MARGIN)

    def _moving(self, arm: Panda, pts: np.ndarray) -> tuple[Shapes, Shapes | None]:
        """The arm's hulls and its load, posed at every sample (centres (K, P, 3))."""
        rot, pos = self._frames(arm, pts, float(self.sim.get_joints(arm.body, FINGER_JOINTS)[0]))
        links, load = self._hulls(rot, pos), self._load(arm)
        if load is None:
            return links, None
        rel_pos, rel_rot, radius, hz = load
        ee_rot, ee_pos = rot[:, EE_LINK + 1], pos[:, EE_LINK + 1]
        size = np.array([[radius, hz, 0.0]])
        shape = Shapes(
            "cylinder", (ee_rot @ rel_pos + ee_pos)[:, None], (ee_rot @ rel_rot)[:, None], size,
            np.zeros(1, int), np.ones(1, bool), 0.0,
        )  # fmt: skip
        return links, shape

    def _load(self, arm: Panda) -> tuple[np.ndarray, np.ndarray, float, float] | None:
        """The carried cylinder in the grasp frame: (centre, rotation, radius, half height), or None.

        Raises:
            ValueError: If the carried body is not one cylinder at its origin.
        """
        if arm.attached is None:
            return None
        body, rel_pos, rel_quat = arm.attachment
        key = (body, *np.asarray(rel_pos, float), *np.asarray(rel_quat, float))
        if key not in self._loads:
            shape = self._load_shape(body)
            if shape is None:
                raise ValueError(f"the carried body {body} is not one cylinder at its origin")
            radius, hz, rel_rot = shape
            rot = np.asarray(Sim.matrix_from_quat(rel_quat)) @ rel_rot
            self._loads[key] = (np.asarray(rel_pos, float), rot, radius, hz)
        return self._loads[key]

    def _load_shape(self, body: int) -> tuple[float, float, np.ndarray] | None:
        """(radius, half height, its rotation in the body frame) of a carried cylinder.

        None if the body is not one cylinder at its origin.
        """
        shapes = self.sim.collision_primitives(body)
        if len(shapes) != 1 or shapes[0][0] != "cylinder":
            return None
        _, centre, rot, dims = shapes[0]
        pos, quat = self.sim.get_pose(body)
        if not np.allclose(centre, pos, atol=1e-9):
            return None
        return float(dims[0]), float(dims[1]), np.asarray(Sim.matrix_from_quat(quat)).T @ rot

    # -- two moving arms ---------------------------------------------------------------
    def apart(self, arm_a: Panda, qa: np.ndarray, arm_b: Panda, qb: np.ndarray) -> np.ndarray:
        """(T,) the time samples at which two arms, with their loads, certainly do not touch.

        The arms at ``qa[t]`` and ``qb[t]`` (T, 7): every pair of bounding spheres (links,
        and a carried cylinder's) farther apart than the pair's collision margins (plus
        :data:`SLACK`) cannot be reported as penetrating by pybullet. Bounding spheres
        only: the arms of a conflict check are mostly far apart.
        """
        centres, radii, margins = [], [], []
        for arm, q in ((arm_a, qa), (arm_b, qb)):
            links, load = self._moving(arm, q)
            pieces = [links] if load is None else [links, load]
            centres.append(np.concatenate([p.centre for p in pieces], axis=1))
            radii.append(np.concatenate([_reach(p) for p in pieces]))
            margins.append(np.concatenate([np.full(len(p.size), p.margin) for p in pieces]))
        to = centres[0][:, :, None] - centres[1][:, None, :]
        gap = np.sqrt((to * to).sum(axis=-1)) - radii[0][:, None] - radii[1][None, :]
        return (gap > margins[0][:, None] + margins[1][None, :] + SLACK).all(axis=(1, 2))

    # -- the certificate ---------------------------------------------------------------
    def clear(self, arm: Panda, pts: np.ndarray, excluded: frozenset[int], carry_free: int | None) -> np.ndarray:
        """(K,) which samples of ``pts`` (K, 7, in path order) the plain check is certain to pass (module docs)."""
        k = len(pts)
        first = np.unique(np.r_[np.arange(0, k, EVERY), k - 1])
        s = self.surplus(arm, pts[first], excluded, carry_free)  # (E, GROUPS)
        ok = _covered(pts, first, s)
        rest = np.setdiff1d(np.flatnonzero(~ok), first)
        if len(rest):
            ok[rest] = (self.surplus(arm, pts[rest], excluded, carry_free) > 0).all(axis=1)
        return ok

    def surplus(self, arm: Panda, pts: np.ndarray, excluded: frozenset[int], carry_free: int | None) -> np.ndarray:
        """(K, GROUPS) lower bounds on each sample's clearance beyond what the pairs need, capped at ``CAP``.

        Column g bounds the pairs whose relative pose only joints g.. move (0: the
        world pairs and the self pairs from the base on; 7: pairs moved by no arm
        joint). All positive: the plain check passes the sample; and a sample q'
        whose lever-arm motion over joints g.. from it is below column g, for every g.
        Computed by the compiled kernel, its inputs packed once per planner and world.
        """
        kern, m = _kernel(), self.model
        if self._consts is None:
            self._consts = (
                (kinematics.ORIGIN_FRAMES, kinematics.FIXED_FRAMES, kinematics.BASE_ROTATION),
                (m.rows.astype(np.int64), m.centre, m.radius, m.axes, m.table),
                np.concatenate([self._self, self._group[:, None]], axis=1).astype(np.int64),
                (
                    MARGIN + SLACK + HULL_MARGIN,
                    MARGIN + SLACK,
                    2 * HULL_MARGIN + SLACK,
                    HULL_MARGIN,
                    CAP,
                    float(GROUPS),
                ),
            )
        fk, model, pairs, consts = self._consts
        boxes, cyls, hulls, aabb = self._packed(arm, excluded, carry_free)
        carried = self._load(arm)
        load = kern.pack_load(None, None, 0.0, 0.0) if carried is None else kern.pack_load(*carried)
        opening = float(self.sim.get_joints(arm.body, FINGER_JOINTS)[0])
        q = np.ascontiguousarray(pts, dtype=float).reshape(-1, 7)
        return kern.surplus(
            q, opening, arm.base.astype(float), fk, model, boxes, cyls, hulls, aabb, load, pairs, consts
        )


def _covered(pts: np.ndarray, first: np.ndarray, s: np.ndarray) -> np.ndarray:
    """(K,) the samples the surpluses ``s`` (E, GROUPS) at samples ``first`` certify.

    The arm moves along the path from sample to sample, so between samples i and j no
    point moves (relative to a pair's other member, for group g) more than the
    lever-arm travel along the path over joints g.. (``LEVER`` per joint); each sample
    is compared with the nearest evaluated sample on either side, per group.
    """
    step = np.abs(np.diff(pts, axis=0)) * LEVER  # (K - 1, 7)
    by_group = np.concatenate([np.cumsum(step[:, ::-1], axis=1)[:, ::-1], np.zeros((len(step), 1))], axis=1)
    travel = np.concatenate([np.zeros((1, GROUPS)), np.cumsum(by_group, axis=0)])  # (K, GROUPS)
    left = np.searchsorted(first, np.arange(len(pts)), side="right") - 1
    right = np.minimum(left + 1, len(first) - 1)
    near_left = s[left] > np.abs(travel - travel[first[left]])
    near_right = s[right] > np.abs(travel[first[right]] - travel)
    return (near_left | near_right).all(axis=1)


def _reach(piece: Shapes) -> np.ndarray:
    """(P,) each moving piece's bounding radius about its centre."""
    if piece.kind == "cylinder":
        return np.hypot(piece.size[:, 0], piece.size[:, 1])
    return piece.size[:, 0]

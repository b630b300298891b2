"""Separating-axis certificates: a whole segment's far-from-everything samples, in one numpy pass.

Why: a straight segment is checked at every dense sample with one pose and one contact
query (about 60 µs each), and most samples are nowhere near an obstacle. If a plane
separates a moving hull from an obstacle by more than what the check asks (``MARGIN``,
plus pybullet's collision margins, :data:`~dual_retrieval_env.arm_hulls.HULL_MARGIN`
per hull, plus :data:`SLACK` for rounding), their true distance is larger, pybullet's
reported distance is larger than ``MARGIN``, and the plain check passes that pair.
A sample where every pair the check reads is separated so is *certified*: the plain
check would pass it, so it is not queried.

The moving set is the arm's collision hulls (:mod:`dual_retrieval_env.arm_hulls`,
posed by numpy forward kinematics at every sample) and the cylinder it carries. The
obstacles are what the check reads, with the same exclusions as
:meth:`~dual_retrieval_env.motion.segments.Segments.valid`: every other body's
collision shapes (:meth:`~dual_retrieval_env.sim.Sim.collision_primitives`: boxes,
cylinders, spheres, else AABBs) and the other arms' hulls; self pairs need only be
apart (the rule forbids penetration there).

Two levels per segment: each moving piece's bounding sphere against each obstacle
(exact point-to-shape distances), then, only for the pairs that bound cannot clear,
the separating-axis test over a few candidate axes: the obstacle's own axes, the
piece's principal axes and the direction between their closest points. Separation
along any unit axis is a lower bound on the distance, so the test can only fail to
certify, never certify a sample that the contact query would reject; samples it does
not certify are checked as before. The verdicts, and so the episodes, are the plain
check's (``tests/test_separation.py`` compares them on real segments, planted thin
obstacles included).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dual_retrieval_env import kinematics
from dual_retrieval_env.arm_hulls import HULL_MARGIN, HullModel, hull_model, self_pairs, support_bound
from dual_retrieval_env.motion.trajectory import MARGIN, SELF_SKIP
from dual_retrieval_env.robots import ARM_JOINTS, EE_LINK, FINGER_JOINTS, Panda
from dual_retrieval_env.sim import Sim

__all__ = ["SLACK", "Obstacles", "Separation"]

#: Rounding slack (m) on top of the margins: pybullet's distances were measured within
#: 0.05 mm of the hull's true distance minus its margin.
SLACK = 5e-4
_UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class Obstacles:
    """What the moving set is checked against, in world coordinates.

    Attributes:
        box_c, box_r, box_h: (B, 3) centres, (B, 3, 3) rotations, (B, 3) half extents.
        cyl_c, cyl_a, cyl_r, cyl_hz: (C, 3) centres, (C, 3) unit axes, (C,) radii and
            half heights (spheres are cylinders of zero height).
        hull_l, hull_rot, hull_ax, hull_c, hull_rad: the other arms' posed hulls: (H,)
            rows in the hull model, (H, 3, 3) rotations, (H, 3, 3) axes, (H, 3)
            bounding centres, (H,) radii.
        box_free, cyl_free: which boxes / cylinders belong to the body the load may touch.
    """

    box_c: np.ndarray
    box_r: np.ndarray
    box_h: np.ndarray
    cyl_c: np.ndarray
    cyl_a: np.ndarray
    cyl_r: np.ndarray
    cyl_hz: np.ndarray
    hull_l: np.ndarray
    hull_rot: np.ndarray
    hull_ax: np.ndarray
    hull_c: np.ndarray
    hull_rad: np.ndarray
    box_free: np.ndarray
    cyl_free: np.ndarray

    def near(self, lo: np.ndarray, hi: np.ndarray) -> Obstacles:
        """The obstacles whose AABB meets the box [lo, hi]."""
        box_half = (np.abs(self.box_r) @ self.box_h[:, :, None])[..., 0]
        a = np.abs(self.cyl_a)
        cyl_half = self.cyl_r[:, None] * np.sqrt(np.maximum(1.0 - a**2, 0.0)) + self.cyl_hz[:, None] * a
        keep = [
            _meets(self.box_c, box_half, lo, hi),
            _meets(self.cyl_c, cyl_half, lo, hi),
            _meets(self.hull_c, self.hull_rad[:, None], lo, hi),
        ]
        groups = (
            ("box_c", "box_r", "box_h", "box_free"),
            ("cyl_c", "cyl_a", "cyl_r", "cyl_hz", "cyl_free"),
            ("hull_l", "hull_rot", "hull_ax", "hull_c", "hull_rad"),
        )
        return Obstacles(**{f: getattr(self, f)[k] for k, names in zip(keep, groups) for f in names})


def _meets(centre: np.ndarray, half: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Which boxes (centre, half extents) meet [lo, hi]."""
    return ((centre + half >= lo) & (centre - half <= hi)).all(axis=-1)


def _unit(v: np.ndarray) -> np.ndarray:
    """Rows of ``v`` normalised; zero rows become the vertical (any unit axis is a valid candidate)."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(n > 1e-12, v / np.maximum(n, 1e-12), _UP)


def _box_closest(p: np.ndarray, c: np.ndarray, r: np.ndarray, h: np.ndarray) -> np.ndarray:
    """(..., 3) the box points closest to ``p`` (..., 3)."""
    local = ((p - c)[..., None, :] @ r)[..., 0, :]
    return c + (r @ np.clip(local, -h, h)[..., None])[..., 0]


def _cyl_closest(p: np.ndarray, c: np.ndarray, a: np.ndarray, rad: np.ndarray, hz: np.ndarray) -> np.ndarray:
    """(..., 3) the points of the solid cylinders closest to ``p``."""
    d = p - c
    along = (d * a).sum(axis=-1)
    radial = d - along[..., None] * a
    rn = np.linalg.norm(radial, axis=-1, keepdims=True)
    radial = radial * np.minimum(1.0, rad[..., None] / np.maximum(rn, 1e-12))
    return c + np.clip(along, -hz, hz)[..., None] * a + radial


def _cyl_support(c: np.ndarray, a: np.ndarray, rad: np.ndarray, hz: np.ndarray, u: np.ndarray) -> tuple:
    """(lo, hi) of cylinders (T, ...) along axes ``u`` (T, A, 3)."""
    mid = (u @ c[:, :, None])[..., 0]
    along = np.abs((u @ a[:, :, None])[..., 0])
    half = rad[:, None] * np.sqrt(np.maximum(1.0 - along**2, 0.0)) + hz[:, None] * along
    return mid - half, mid + half


def _box_support(c: np.ndarray, r: np.ndarray, h: np.ndarray, u: np.ndarray) -> tuple:
    mid = (u @ c[:, :, None])[..., 0]
    half = (np.abs(u @ r) @ h[:, :, None])[..., 0]
    return mid - half, mid + half


def _hull_support(model: HullModel, li: np.ndarray, rot: np.ndarray, centre: np.ndarray, u: np.ndarray) -> tuple:
    """(lo, hi) bounds of posed hulls (rows ``li``, (T, 3, 3) rotations, (T, 3) world
    bounding centres) along world axes (T, A, 3): from the support tables."""
    local = u @ rot
    mid = (u @ centre[:, :, None])[..., 0]
    return mid - support_bound(model.table, li, -local), mid + support_bound(model.table, li, local)


def _gap(a: tuple, b: tuple) -> np.ndarray:
    """(T,) the widest separation of two supports over the axes (negative: none separates)."""
    return np.maximum(b[0] - a[1], a[0] - b[1]).max(axis=1)


class Separation:
    """Certified samples of one planner's arms (obstacles cached while the world stands still).

    Attributes:
        sim: The simulator.
        robots: Every arm (the others are obstacles of each).
        certified, checked: Samples certified, and samples left to the contact query.
    """

    def __init__(self, sim: Sim, robots: list[Panda]) -> None:
        self.sim, self.robots = sim, robots
        self.model: HullModel = hull_model()
        self._self = np.array(self_pairs(SELF_SKIP)).reshape(-1, 2)
        self._cache: dict[tuple, Obstacles] = {}
        self._carried: int | None = None
        self.certified = self.checked = 0

    def reset(self) -> None:
        """Forget the obstacles (a new task: bodies were re-posed, added or removed)."""
        self._cache, self._carried = {}, None

    # -- obstacles -------------------------------------------------------------------
    def _obstacles(self, arm: Panda, excluded: frozenset[int], carry_free: int | None) -> Obstacles:
        if arm.attached != self._carried:  # a body picked or put down: it moved
            self._cache, self._carried = {}, arm.attached
        key = (arm.index, excluded, carry_free)
        if key not in self._cache:
            self._cache[key] = self._gather(arm, excluded, carry_free)
        return self._cache[key]

    def _gather(self, arm: Panda, excluded: frozenset[int], carry_free: int | None) -> Obstacles:
        boxes, cyls = [], []
        arms = {r.body for r in self.robots}
        for body in self.sim.live_bodies():
            if body in excluded or body in arms or body == arm.attached:
                continue
            for kind, c, r, dims in self.sim.collision_primitives(body):
                if kind == "box":
                    boxes.append((c, r, dims, body == carry_free))
                else:
                    hz = dims[1] if kind == "cylinder" else 0.0
                    cyls.append((c, r[:, 2], dims[0], hz, body == carry_free))
        hulls = [self._posed_arm(r) for r in self.robots if r is not arm]
        m = self.model
        hl = np.tile(np.arange(len(m.links)), len(hulls))
        hrot = np.concatenate([h[0] for h in hulls]) if hulls else np.zeros((0, 3, 3))
        hax = np.concatenate([h[1] for h in hulls]) if hulls else np.zeros((0, 3, 3))
        hc = np.concatenate([h[2] for h in hulls]) if hulls else np.zeros((0, 3))
        hr = np.tile(m.radius, len(hulls))
        b = list(zip(*boxes)) if boxes else [np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros((0, 3)), []]
        c = list(zip(*cyls)) if cyls else [np.zeros((0, 3)), np.zeros((0, 3)), [], [], []]
        return Obstacles(
            np.array(b[0]).reshape(-1, 3),
            np.array(b[1]).reshape(-1, 3, 3),
            np.array(b[2]).reshape(-1, 3),
            np.array(c[0]).reshape(-1, 3),
            np.array(c[1]).reshape(-1, 3),
            np.array(c[2], dtype=float),
            np.array(c[3], dtype=float),
            hl,
            hrot,
            hax,
            hc,
            hr,
            np.array(b[3], dtype=bool),
            np.array(c[4], dtype=bool),
        )

    def _frames(self, arm: Panda, q: np.ndarray, opening: float) -> tuple[np.ndarray, np.ndarray]:
        """World rotations (..., 13, 3, 3) and origins (..., 13, 3) of the link frames."""
        f = kinematics.all_link_frames(q, opening)
        rot = np.einsum("ij,...jk->...ik", kinematics.BASE_ROTATION, f[..., :3, :3])
        pos = np.einsum("ij,...j->...i", kinematics.BASE_ROTATION, f[..., :3, 3]) + arm.base
        return rot, pos

    def _posed_arm(self, arm: Panda) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """An arm's hulls where it stands: rotations, axes and bounding centres."""
        q = self.sim.get_joints(arm.body, ARM_JOINTS)
        rot, pos = self._frames(arm, q, float(self.sim.get_joints(arm.body, FINGER_JOINTS)[0]))
        m = self.model
        rot, pos = rot[m.rows], pos[m.rows]
        axes = np.einsum("lij,laj->lai", rot, m.axes)
        return rot, axes, np.einsum("lij,lj->li", rot, m.centre) + pos

    # -- the test ----------------------------------------------------------------------
    def clear(self, arm: Panda, pts: np.ndarray, excluded: frozenset[int], carry_free: int | None) -> np.ndarray:
        """(K,) which samples of ``pts`` (K, 7) the plain check is certain to pass."""
        obs = self._obstacles(arm, excluded, carry_free)
        opening = float(self.sim.get_joints(arm.body, FINGER_JOINTS)[0])
        rot, pos = self._frames(arm, pts, opening)
        m = self.model
        lrot, lpos = rot[:, m.rows], pos[:, m.rows]  # (K, L, 3, 3), (K, L, 3)
        centre = (lrot @ m.centre[:, :, None])[..., 0] + lpos
        reach = max(float(m.radius.max()), self._load_reach(arm)) + MARGIN + 2 * HULL_MARGIN + SLACK
        obs = obs.near(centre.min(axis=(0, 1)) - reach, centre.max(axis=(0, 1)) + reach)
        ok = self._links_clear(obs, lrot, lpos, centre) & self._self_clear(lrot, lpos, centre)
        if arm.attached is not None:
            ok &= self._load_clear(arm, obs, rot[:, EE_LINK + 1], pos[:, EE_LINK + 1])
        self.certified += int(ok.sum())
        self.checked += int((~ok).sum())
        return ok

    def _links_clear(self, obs: Obstacles, lrot, lpos, centre) -> np.ndarray:
        """(K,) no arm hull within the world threshold of a box, cylinder or other arm."""
        m, k = self.model, len(centre)
        ok = np.ones(k, dtype=bool)
        thr = MARGIN + HULL_MARGIN + SLACK
        rad = m.radius[None, :, None]

        def hull_support(ki, li, u):
            return _hull_support(m, li, lrot[ki, li], centre[ki, li], u)

        def link_axes(ki, li):
            return np.einsum("tij,taj->tai", lrot[ki, li], m.axes[li])

        if len(obs.box_c):
            near = _box_closest(centre[:, :, None], obs.box_c, obs.box_r, obs.box_h)
            d = np.linalg.norm(centre[:, :, None] - near, axis=-1) - rad
            ki, li, oi = np.nonzero(d <= thr)
            if len(ki):
                axes = np.concatenate(
                    [
                        np.swapaxes(obs.box_r[oi], 1, 2),
                        link_axes(ki, li),
                        _unit(centre[ki, li] - near[ki, li, oi])[:, None],
                    ],
                    axis=1,
                )
                gap = _gap(hull_support(ki, li, axes), _box_support(obs.box_c[oi], obs.box_r[oi], obs.box_h[oi], axes))
                ok[ki[gap <= thr]] = False
        if len(obs.cyl_c):
            near = _cyl_closest(centre[:, :, None], obs.cyl_c, obs.cyl_a, obs.cyl_r, obs.cyl_hz)
            d = np.linalg.norm(centre[:, :, None] - near, axis=-1) - rad
            ki, li, oi = np.nonzero(d <= thr)
            if len(ki):
                to = centre[ki, li] - near[ki, li, oi]
                flat = to - np.einsum("ti,ti->t", to, obs.cyl_a[oi])[:, None] * obs.cyl_a[oi]
                axes = np.concatenate(
                    [obs.cyl_a[oi][:, None], link_axes(ki, li), _unit(to)[:, None], _unit(flat)[:, None]], axis=1
                )
                gap = _gap(
                    hull_support(ki, li, axes),
                    _cyl_support(obs.cyl_c[oi], obs.cyl_a[oi], obs.cyl_r[oi], obs.cyl_hz[oi], axes),
                )
                ok[ki[gap <= thr]] = False
        if len(obs.hull_c):
            hthr = thr + HULL_MARGIN
            d = np.linalg.norm(centre[:, :, None] - obs.hull_c, axis=-1) - rad - obs.hull_rad
            ki, li, oi = np.nonzero(d <= hthr)
            if len(ki):
                axes = np.concatenate(
                    [obs.hull_ax[oi], link_axes(ki, li), _unit(centre[ki, li] - obs.hull_c[oi])[:, None]], axis=1
                )
                other = _hull_support(m, obs.hull_l[oi], obs.hull_rot[oi], obs.hull_c[oi], axes)
                gap = _gap(hull_support(ki, li, axes), other)
                ok[ki[gap <= hthr]] = False
        return ok

    def _self_clear(self, lrot, lpos, centre) -> np.ndarray:
        """(K,) no self pair the rule reads within twice the hull margin (penetration is what it forbids)."""
        m, k = self.model, len(centre)
        ok = np.ones(k, dtype=bool)
        if not len(self._self):
            return ok
        thr = 2 * HULL_MARGIN + SLACK
        a, b = self._self[:, 0], self._self[:, 1]
        d = np.linalg.norm(centre[:, a] - centre[:, b], axis=-1) - m.radius[a] - m.radius[b]
        ki, pi = np.nonzero(d <= thr)
        if not len(ki):
            return ok
        la, lb = a[pi], b[pi]
        axes = np.concatenate(
            [
                np.einsum("tij,taj->tai", lrot[ki, la], m.axes[la]),
                np.einsum("tij,taj->tai", lrot[ki, lb], m.axes[lb]),
                _unit(centre[ki, la] - centre[ki, lb])[:, None],
            ],
            axis=1,
        )
        gap = _gap(
            _hull_support(m, la, lrot[ki, la], centre[ki, la], axes),
            _hull_support(m, lb, lrot[ki, lb], centre[ki, lb], axes),
        )
        ok[ki[gap <= thr]] = False
        return ok

    def _load_reach(self, arm: Panda) -> float:
        """How far the carried cylinder reaches from the grasp frame (0 without one)."""
        if arm.attached is None or (shape := self._load_shape(arm.attached)) is None:
            return 0.0
        return float(np.linalg.norm(arm.attachment[1])) + float(np.hypot(shape[0], shape[1]))

    def _load_shape(self, body: int) -> tuple[float, float, np.ndarray] | None:
        """(radius, half height, axis in the body frame) of a carried cylinder, or None."""
        shapes = self.sim.collision_primitives(body)
        if len(shapes) != 1 or shapes[0][0] != "cylinder":
            return None
        _, centre, rot, dims = shapes[0]
        pos, quat = self.sim.get_pose(body)
        if not np.allclose(centre, pos, atol=1e-9):
            return None
        body_rot = np.asarray(Sim.matrix_from_quat(quat))
        return float(dims[0]), float(dims[1]), body_rot.T @ rot[:, 2]

    def _load_clear(self, arm: Panda, obs: Obstacles, ee_rot, ee_pos) -> np.ndarray:
        """(K,) the carried cylinder clear of every obstacle but the body it may touch."""
        body, rel_pos, rel_quat = arm.attachment
        k = len(ee_pos)
        ok = np.ones(k, dtype=bool)
        shape = self._load_shape(body)
        if shape is None:  # not one cylinder at its body's origin: nothing is certified
            return ~ok
        radius, hz, axis = shape
        rel_rot = np.asarray(Sim.matrix_from_quat(rel_quat))
        c = np.einsum("kij,j->ki", ee_rot, rel_pos) + ee_pos
        a = np.einsum("kij,j->ki", ee_rot, rel_rot @ axis)
        thr = MARGIN + SLACK
        reach = np.hypot(radius, hz)

        def load_support(ki, u):
            return _cyl_support(c[ki], a[ki], np.full(len(ki), radius), np.full(len(ki), hz), u)

        if len(obs.box_c):
            near = _box_closest(c[:, None], obs.box_c, obs.box_r, obs.box_h)
            d = np.linalg.norm(c[:, None] - near, axis=-1) - reach
            ki, oi = np.nonzero((d <= thr) & ~obs.box_free)
            if len(ki):
                axes = np.concatenate(
                    [np.swapaxes(obs.box_r[oi], 1, 2), a[ki][:, None], _unit(c[ki] - near[ki, oi])[:, None]], axis=1
                )
                gap = _gap(load_support(ki, axes), _box_support(obs.box_c[oi], obs.box_r[oi], obs.box_h[oi], axes))
                ok[ki[gap <= thr]] = False
        if len(obs.cyl_c):
            near = _cyl_closest(c[:, None], obs.cyl_c, obs.cyl_a, obs.cyl_r, obs.cyl_hz)
            d = np.linalg.norm(c[:, None] - near, axis=-1) - reach
            ki, oi = np.nonzero((d <= thr) & ~obs.cyl_free)
            if len(ki):
                to = c[ki] - obs.cyl_c[oi]
                flat = to - np.einsum("ti,ti->t", to, obs.cyl_a[oi])[:, None] * obs.cyl_a[oi]
                axes = np.concatenate(
                    [
                        obs.cyl_a[oi][:, None],
                        a[ki][:, None],
                        _unit(c[ki] - near[ki, oi])[:, None],
                        _unit(flat)[:, None],
                    ],
                    axis=1,
                )
                gap = _gap(
                    load_support(ki, axes),
                    _cyl_support(obs.cyl_c[oi], obs.cyl_a[oi], obs.cyl_r[oi], obs.cyl_hz[oi], axes),
                )
                ok[ki[gap <= thr]] = False
        if len(obs.hull_c):
            hthr = thr + HULL_MARGIN
            d = np.linalg.norm(c[:, None] - obs.hull_c, axis=-1) - reach - obs.hull_rad
            ki, oi = np.nonzero(d <= hthr)
            if len(ki):
                axes = np.concatenate([obs.hull_ax[oi], a[ki][:, None], _unit(c[ki] - obs.hull_c[oi])[:, None]], axis=1)
                other = _hull_support(self.model, obs.hull_l[oi], obs.hull_rot[oi], obs.hull_c[oi], axes)
                gap = _gap(load_support(ki, axes), other)
                ok[ki[gap <= hthr]] = False
        return ok

"""The separation certificates' surplus in numpy: the reference the compiled kernel is tested against.

:func:`surplus` is :meth:`dual_retrieval_env.motion.separation.Separation.surplus`
computed with numpy arrays over the same :class:`~dual_retrieval_env.motion.shapes.Shapes`
(the obstacles the certifier gathers, the pieces it poses) instead of the compiled loops
of :mod:`dual_retrieval_env.motion.separation_kernel`: the same bounding spheres, the
same candidate separating axes, the same support tables. Every function here is exact
or errs on the side of a smaller distance (see the certifier's module docs).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from dual_retrieval_env.arm.hulls import HULL_MARGIN, HullModel, support_bound
from dual_retrieval_env.motion import separation
from dual_retrieval_env.motion.robots import Panda
from dual_retrieval_env.motion.separation import CAP, GROUPS, SLACK, Separation
from dual_retrieval_env.motion.shapes import Shapes
from dual_retrieval_env.motion.trajectory import MARGIN

_UP = np.array([0.0, 0.0, 1.0])


def unit(v: np.ndarray) -> np.ndarray:
    """Rows of ``v`` normalised; zero rows become the vertical (any unit axis is a valid candidate)."""
    n = np.sqrt((v * v).sum(axis=-1, keepdims=True))
    return np.where(n > 1e-12, v / np.maximum(n, 1e-12), _UP)


def gap(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """(T,) the widest separation of two (lo, hi) supports (T, A) over the axes (negative: overlap)."""
    return np.maximum(b[0] - a[1], a[0] - b[1]).max(axis=1)


def take(shapes: Shapes, keep: np.ndarray) -> Shapes:
    """The shapes selected by the boolean mask or index array ``keep`` (unposed shapes only)."""
    return dataclasses.replace(
        shapes,
        centre=shapes.centre[keep],
        rot=shapes.rot[keep],
        size=shapes.size[keep],
        link=shapes.link[keep],
        free=shapes.free[keep],
    )


def reach(shapes: Shapes) -> np.ndarray:
    """(M,) how far a shape reaches beyond its closest point to an outside point: a hull's bounding radius."""
    return shapes.size[:, 0] if shapes.kind == "hull" else np.zeros(len(shapes))


def closest(shapes: Shapes, p: np.ndarray) -> np.ndarray:
    """(..., M, 3) the point of shape i closest to ``p[..., i, :]`` (..., M, 3); a hull's centre."""
    if shapes.kind == "box":
        local = ((p - shapes.centre)[..., None, :] @ shapes.rot)[..., 0, :]
        return shapes.centre + (shapes.rot @ np.clip(local, -shapes.size, shapes.size)[..., None])[..., 0]
    if shapes.kind == "cylinder":
        axis = shapes.rot[:, :, 2]
        d = p - shapes.centre
        along = (d * axis).sum(axis=-1)
        radial = d - along[..., None] * axis
        rn = np.sqrt((radial * radial).sum(axis=-1, keepdims=True))
        radial = radial * np.minimum(1.0, shapes.size[:, :1] / np.maximum(rn, 1e-12))
        return shapes.centre + np.clip(along, -shapes.size[:, 1], shapes.size[:, 1])[..., None] * axis + radial
    return np.broadcast_to(shapes.centre, p.shape)


def axes(shapes: Shapes, model: HullModel, rot: np.ndarray, link: np.ndarray) -> np.ndarray:
    """(T, a, 3) candidate separating axes of T posed shapes (their rotations ``rot``, rows ``link``)."""
    if shapes.kind == "box":
        return np.swapaxes(rot, 1, 2)
    if shapes.kind == "cylinder":
        return rot[:, None, :, 2]
    return model.axes[link] @ np.swapaxes(rot, 1, 2)


def support(
    shapes: Shapes,
    model: HullModel,
    centre: np.ndarray,
    rot: np.ndarray,
    size: np.ndarray,
    link: np.ndarray,
    u: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) of T posed shapes along axes ``u`` (T, A, 3): intervals holding each shape's projection."""
    mid = (u @ centre[:, :, None])[..., 0]
    if shapes.kind == "box":
        half = (np.abs(u @ rot) @ size[:, :, None])[..., 0]
        return mid - half, mid + half
    if shapes.kind == "cylinder":
        along = np.abs((u @ rot[:, :, 2:])[..., 0])
        half = size[:, :1] * np.sqrt(np.maximum(1.0 - along**2, 0.0)) + size[:, 1:2] * along
        return mid - half, mid + half
    local = u @ rot
    return mid - support_bound(model.table, link, -local), mid + support_bound(model.table, link, local)


def surplus(
    sep: Separation, arm: Panda, pts: np.ndarray, excluded: frozenset[int], carry_free: int | None
) -> np.ndarray:
    """:meth:`Separation.surplus` of ``sep`` in numpy: (K, GROUPS) for configurations ``pts`` (K, 7)."""
    links, load = sep._moving(arm, pts)
    families = sep._obstacles(arm, excluded, carry_free)
    out = _self_surplus(sep, links)
    pad = CAP + MARGIN + SLACK + 2 * HULL_MARGIN
    for piece in [links] if load is None else [links, load]:
        radius = separation._reach(piece)[None, :, None]
        lo = (piece.centre - radius).min(axis=0) - pad  # (P, 3) each piece's swept box
        hi = (piece.centre + radius).max(axis=0) + pad
        for family in families:
            if not len(family):
                continue
            half = family.half_extent()
            meets = ((family.centre + half >= lo[:, None]) & (family.centre - half <= hi[:, None])).all(axis=-1)
            if piece.free.any():  # the load: the body it may touch is not read
                meets &= ~(piece.free[:, None] & family.free[None, :])
            pi, oi = np.nonzero(meets)
            if len(pi):
                out[:, 0] = np.minimum(out[:, 0], _pair_surplus(sep.model, piece, pi, take(family, oi)))
    return out


def _pair_surplus(m: HullModel, piece: Shapes, pi: np.ndarray, obstacle: Shapes) -> np.ndarray:
    """(K,) the smallest surplus of posed pieces ``pi`` against the obstacles paired with them."""
    centre = piece.centre[:, pi]  # (K, N, 3): column n is piece pi[n] against obstacle n
    near = closest(obstacle, centre)
    to = centre - near
    d = np.sqrt((to * to).sum(axis=-1)) - separation._reach(piece)[pi] - reach(obstacle)
    thr = MARGIN + SLACK + piece.margin + obstacle.margin
    ki, ni = np.nonzero(d <= thr)
    if len(ki):
        pk, rot = pi[ni], piece.rot[ki, pi[ni]]
        candidates = [axes(obstacle, m, obstacle.rot[ni], obstacle.link[ni]), axes(piece, m, rot, piece.link[pk])]
        t = to[ki, ni]
        candidates.append(unit(t)[:, None])
        if obstacle.kind == "cylinder":  # across the obstacle's axis
            a = obstacle.rot[ni, :, 2]
            candidates.append(unit(t - (t * a).sum(axis=1, keepdims=True) * a)[:, None])
        u = np.concatenate(candidates, axis=1)
        g = gap(
            support(piece, m, centre[ki, ni], rot, piece.size[pk], piece.link[pk], u),
            support(obstacle, m, obstacle.centre[ni], obstacle.rot[ni], obstacle.size[ni], obstacle.link[ni], u),
        )
        d[ki, ni] = np.maximum(d[ki, ni], g)
    return (d - thr).min(axis=1)


def _self_surplus(sep: Separation, links: Shapes) -> np.ndarray:
    """(K, GROUPS) the smallest surplus of the self pairs per group (threshold: the two hull margins)."""
    m, k = sep.model, len(links.centre)  # (the model first: it builds the pairs)
    out = np.full((k, GROUPS), CAP)
    if not len(sep._self):
        return out
    a, b = sep._self[:, 0], sep._self[:, 1]
    to = links.centre[:, a] - links.centre[:, b]
    d = np.sqrt((to * to).sum(axis=-1)) - m.radius[a] - m.radius[b]
    thr = 2 * HULL_MARGIN + SLACK
    ki, pi = np.nonzero(d <= thr)
    if len(ki):
        la, lb = a[pi], b[pi]
        ra, rb = links.rot[ki, la], links.rot[ki, lb]
        u = np.concatenate([axes(links, m, ra, la), axes(links, m, rb, lb), unit(to[ki, pi])[:, None]], axis=1)
        g = gap(
            support(links, m, links.centre[ki, la], ra, links.size[la], la, u),
            support(links, m, links.centre[ki, lb], rb, links.size[lb], lb, u),
        )
        d[ki, pi] = np.maximum(d[ki, pi], g)
    for group in np.unique(sep._group):
        cols = sep._group == group
        out[:, group] = np.minimum(CAP, (d[:, cols] - thr).min(axis=1))
    return out

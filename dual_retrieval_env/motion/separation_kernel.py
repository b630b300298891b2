"""The surplus of :mod:`~dual_retrieval_env.motion.separation` as compiled loops (numba).

Why: the same surplus in numpy (``tests/reference_separation.py``, the reference)
costs about 0.6 ms per call before the first sample, in the bookkeeping of some sixty
small-array operations, so only long segments would repay it. These loops do the same
computation -- the forward kinematics, the bounding spheres, the separating-axis test
over the same candidate axes and the same support tables -- for a few µs per sample
and a few µs per call, so that every segment, Cartesian line and RRT edge can ask.
``tests/test_separation.py`` checks that the two agree on real segments.

Inputs are packed arrays (numba's dispatch cost grows with the number of arguments);
:func:`pack_obstacles` and :func:`pack_load` document their layouts. This module
imports numba: :mod:`~dual_retrieval_env.motion.separation` imports it on the first
certificate, so geometric-mode runs never load it. The compiled code is cached on disk
(``__pycache__``) after the first run.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["BOX", "CYL", "HULL", "pack_load", "pack_obstacles", "surplus"]

jit = numba.njit(cache=True)

#: Row widths of the packed obstacle arrays.
BOX, CYL, HULL = 16, 10, 15


def pack_obstacles(box, cyl, hull) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Obstacle rows for the kernel, and every obstacle's world AABB.

    Rows: a box is (centre 3, rotation 9 row-major, half extents 3, free); a cylinder
    (centre 3, axis 3, radius, half height, free, 0); a hull (model row, rotation 9,
    bounding centre 3, bounding radius, 0). The AABBs (M, 6: low 3, high 3) are in the
    order boxes, cylinders, hulls.
    """
    b = np.concatenate([box.centre, box.rot.reshape(-1, 9), box.size, box.free[:, None]], axis=1)
    c = np.concatenate(
        [cyl.centre, cyl.rot[:, :, 2], cyl.size[:, :2], cyl.free[:, None], np.zeros((len(cyl), 1))], axis=1
    )
    h = np.concatenate(
        [hull.link[:, None], hull.rot.reshape(-1, 9), hull.centre, hull.size[:, :1], np.zeros((len(hull), 1))], axis=1
    )
    boxes = [np.concatenate([f.centre - f.half_extent(), f.centre + f.half_extent()], axis=1) for f in (box, cyl, hull)]
    return (
        np.ascontiguousarray(b.reshape(-1, BOX), dtype=float),
        np.ascontiguousarray(c.reshape(-1, CYL), dtype=float),
        np.ascontiguousarray(h.reshape(-1, HULL), dtype=float),
        np.ascontiguousarray(np.concatenate(boxes).reshape(-1, 6), dtype=float),
    )


def pack_load(rel_pos, rel_rot, radius: float, half_height: float) -> np.ndarray:
    """The carried cylinder: (1, its centre 3 and rotation 9 in the grasp frame, radius, half height); zeros: none."""
    if rel_pos is None:
        return np.zeros(15)
    return np.concatenate([[1.0], rel_pos, np.asarray(rel_rot).ravel(), [radius, half_height]]).astype(float)


@jit
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@jit
def _table_hi(table, link, rot, u):
    """Upper bound of a hull's support about its centre along world ``u`` (its rotation ``rot``)."""
    x = rot[0, 0] * u[0] + rot[1, 0] * u[1] + rot[2, 0] * u[2]
    y = rot[0, 1] * u[0] + rot[1, 1] * u[1] + rot[2, 1] * u[2]
    z = rot[0, 2] * u[0] + rot[1, 2] * u[1] + rot[2, 2] * u[2]
    ax, ay, az = abs(x), abs(y), abs(z)
    if ax >= ay and ax >= az:
        face, major, first, second = (0 if x >= 0 else 1), ax, y, z
    elif ay >= az:
        face, major, first, second = (2 if y >= 0 else 3), ay, x, z
    else:
        face, major, first, second = (4 if z >= 0 else 5), az, x, y
    n = table.shape[-1]
    ia = min(max(int((first / major + 1.0) * (n / 2)), 0), n - 1)
    ib = min(max(int((second / major + 1.0) * (n / 2)), 0), n - 1)
    return table[link, face, ia, ib]


@jit
def _hull_interval(table, link, rot, centre, u, neg):
    mid = _dot(centre, u)
    neg[0], neg[1], neg[2] = -u[0], -u[1], -u[2]
    return mid - _table_hi(table, link, rot, neg), mid + _table_hi(table, link, rot, u)


@jit
def _cyl_interval(c, a, rad, hz, u):
    mid = _dot(c, u)
    along = abs(_dot(a, u))
    half = rad * math.sqrt(max(1.0 - along * along, 0.0)) + hz * along
    return mid - half, mid + half


@jit
def _normalise(v, out):
    n = math.sqrt(_dot(v, v))
    if n > 1e-12:
        out[0], out[1], out[2] = v[0] / n, v[1] / n, v[2] / n
    else:
        out[0], out[1], out[2] = 0.0, 0.0, 1.0


@jit
def _mul(a, b, out):
    """out = a @ b for rigid 4x4 transforms (the last row stays 0 0 0 1)."""
    for r in range(3):
        for col in range(4):
            out[r, col] = a[r, 0] * b[0, col] + a[r, 1] * b[1, col] + a[r, 2] * b[2, col]
        out[r, 3] += a[r, 3]
    out[3, 0], out[3, 1], out[3, 2], out[3, 3] = 0.0, 0.0, 0.0, 1.0


@jit
def _frames(q, opening, base, origins, fixed, base_rot, rows, lrot, lpos, ee, frames, step):
    """World rotations and origins of the model's links at ``q``; ``ee``: the grasp frame.

    ``frames`` (13, 4, 4) and ``step`` (4, 4) are scratch space.
    """
    for r in range(4):
        for col in range(4):
            frames[0, r, col] = 1.0 if r == col else 0.0
    for i in range(7):
        c, s = math.cos(q[i]), math.sin(q[i])
        _mul(frames[i], origins[i], step)
        for r in range(3):  # step @ Rz(q_i)
            a, b = step[r, 0], step[r, 1]
            frames[i + 1, r, 0], frames[i + 1, r, 1] = a * c + b * s, -a * s + b * c
            frames[i + 1, r, 2], frames[i + 1, r, 3] = step[r, 2], step[r, 3]
        frames[i + 1, 3, 0], frames[i + 1, 3, 1], frames[i + 1, 3, 2], frames[i + 1, 3, 3] = 0.0, 0.0, 0.0, 1.0
    _mul(frames[7], fixed[0], frames[8])
    _mul(frames[8], fixed[1], frames[9])
    _mul(frames[9], fixed[2], frames[10])
    _mul(frames[9], fixed[2], frames[11])
    for r in range(3):  # the fingers slide along the hand's +y and -y
        frames[10, r, 3] += frames[9, r, 1] * opening
        frames[11, r, 3] -= frames[9, r, 1] * opening
    _mul(frames[9], fixed[3], frames[12])
    for li in range(rows.shape[0]):
        f = frames[rows[li]]
        for r in range(3):
            for col in range(3):
                lrot[li, r, col] = base_rot[r, 0] * f[0, col] + base_rot[r, 1] * f[1, col] + base_rot[r, 2] * f[2, col]
            lpos[li, r] = base_rot[r, 0] * f[0, 3] + base_rot[r, 1] * f[1, 3] + base_rot[r, 2] * f[2, 3] + base[r]
    g = frames[12]
    for r in range(3):
        for col in range(3):
            ee[r, col] = base_rot[r, 0] * g[0, col] + base_rot[r, 1] * g[1, col] + base_rot[r, 2] * g[2, col]
        ee[r, 3] = base_rot[r, 0] * g[0, 3] + base_rot[r, 1] * g[1, 3] + base_rot[r, 2] * g[2, 3] + base[r]


@jit
def _rotated(axis, rot, u):
    """u = rot @ axis: a hull's principal axis in the world."""
    for j in range(3):
        u[j] = axis[0] * rot[j, 0] + axis[1] * rot[j, 1] + axis[2] * rot[j, 2]


@jit
def _gap_to_obstacle(family, o, cen, reach, boxes, cyls, hulls, t, p):
    """Distance from the piece's bounding sphere to obstacle ``o`` (a lower bound), and
    in ``t`` the vector from the obstacle's closest point (a hull's centre) to the piece's centre."""
    if family == 0:
        for i in range(3):  # the box point closest to the centre, in the box frame
            loc = 0.0
            for j in range(3):
                loc += boxes[o, 3 + 3 * j + i] * (cen[j] - boxes[o, j])
            p[i] = min(max(loc, -boxes[o, 12 + i]), boxes[o, 12 + i])
        for j in range(3):
            r = boxes[o, 3 + 3 * j : 6 + 3 * j]
            t[j] = cen[j] - (boxes[o, j] + r[0] * p[0] + r[1] * p[1] + r[2] * p[2])
        return math.sqrt(_dot(t, t)) - reach
    if family == 1:
        a = cyls[o, 3:6]
        along = 0.0
        for j in range(3):
            t[j] = cen[j] - cyls[o, j]
            along += t[j] * a[j]
        for j in range(3):
            p[j] = t[j] - along * a[j]  # radial part
        scale = min(1.0, cyls[o, 6] / max(math.sqrt(_dot(p, p)), 1e-12))
        al = min(max(along, -cyls[o, 7]), cyls[o, 7])
        for j in range(3):
            t[j] = cen[j] - (cyls[o, j] + al * a[j] + p[j] * scale)
        return math.sqrt(_dot(t, t)) - reach
    for j in range(3):
        t[j] = cen[j] - hulls[o, 10 + j]
    return math.sqrt(_dot(t, t)) - reach - hulls[o, 13]


@jit
def _axis(ai, family, o, kind, link, rot, axes, boxes, cyls, hulls, t, u, neg):
    """Candidate axis ``ai`` into ``u``; False if the pair has no such axis.

    0-2: the obstacle's (a box's three, a cylinder's one, a hull's three); 3-5: the
    piece's (a hull's three, a cylinder's one); 6: the closest-point direction; 7: for a
    cylinder obstacle, that direction across its axis.
    """
    if ai < 3:
        if family == 0:
            u[0], u[1], u[2] = boxes[o, 3 + ai], boxes[o, 6 + ai], boxes[o, 9 + ai]
        elif family == 1:
            if ai > 0:
                return False
            u[0], u[1], u[2] = cyls[o, 3], cyls[o, 4], cyls[o, 5]
        else:
            _rotated(axes[int(hulls[o, 0]), ai], hulls[o, 1:10].reshape(3, 3), u)
    elif ai < 6:
        if kind == 1:
            if ai > 3:
                return False
            u[0], u[1], u[2] = rot[0, 2], rot[1, 2], rot[2, 2]
        else:
            _rotated(axes[link, ai - 3], rot, u)
    elif ai == 6:
        _normalise(t, u)
    else:
        if family != 1:
            return False
        a = cyls[o, 3:6]
        along = _dot(t, a)
        for j in range(3):
            neg[j] = t[j] - along * a[j]
        _normalise(neg, u)
    return True


@jit
def _obstacle_interval(family, o, table, boxes, cyls, hulls, u, neg):
    if family == 0:
        mid, half = _dot(boxes[o, 0:3], u), 0.0
        for i in range(3):
            half += boxes[o, 12 + i] * abs(boxes[o, 3 + i] * u[0] + boxes[o, 6 + i] * u[1] + boxes[o, 9 + i] * u[2])
        return mid - half, mid + half
    if family == 1:
        return _cyl_interval(cyls[o, 0:3], cyls[o, 3:6], cyls[o, 6], cyls[o, 7], u)
    return _hull_interval(table, int(hulls[o, 0]), hulls[o, 1:10].reshape(3, 3), hulls[o, 10:13], u, neg)


@jit
def _piece(kind, cen, rot, rad, hz, reach, link, table, axes, thr, hull_margin, cap, skip_free,
           boxes, cyls, hulls, aabb, u, t, neg, p):  # fmt: skip
    """Smallest (lower bound - threshold) of one posed piece against the obstacles (at most ``cap``).

    kind 0: an arm hull (model row ``link``, rotation ``rot``, centre ``cen``); 1: a
    cylinder (axis rot[:, 2], radius ``rad``, half height ``hz``). ``skip_free``: the
    obstacles marked free are not read (the load and the body it may touch).
    """
    best = cap
    nb, nc, nh = boxes.shape[0], cyls.shape[0], hulls.shape[0]
    for o_all in range(nb + nc + nh):
        family = 0 if o_all < nb else (1 if o_all < nb + nc else 2)
        o = o_all - (0 if family == 0 else (nb if family == 1 else nb + nc))
        limit = thr + (hull_margin if family == 2 else 0.0)
        if skip_free and ((family == 0 and boxes[o, 15] > 0.5) or (family == 1 and cyls[o, 8] > 0.5)):
            continue
        pad = reach + cap + limit  # broad phase: a pair farther apart than the cap cannot bind
        far = False
        for j in range(3):
            far = far or cen[j] - pad > aabb[o_all, 3 + j] or cen[j] + pad < aabb[o_all, j]
        if far:
            continue
        d = _gap_to_obstacle(family, o, cen, reach, boxes, cyls, hulls, t, p)
        if d <= limit:
            for ai in range(8):
                if not _axis(ai, family, o, kind, link, rot, axes, boxes, cyls, hulls, t, u, neg):
                    continue
                if kind == 0:
                    lo_p, hi_p = _hull_interval(table, link, rot, cen, u, neg)
                else:
                    lo_p, hi_p = _cyl_interval(cen, rot[:, 2], rad, hz, u)
                lo_o, hi_o = _obstacle_interval(family, o, table, boxes, cyls, hulls, u, neg)
                d = max(d, max(lo_o - hi_p, lo_p - hi_o))
        best = min(best, d - limit)
    return best


@jit
def _self_pairs(out_k, lrot, lcen, radius, axes, table, pairs, thr_self, cap, u, t, neg):
    """Each self pair's (lower bound - threshold) into its group's column of ``out_k``."""
    for pair in range(pairs.shape[0]):
        a, b, g = pairs[pair, 0], pairs[pair, 1], pairs[pair, 2]
        for j in range(3):
            t[j] = lcen[a, j] - lcen[b, j]
        d = math.sqrt(_dot(t, t)) - radius[a] - radius[b]
        if d <= thr_self:
            for ai in range(7):
                if ai < 6:
                    w = a if ai < 3 else b
                    _rotated(axes[w, ai % 3], lrot[w], u)
                else:
                    _normalise(t, u)
                lo_a, hi_a = _hull_interval(table, a, lrot[a], lcen[a], u, neg)
                lo_b, hi_b = _hull_interval(table, b, lrot[b], lcen[b], u, neg)
                d = max(d, max(lo_b - hi_a, lo_a - hi_b))
        out_k[g] = min(out_k[g], min(cap, d - thr_self))


@jit
def _posed_load(ee, rel_pos, rel_rot, load_c, load_rot):
    """The carried cylinder's world centre and rotation from the grasp frame ``ee``."""
    for r in range(3):
        load_c[r] = ee[r, 3] + _dot(ee[r, 0:3], rel_pos)
        for col in range(3):
            load_rot[r, col] = ee[r, 0] * rel_rot[0, col] + ee[r, 1] * rel_rot[1, col] + ee[r, 2] * rel_rot[2, col]


@jit
def surplus(q, opening, base, fk, model, boxes, cyls, hulls, aabb, load, pairs, consts):  # fmt: skip
    """(K, groups) the surplus of :meth:`Separation.surplus` for configurations ``q`` (K, 7).

    ``fk``: (origins (7, 4, 4), fixed (4, 4, 4): flange, hand, finger base, grasp
    frame; base rotation (3, 3)); ``model``: (rows, centres, radii, axes, tables);
    ``pairs``: (P, 3) self pairs (row a, row b, group); ``consts``: (link threshold,
    load threshold, self threshold, hull margin, cap, groups).
    """
    origins, fixed, base_rot = fk
    rows, centre_l, radius, axes, table = model
    thr_link, thr_load, thr_self, hull_margin, cap, groups = consts
    k_n, l_n = q.shape[0], rows.shape[0]
    out = np.full((k_n, int(groups)), cap)
    lrot, lpos, lcen = np.empty((l_n, 3, 3)), np.empty((l_n, 3)), np.empty((l_n, 3))
    ee, load_rot, load_c = np.empty((4, 4)), np.empty((3, 3)), np.empty(3)
    frames, step = np.empty((13, 4, 4)), np.empty((4, 4))
    u, t, neg, p = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    rel_pos, rel_rot = load[1:4], load[4:13].reshape(3, 3)
    load_reach = math.hypot(load[13], load[14])
    for k in range(k_n):
        _frames(q[k], opening, base, origins, fixed, base_rot, rows, lrot, lpos, ee, frames, step)
        for li in range(l_n):
            for r in range(3):
                lcen[li, r] = lpos[li, r] + _dot(lrot[li, r], centre_l[li])
        best = cap
        for li in range(l_n):
            s = _piece(0, lcen[li], lrot[li], 0.0, 0.0, radius[li], li, table, axes, thr_link, hull_margin, cap, False,
                       boxes, cyls, hulls, aabb, u, t, neg, p)  # fmt: skip
            best = min(best, s)
        if load[0] > 0.5:
            _posed_load(ee, rel_pos, rel_rot, load_c, load_rot)
            s = _piece(1, load_c, load_rot, load[13], load[14], load_reach, 0, table, axes, thr_load, hull_margin, cap,
                       True, boxes, cyls, hulls, aabb, u, t, neg, p)  # fmt: skip
            best = min(best, s)
        out[k, 0] = min(out[k, 0], best)
        _self_pairs(out[k], lrot, lcen, radius, axes, table, pairs, thr_self, cap, u, t, neg)
    return out

"""The time model's task geometry and linear fits as one compiled call (numba).

Why: geometric mode asks the time model once per step, and in Python floats its
geometry (:func:`~dual_retrieval_env.mmas.time_model.geometry`) and the four linear
fits were about a sixth of a step. :func:`task_geometry` does the same float
operations in the same order (``tests/reference_time_model.py`` keeps the numpy form
they come from; the tests compare every feature), so every duration is the same float.

This module imports numba; :mod:`~dual_retrieval_env.mmas.time_model` imports it on
the first task. The compiled code is cached on disk (``__pycache__``).
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["N_FEATURES", "pairwise_sum", "task_geometry"]

jit = numba.njit(cache=True)

#: How many features :func:`task_geometry` computes: const, entry, inside, bearing, yaw,
#: drop, radius, then slot, drop and radius of each of the 4 place slots (the order of
#: ``time_model._VECTOR``, which names them); the grasp height and the unit approach
#: direction's x and y follow them.
N_FEATURES = 19
_N_SLOTS = 4
_N_OUT = N_FEATURES + 3


@jit
def _block(a, lo, n):
    """numpy's sum of at most 128 terms: in order below 8, else 8 running sums over them."""
    if n < 8:
        res = 0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - n % 8:
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@jit
def pairwise_sum(a, lo, n):
    """``np.sum`` of ``a[lo:lo + n]`` (float64), term for term: numpy's pairwise summation.

    Blocks of up to 128 terms (:func:`_block`); a longer run is the sum of its two halves
    (the first a multiple of 8 long), left first. numpy recurses; this walks the same tree
    with a stack (numba's cached code cannot call itself).
    """
    if n <= 128:
        return _block(a, lo, n)
    # Frames: start, length, the halves done so far (0, 1, 2) and the left half's sum.
    starts, lengths = np.empty(64, np.int64), np.empty(64, np.int64)
    done, left = np.zeros(64, np.int64), np.zeros(64)
    starts[0], lengths[0], done[0], top = lo, n, 0, 0
    value = 0.0
    while top >= 0:
        s, m = starts[top], lengths[top]
        if m <= 128 or done[top] == 2:
            value = _block(a, s, m) if m <= 128 else left[top] + value
            top -= 1  # ``value`` goes to the parent: its left half's sum, or its right half's
            if top >= 0 and done[top] == 1:
                left[top] = value
            continue
        half = m // 2
        half -= half % 8
        done[top] += 1
        child_start, child_len = (s, half) if done[top] == 1 else (s + half, m - half)
        top += 1
        starts[top], lengths[top], done[top] = child_start, child_len, 0
    return value


@jit
def _max(a, b):
    """Python's ``max(a, b)``: ``a`` unless ``b`` is larger."""
    return b if b > a else a


@jit
def task_geometry(pts, sx, sy, sz, bx, by, h, radius, slot, below_top, entry_y, idx, coef, lens):
    """The fitted features of one task and its linear sums.

    Args:
        pts: (K, 2) the access path, entry point first, the object last (K >= 2).
        sx, sy, sz: The robot's standby point.
        bx, by: The robot's base.
        h, radius: The object's height and radius.
        slot: The place slot (its count of earlier tasks).
        below_top: How far below the top the hand grasps (``ArmGeometry.grasp_below_top``).
        entry_y: Where the approach starts, just outside the opening.
        idx, coef: (L, C) per linear model, the feature indices (into the features)
            and coefficients of its terms, in the order it sums them.
        lens: (L,) how many terms each model has.

    Returns:
        (F + 3 + L,) float64: the :data:`N_FEATURES` features, the grasp height, the
        approach's x and y, then each model's sum of ``coef * feature`` over its
        terms, from 0 in order.
    """
    out = np.empty(_N_OUT + lens.shape[0])
    z = _max(h - below_top, 0.5 * h)
    k_last = pts.shape[0] - 1
    tx, ty = pts[k_last, 0], pts[k_last, 1]
    rx, ry = tx - bx, ty - by  # radial: base to object
    ax, ay = tx - pts[k_last - 1, 0], ty - pts[k_last - 1, 1]  # approach: the last hop
    scale = _max(math.sqrt(ax * ax + ay * ay), 1e-9)
    ax, ay = ax / scale, ay / scale
    # The motion layer joins standby and the entry point just outside the opening in
    # joint space, then brings the hand in level along the access path.
    x0, y0, x1, y1 = pts[0, 0], pts[0, 1], pts[1, 0], pts[1, 1]
    fx, fy = x1 - x0, y1 - y0
    if abs(fy) > 1e-9:
        k = (entry_y - y0) / fy
        ex, ey = x0 + k * fx, y0 + k * fy
    else:
        ex, ey = x0, y0
    dx, dy, dz = ex - sx, ey - sy, z - sz
    # The hand stays at height z inside: each leg's z difference is 0.
    legs = np.empty(k_last)
    x, y = ex, ey
    for i in range(1, k_last + 1):
        u, v = pts[i, 0], pts[i, 1]
        legs[i - 1] = math.sqrt((u - x) * (u - x) + (v - y) * (v - y) + 0.0)
        x, y = u, v
    drop = sz - z
    out[0] = 1.0
    out[1] = math.sqrt(dx * dx + dy * dy + dz * dz)
    out[2] = pairwise_sum(legs, 0, k_last)
    out[3] = abs(math.atan2(rx * 1.0 - ry * 0.0, rx * 0.0 + ry * 1.0))  # against +y
    out[4] = abs(math.atan2(ax * ry - ay * rx, ax * rx + ay * ry))
    out[5] = drop
    out[6] = radius
    for s in range(_N_SLOTS):
        v = 1.0 if slot % _N_SLOTS == s else 0.0  # one-hot
        out[7 + s] = v
        # Per-slot slopes: each slot's place is its own joint motion.
        out[7 + _N_SLOTS + s] = v * drop
        out[7 + 2 * _N_SLOTS + s] = v * radius
    out[_N_OUT - 3] = z
    out[_N_OUT - 2] = ax
    out[_N_OUT - 1] = ay
    for m in range(lens.shape[0]):
        total = 0.0
        for j in range(lens[m]):
            total += coef[m, j] * out[idx[m, j]]
        out[_N_OUT + m] = total
    return out

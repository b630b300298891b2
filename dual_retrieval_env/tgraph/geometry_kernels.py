"""The T-graph's geometry as compiled loops (numba): corridor bands, grasp footprints, the fan, hops.

Why: the same geometry in numpy (``tests/reference_geometry.py``, the reference) is a
few dozen small-array operations per call, and every scene asks for hundreds of
corridors and grasps in many small calls (the sampler asks for every draw). These loops
do the same computation element by element, with the same float operations in the
same order (the capability lookups are :mod:`dual_retrieval_env.arm.capability_kernel`'s,
the trigonometry is libm's, as numpy's is), so the answers are identical; the tests
compare them on random segments, grasps and scenes.

* :func:`arm_hits`: which objects the corridor bands meet along segments, and whether
  they stay off the walls (:func:`dual_retrieval_env.tgraph.corridor.arm_hits`);
* :func:`grasp_hits`: which objects the forearm touches at grasps
  (:func:`dual_retrieval_env.tgraph.entry_fan.grasp_hits`);
* :func:`fan`: the entry fan into objects, corridors and grasps at once
  (:func:`dual_retrieval_env.tgraph.entry_fan.fan`), and :func:`entry_clear`, its verdict
  for one object swept only as far as it takes;
* :func:`hop_table`: the hops a wrist can hold (:func:`dual_retrieval_env.tgraph.hops.hop_table`).

This module imports numba; :func:`dual_retrieval_env.tgraph.corridor.geometry_kernels`
imports it on first use. The compiled code is cached on disk (``__pycache__``).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from dual_retrieval_env.arm.capability_kernel import capable, cell, wrap
from dual_retrieval_env.arm.footprint import BOUND_SLACK

__all__ = ["arm_hits", "entry_clear", "fan", "grasp_hits", "hop_table", "yaw_dev"]

jit = numba.njit(cache=True)
#: Small functions are inlined into their callers (numba IR), so a corridor or grasp pays no calls.
inline = numba.njit(cache=True, inline="always")


@inline
def _trim(length, trim_p, trim_q):
    """Parameters (lo, hi) of a segment of ``length`` shortened by trim_p and trim_q at its
    ends; its middle point when the trims overlap."""
    a, b = trim_p / length, 1.0 - trim_q / length
    if a < b:
        return a, b
    mid = 0.5 * (a + b)
    return mid, mid


@inline
def _inside(x, y, half_x, half_y, hw, depth):
    return x - half_x >= -hw and x + half_x <= hw and y + half_y <= depth


@inline
def _off_walls(px, py, qx, qy, half, hw, depth):
    """A band of half-width ``half`` along p-q stays off the side and back walls (tested on
    the part of the segment inside the shelf, y >= 0)."""
    dx, dy = qx - px, qy - py
    norm = max(np.sqrt(dx * dx + dy * dy), 1e-12)
    half_x, half_y = half * abs(dy) / norm, half * abs(dx) / norm
    t0 = min(max(-py / (dy if abs(dy) > 1e-12 else 1e-12), 0.0), 1.0)
    cut_x, cut_y = px + t0 * dx, py + t0 * dy  # where the segment enters the shelf
    if py < 0 and not _inside(cut_x, cut_y, half_x, half_y, hw, depth):
        return False
    if py >= 0 and not _inside(px, py, half_x, half_y, hw, depth):
        return False
    if qy < 0:
        return _inside(cut_x, cut_y, half_x, half_y, hw, depth)
    return _inside(qx, qy, half_x, half_y, hw, depth)


@inline
def _box(along, across, start, end, half, rad):
    """A circle of radius ``rad`` meets the flat-ended band [start, end] x [-half, half]."""
    ex = max(max(start - along, along - end), 0.0)
    ey = max(across - half, 0.0)
    return ex * ex + ey * ey < rad * rad


@inline
def _capable(arm, grid, x, y, z, yaw, limits):
    """The arm's map's verdict on a pose at (x, y, z) (x in the world: the arm's base x is
    taken off) and ``yaw`` (deg); ``grid`` is (grid, its squares' votes), ``limits``
    (z tolerance, votes needed)."""
    return capable(grid[0], grid[1], arm[0], arm[1], arm[2], arm[3], x - arm[8], y, z, yaw, limits[0], limits[1])


@inline
def _segment(ends, skip_a, skip_b, load, objects, bands, hits):
    """One segment's sweep: fill ``hits`` (N,) with the present objects its bands meet
    (``skip_a``, ``skip_b``: its ends' objects, or -1); whether they stay off the walls.

    ``ends`` is (px, py, qx, qy); ``load`` (carried radius, grasp height, trim at p, trim
    at q); ``objects`` (positions, radii, heights, present); ``bands`` as :func:`arm_hits`'s.
    """
    px, py, qx, qy = ends
    carried_r, grasp_z, trim_p, trim_q = load
    positions, radii, heights, present = objects
    finger, hand, wrist, setback, drop = bands[0], bands[1], bands[2], bands[3], bands[4]
    tip_length, margin, hw, depth = bands[5], bands[6], bands[7], bands[8]
    dx, dy = qx - px, qy - py
    length = max(np.sqrt(dx * dx + dy * dy), 1e-12)
    lo, hi = _trim(length, trim_p, trim_q)
    wlo, whi = _trim(length, setback if trim_p > 0 else 0.0, setback if trim_q > 0 else 0.0)
    walls = _off_walls(px, py, qx, qy, carried_r + finger + margin, hw, depth) and _off_walls(
        px + lo * dx, py + lo * dy, px + hi * dx, py + hi * dy, hand + margin, hw, depth
    )
    ux, uy = dx / length, dy / length
    tip = tip_length if trim_q > 0 else 0.0
    start = -(tip_length if trim_p > 0 else 0.0)
    low = grasp_z - drop - margin
    for k in range(positions.shape[0]):
        hits[k] = False
        if not present[k] or k in (skip_a, skip_b):
            continue
        wx, wy = positions[k, 0] - px, positions[k, 1] - py
        along = wx * ux + wy * uy
        across = abs(wx * uy - wy * ux)
        tall = heights[k] >= low
        clearance = margin + radii[k]
        hits[k] = (
            _box(along, across, start, length + tip, carried_r + (finger if tall else 0.0), clearance)
            or (tall and _box(along, across, lo * length, hi * length, hand, clearance))
            or _box(along, across, wlo * length, whi * length, wrist, clearance)
        )
    return walls


@jit
def arm_hits(p, q, skip, carried_r, grasp_z, trim_p, trim_q, objects, bands, hits, walls):
    """Fill which present objects the arm touches sweeping each segment p[e]-q[e], and
    whether its bands stay off the walls (:func:`dual_retrieval_env.tgraph.corridor.arm_hits`).

    Args:
        p, q: (E, 2) segment ends.
        skip: (2, E) objects that are not obstacles of their segment (its ends; -1: none).
        carried_r, grasp_z, trim_p, trim_q: (E,) per segment (``arm_hits``'s arguments).
        objects: (positions (N, 2), radii, heights, present (N,)).
        bands: (9,) finger width, hand and wrist half-widths, wrist setback, wrist drop,
            finger tip, margin, the shelf's half-width and depth.
        hits, walls: (E, N) and (E,) bool outputs.
    """
    for e in range(p.shape[0]):
        ends, load = (p[e, 0], p[e, 1], q[e, 0], q[e, 1]), (carried_r[e], grasp_z[e], trim_p[e], trim_q[e])
        walls[e] = _segment(ends, skip[0, e], skip[1, e], load, objects, bands, hits[e])


@inline
def _touches(row, base, count, c, s, origin, bits, half, cylinder):
    """Some sample of a link (``count`` from ``base`` in store row ``row``), turned by
    (c, s) and moved to the grasp point, lies inside a cylinder (centre x, y, grown
    radius squared, top); ``bits`` are the stored float16 offsets' bits per axis."""
    ox, oy, oz = origin
    cx, cy, grow2, top = cylinder
    px, py, pz = bits
    for i in range(base, base + count):
        rx, ry = half[px[row, i]], half[py[row, i]]
        x, y, z = (c * rx - s * ry) + ox, (s * rx + c * ry) + oy, half[pz[row, i]] + oz
        ex, ey = x - cx, y - cy
        if ex * ex + ey * ey < grow2 and z < top:
            return True
    return False


@inline
def _past_wall(row, base, count, c, s, origin, bits, half, side):
    """Some sample of a link lies inside the shelf's depth and beyond a side wall."""
    ox, oy, _ = origin
    px, py, _ = bits
    for i in range(base, base + count):
        rx, ry = half[px[row, i]], half[py[row, i]]
        x, y = (c * rx - s * ry) + ox, (s * rx + c * ry) + oy
        if y > 0.0 and abs(x) > side:
            return True
    return False


@inline
def _grasp(own, x, y, z, yaw, arm, objects, half, margin, side, out):
    """One grasp's footprint: fill ``out`` (N,) with the objects the forearm touches holding
    the grasp of ``own`` at (x, y, z) along ``yaw`` (deg); every object when it reaches
    past a side wall, none when its cell has no posture.

    ``arm`` is :func:`dual_retrieval_env.tgraph.entry_fan.arm_inputs`'s tuple; ``objects``
    (positions, radii, heights, present).
    """
    dx_axis, y_axis, z_axis, yaw_axis, shape, store_row, bounds, bits, base_x = arm
    positions, radii, heights, present = objects
    for n in range(positions.shape[0]):
        out[n] = False
    flat, on_grid, t = cell(shape, dx_axis, y_axis, z_axis, yaw_axis, x - base_x, y, z, yaw)
    row = store_row[flat]
    if not on_grid or row < 0:
        return
    # The arm turned about the grasp point from the cell's yaw to the grasp's (numpy's deg2rad).
    turn = (yaw_axis[t] - wrap(yaw)) * (math.pi / 180.0)
    c, s = math.cos(turn), math.sin(turn)
    origin = (x, y, z)
    per_link = bits[0].shape[1] // bounds.shape[1]
    wall = False
    for link in range(bounds.shape[1]):
        bx, by = bounds[row, link, 0], bounds[row, link, 1]
        cx, cy = (c * bx - s * by) + origin[0], (s * bx + c * by) + origin[1]
        radius, low = bounds[row, link, 2] + BOUND_SLACK, bounds[row, link, 3] + z
        base = link * per_link
        if not wall and cy + radius > 0.0 and abs(cx) + radius > side:
            wall = _past_wall(row, base, per_link, c, s, origin, bits, half, side)
        for n in range(positions.shape[0]):
            if n == own or out[n]:
                continue
            grow, top = radii[n] + margin, heights[n] + margin
            ex, ey, reach = cx - positions[n, 0], cy - positions[n, 1], radius + grow
            if ex * ex + ey * ey < reach * reach and low < top:
                cylinder = (positions[n, 0], positions[n, 1], grow * grow, top)
                out[n] = _touches(row, base, per_link, c, s, origin, bits, half, cylinder)
    for n in range(positions.shape[0]):
        out[n] = (out[n] or wall) and present[n]


@jit
def grasp_hits(objs, z, yaw, arm, objects, half, margin, side, out):
    """Fill ``out[k]`` (N,): the objects the forearm touches grasping ``objs[k]`` at grasp
    height ``z[k]`` along ``yaw[k]`` (deg; :func:`dual_retrieval_env.tgraph.entry_fan.grasp_hits`)."""
    positions = objects[0]
    for k in range(objs.shape[0]):
        o = objs[k]
        _grasp(o, positions[o, 0], positions[o, 1], z[k], yaw[k], arm, objects, half, margin, side, out[k])


@jit
def fan(objs, grasp_z, directions, allowed, arms, approach, objects, half, bands, reach, out):
    """The entry fan into ``objs`` (:func:`dual_retrieval_env.tgraph.entry_fan.fan`): entry
    points, which robots can come in, corridor sweeps, and grasps where they are posed.

    Args:
        objs: (O,) the objects.
        grasp_z: (N,) every object's grasp height.
        directions: (3, F) cos, sin and degrees of each direction from +y.
        allowed: (R, O, F) the directions each robot's wrist limit allows.
        arms, approach: Per robot, :func:`~dual_retrieval_env.tgraph.entry_fan.arm_inputs`'s
            tuple and its map's approach grid with its squares' votes.
        objects: (positions, radii, heights, present).
        half: (65536,) the float64 value of every float16 bit pattern.
        bands: :func:`arm_hits`'s; ``reach``: (entry offset, finger reach, z tolerance,
            votes needed).
        out: (entries (O, F, 2), back (O, F), by_robot (R, O, F), walls (O, F),
            hits (O, F, N), held (R, O, F, N)), filled.
    """
    entries, back, by_robot, walls, hits, held = out
    positions, _, _, _ = objects
    offset, finger_reach, limits = reach[0], reach[1], (reach[2], reach[3])
    margin, side = bands[6], bands[7] - bands[6]
    for i in range(objs.shape[0]):
        o = objs[i]
        px, py, gz = positions[o, 0], positions[o, 1], grasp_z[o]
        for k in range(directions.shape[1]):
            b = (py + offset) / directions[0, k]
            ex, ey = px - b * directions[1, k], py - b * directions[0, k]
            back[i, k], entries[i, k, 0], entries[i, k, 1] = b, ex, ey
            usable = False
            for r in range(len(arms)):
                ok = allowed[r, i, k] and _capable(arms[r], approach[r], px, py, gz, directions[2, k], limits)
                by_robot[r, i, k] = ok
                usable |= ok
            walls[i, k] = False
            hits[i, k, :] = False
            for r in range(len(arms)):
                held[r, i, k, :] = False
            if not usable:
                continue
            load = (objects[1][o], gz, 0.0, finger_reach)
            walls[i, k] = _segment((ex, ey, px, py), o, -1, load, objects, bands, hits[i, k])
            if not walls[i, k]:
                continue
            for r in range(len(arms)):
                if by_robot[r, i, k]:
                    _grasp(o, px, py, gz, directions[2, k], arms[r], objects, half, margin, side, held[r, i, k])


@jit
def hop_table(positions, grasp_z, arm, pose, limits, out):
    """Fill ``out[u, v]`` (N, N): the hand can hold hop u -> v's yaw at u, half-way and at v
    (the pose grid at v's grasp height; :func:`dual_retrieval_env.tgraph.hops.hop_table`).

    ``arm``: :func:`~dual_retrieval_env.tgraph.entry_fan.arm_inputs`'s tuple; ``pose``: the
    map's pose grid and its squares' votes; ``limits``: (z tolerance, votes needed).
    """
    n = positions.shape[0]
    for u in range(n):
        for v in range(n):
            dx, dy = positions[v, 0] - positions[u, 0], positions[v, 1] - positions[u, 1]
            yaw = math.atan2(dx, dy) * (180.0 / math.pi)  # numpy's rad2deg
            ok = True
            for s in (0.0, 0.5, 1.0):
                x, y = positions[u, 0] + s * dx, positions[u, 1] + s * dy
                ok = ok and _capable(arm, pose, x, y, grasp_z[v], yaw, limits)
            out[u, v] = ok


@jit
def yaw_dev(vectors, angles, out):
    """Fill ``out[k, f]`` (K, F): the angle between direction ``angles[f]`` (rad from +y) and
    the bearing of ``vectors[k]``, wrapped to [0, pi] (as numpy's angle of a unit complex
    number: the arctangent of its sine and cosine; :func:`dual_retrieval_env.tgraph.corridor.yaw_dev`)."""
    for k in range(vectors.shape[0]):
        bearing = math.atan2(vectors[k, 0], vectors[k, 1])
        for f in range(angles.shape[0]):
            x = angles[f] - bearing
            out[k, f] = abs(math.atan2(math.sin(x), math.cos(x)))


@jit
def entry_clear(o, grasp_z, directions, allowed, arms, approach, objects, half, bands, reach, skip, out):
    """Fill ``out[r]``: robot r (unless ``skip[r]``) reaches ``o`` and can come in along some
    direction of the fan whose corridor, off the walls, and grasp touch nothing present
    (:func:`dual_retrieval_env.tgraph.entry_fan.clear_entries`): :func:`fan`'s verdict for one
    object, swept only as far as it takes. Arguments as :func:`fan`'s, ``allowed`` (R, F)."""
    positions, radii, _, _ = objects
    offset, finger_reach, limits = reach[0], reach[1], (reach[2], reach[3])
    margin, side = bands[6], bands[7] - bands[6]
    px, py, gz = positions[o, 0], positions[o, 1], grasp_z[o]
    hits, held = np.empty(positions.shape[0], np.bool_), np.empty(positions.shape[0], np.bool_)
    swept = np.zeros(directions.shape[1], np.int8)  # per direction: 0 not swept yet, 1 clear, 2 blocked
    for r in range(len(arms)):
        out[r] = False
        if skip[r]:
            continue
        yaws, t, within = arms[r][3], 0, False  # within reach: some yaw of the map approaches o
        while not within and t < yaws.shape[0]:
            within = _capable(arms[r], approach[r], px, py, gz, yaws[t], limits)
            t += 1
        k = 0
        while within and not out[r] and k < directions.shape[1]:
            if allowed[r, k] and _capable(arms[r], approach[r], px, py, gz, directions[2, k], limits):
                if swept[k] == 0:
                    b = (py + offset) / directions[0, k]
                    ends = (px - b * directions[1, k], py - b * directions[0, k], px, py)
                    off_walls = _segment(ends, o, -1, (radii[o], gz, 0.0, finger_reach), objects, bands, hits)
                    swept[k] = 1 if off_walls and not hits.any() else 2
                if swept[k] == 1:
                    _grasp(o, px, py, gz, directions[2, k], arms[r], objects, half, margin, side, held)
                    out[r] = not held.any()
            k += 1

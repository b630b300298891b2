"""The capability map's lookups as compiled loops (numba).

Why: a lookup in numpy (``tests/reference_tgraph.py`` keeps it, the reference) costs
some twenty small-array operations per call, and the T-graph asks thousands of
lookups per scene in many small calls (the entry fan, the reach of every object, the
hop tables, the footprint's cells, the sampler's target spots). These loops do the
same computation, element by element with the same float operations in the same
order, for a few nanoseconds per query: :meth:`~dual_retrieval_env.arm.capability.CapabilityMap.can_pose`
and its siblings call :func:`lookup`, :meth:`~dual_retrieval_env.arm.capability.CapabilityMap.cells`
calls :func:`cells`, and the T-graph's kernels call :func:`capable` and :func:`cell`
per query.

This module imports numba; :mod:`~dual_retrieval_env.arm.capability` imports it on
the first lookup. The compiled code is cached on disk (``__pycache__``).
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["capable", "cell", "cells", "height", "lookup", "nearest", "reachable", "wrap"]

jit = numba.njit(cache=True)
#: Small functions are inlined into their callers (numba IR), so a query pays no calls.
inline = numba.njit(cache=True, inline="always")


@inline
def wrap(yaw_deg):
    """An angle wrapped to [-180, 180) deg."""
    return (yaw_deg + 180.0) % 360.0 - 180.0


@inline
def nearest(axis, v):
    """Nearest-cell index of ``v`` along a uniform axis (clipped to it), and whether it lies on it."""
    i = int(np.rint((v - axis[0]) / (axis[1] - axis[0])))
    size = axis.shape[0]
    return min(max(i, 0), size - 1), 0 <= i < size


@inline
def height(zs, z, tolerance):
    """Index of the measured height nearest ``z`` (the first on ties), and whether ``z``
    lies within ``tolerance`` of the measured range."""
    k, best = 0, abs(z - zs[0])
    for m in range(1, zs.shape[0]):
        d = abs(z - zs[m])
        if d < best:
            k, best = m, d
    return k, z >= zs[0] - tolerance and z <= zs[-1] + tolerance


@inline
def _fraction(axis, v):
    """Fractional grid index of ``v``, rounded to 6 decimals (``np.round``'s operations)."""
    return np.rint(((v - axis[0]) / (axis[1] - axis[0])) * 1e6) / 1e6


@inline
def _vote(grid, majority, dx_axis, y_axis, dx, y, k, t, needed):
    """The four-cell majority around (dx, y) at height cell k and yaw cell t."""
    nx, ny = dx_axis.shape[0], y_axis.shape[0]
    fx, fy = _fraction(dx_axis, dx), _fraction(y_axis, y)
    x0, y0 = np.floor(fx), np.floor(fy)
    if fx == x0 or fy == y0:  # on a grid line: its cells repeat, so count them directly
        votes = 0
        for ix in (x0, np.ceil(fx)):
            for iy in (y0, np.ceil(fy)):
                if 0 <= ix < nx and 0 <= iy < ny and grid[int(ix), int(iy), k, t]:
                    votes += 1
        return votes >= needed
    if x0 < -1 or x0 > nx - 1 or y0 < -1 or y0 > ny - 1:
        return False
    return majority[int(x0) + 1, int(y0) + 1, k, t]


@inline
def capable(grid, majority, dx_axis, y_axis, z_axis, yaw_axis, dx, y, z, yaw, tolerance, needed):
    """One query's verdict: the four-cell majority around (dx, y) at the nearest height and
    yaw cell, False off the yaw grid or beyond the measured heights."""
    t, in_t = nearest(yaw_axis, wrap(yaw))
    k, in_z = height(z_axis, z, tolerance)
    return in_t and in_z and _vote(grid, majority, dx_axis, y_axis, dx, y, k, t, needed)


@jit
def lookup(grid, majority, dx_axis, y_axis, z_axis, yaw_axis, dx, y, z, yaw, tolerance, needed, out):
    """Fill ``out`` with the map's verdict on each query (1-D arrays of one length).

    Args:
        grid, majority: The (X, Y, Z, T) grid and its squares' votes (X + 1, Y + 1, Z, T).
        dx_axis, y_axis, z_axis, yaw_axis: The grid's axes.
        dx, y, z, yaw: The queries (base-relative x, shelf y, grasp z, yaw in deg).
        tolerance: How far beyond the measured heights a query may lie.
        needed: Votes of the four cells that make a majority.
    """
    for q in range(dx.shape[0]):
        out[q] = capable(
            grid, majority, dx_axis, y_axis, z_axis, yaw_axis, dx[q], y[q], z[q], yaw[q], tolerance, needed
        )


@jit
def reachable(grid, majority, dx_axis, y_axis, z_axis, yaw_axis, dx, y, z, tolerance, needed, out):
    """Fill ``out`` with whether some yaw of the grid's axis passes :func:`capable` at each
    query (1-D arrays of one length)."""
    for q in range(dx.shape[0]):
        ok, t = False, 0
        while not ok and t < yaw_axis.shape[0]:
            yaw = yaw_axis[t]
            ok = capable(grid, majority, dx_axis, y_axis, z_axis, yaw_axis, dx[q], y[q], z[q], yaw, tolerance, needed)
            t += 1
        out[q] = ok


@inline
def cell(shape, dx_axis, y_axis, z_axis, yaw_axis, dx, y, z, yaw):
    """One query's nearest cell (flat index into a grid of ``shape``, the height nearest
    ``z``), whether it lies on the x, y and yaw grid, and its yaw index."""
    i, in_x = nearest(dx_axis, dx)
    j, in_y = nearest(y_axis, y)
    t, in_t = nearest(yaw_axis, wrap(yaw))
    k, _ = height(z_axis, z, 0.0)
    return ((i * shape[1] + j) * shape[2] + k) * shape[3] + t, in_x and in_y and in_t, t


@jit
def cells(shape, dx_axis, y_axis, z_axis, yaw_axis, dx, y, z, yaw, flat, on_grid, yaw_cell):
    """Fill :func:`cell` of each query."""
    for q in range(dx.shape[0]):
        flat[q], on_grid[q], yaw_cell[q] = cell(shape, dx_axis, y_axis, z_axis, yaw_axis, dx[q], y[q], z[q], yaw[q])

"""The forearm's footprint at a grasp: a capability map's postures, posed once (pure numpy).

The corridor bands follow the hand and a straight wrist; the forearm, wrist and flange
behind it swing with the arm's posture, which the bands cannot know. The capability
map can: it stores the joint configuration it measured in each capable cell. Posing
surface samples of :data:`~dual_retrieval_env.arm.kinematics.FOOTPRINT_LINKS` in that
posture (:func:`~dual_retrieval_env.arm.kinematics.link_points`) gives the arm's shape
around the grasp point, and an arm holding a grasp nearby takes nearly the same shape,
shifted and turned to its yaw (:func:`arm_points`; the entry fan's grasp test is
:func:`dual_retrieval_env.tgraph.entry_fan.grasp_hits`).

Every capable cell of a map is posed once per map and process (:func:`store`: about
0.3 s and 14 MiB per map, float16, 0.25 mm steps at the arm's 0.6 m reach). Each
link's samples also get a bounding circle in the plane and their lowest point (the
store's ``bounds``), so that a test can skip the samples of a link that cannot reach
an object or a wall: the circle is exact up to float rounding, which ``BOUND_SLACK``
covers.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from dual_retrieval_env.arm import kinematics
from dual_retrieval_env.arm.capability import CapabilityMap

__all__ = ["BOUND_SLACK", "FLOAT16_VALUES", "LINKS", "POINTS", "Store", "Turned", "arm_points", "store", "turned"]

#: Links posed, and samples per link; a posture's P = LINKS * per-link samples.
LINKS = len(kinematics.FOOTPRINT_LINKS)
POINTS = LINKS * kinematics.POINTS_PER_LINK
#: Added to every bounding radius (m): turning and offsetting the samples in float64
#: moves them by about 1e-16 m against their circle, far less than this.
BOUND_SLACK = 1e-9
#: The float64 value of every float16 bit pattern: compiled code (numba has no float16)
#: reads the stored samples through it, as their bits.
FLOAT16_VALUES = np.arange(1 << 16, dtype=np.uint16).view(np.float16).astype(np.float64)


@dataclass(frozen=True)
class Store:
    """Every capable cell's samples: offsets from the cell's grid point at its own yaw."""

    row: np.ndarray  # (cells of the grid,) the cell's row below, -1 without a posture
    points: tuple[np.ndarray, np.ndarray, np.ndarray]  # (rows, P) float16 per axis
    bounds: np.ndarray  # (rows, LINKS, 4) per link: circle centre x, y, radius, lowest z


@lru_cache(maxsize=8)
def store(cmap: CapabilityMap) -> Store:
    """The posed samples of every capable cell of ``cmap`` (once per map; maps hash by identity)."""
    flat = np.flatnonzero(~np.isnan(cmap.q).any(axis=-1).ravel()) if cmap.q is not None else np.zeros(0, int)
    i, j, k, t = np.unravel_index(flat, cmap.pose.shape)
    base = np.array([0.0, cmap.key.base_y, cmap.key.base_z])
    pts = tuple(np.empty((len(flat), POINTS), np.float16) for _ in range(3))
    bounds = np.empty((len(flat), LINKS, 4))
    for s in range(0, len(flat), 512):  # in chunks: the float64 intermediates stay small
        c = slice(s, s + 512)
        posed = kinematics.link_points(cmap.q[i[c], j[c], k[c], t[c]].astype(float))
        posed = posed @ kinematics.BASE_ROTATION.T + base
        rel = posed - np.stack([cmap.dx[i[c]], cmap.y[j[c]], cmap.z[k[c]]], axis=-1)[:, None, :]
        for a in range(3):
            pts[a][c] = rel[..., a]
        # The bounds of the stored (rounded) samples, per link.
        x, y, z = (a[c].astype(float).reshape(-1, LINKS, kinematics.POINTS_PER_LINK) for a in pts)
        cx, cy = (x.min(axis=2) + x.max(axis=2)) / 2, (y.min(axis=2) + y.max(axis=2)) / 2
        radius = np.sqrt(((x - cx[..., None]) ** 2 + (y - cy[..., None]) ** 2).max(axis=2))
        bounds[c] = np.stack([cx, cy, radius, z.min(axis=2)], axis=-1)
    row = np.full(cmap.pose.size, -1)
    row[flat] = np.arange(len(flat))
    return Store(row, pts, bounds)


@dataclass(frozen=True)
class Turned:
    """K grasp queries' footprints: which have a posture, their rows and their turns.

    The samples themselves are posed on demand (:meth:`axes`), for the grasps and
    links a caller needs.

    Attributes:
        ok: (K,) the query's nearest cell is on the grid and has a posture.
        grasps: (G,) indices of the ``ok`` queries; ``rows``, ``cos``, ``sin`` follow them.
        rows: (G,) their rows in the map's store.
        cos, sin: (G,) the turn about the grasp point from the cell's yaw to the query's.
    """

    ok: np.ndarray
    grasps: np.ndarray
    rows: np.ndarray
    cos: np.ndarray
    sin: np.ndarray
    store: Store

    def axes(self, g: np.ndarray | slice = slice(None), origin=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(len(g), P) per axis: every sample of grasps ``g`` (indices into ``grasps``).

        Args:
            g: Which of the ``ok`` grasps (all by default).
            origin: (3, len(g)) added to the offsets, e.g. the grasp points: the
                samples in world coordinates.
        """
        return self._posed(tuple(a[self.rows[g]] for a in self.store.points), g, origin)

    def _posed(self, rel: tuple, g, origin) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Stored offsets ``rel`` of grasps ``g`` turned to their yaws (plus ``origin``)."""
        rx, ry, rz = (a.astype(float) for a in rel)
        c, s = self.cos[g][:, None], self.sin[g][:, None]
        out = [c * rx - s * ry, s * rx + c * ry, rz]
        if origin is not None:
            for a, o in zip(out, origin):
                a += np.asarray(o, dtype=float)[:, None]
        return out[0], out[1], out[2]


def turned(cmap: CapabilityMap, dx, y, z, yaw_deg) -> Turned:
    """The footprints of K grasps (1-D base-relative x, shelf y, grasp z, yaw in deg from +y)."""
    dx, y, z, yaw_deg = (np.asarray(a, dtype=float) for a in (dx, y, z, yaw_deg))
    samples = store(cmap)
    if cmap.q is None:
        empty = np.zeros(0, dtype=int)
        return Turned(np.zeros(len(dx), dtype=bool), empty, empty, np.zeros(0), np.zeros(0), samples)
    cell, on_grid, yaw_cell = cmap.cells(dx, y, z, yaw_deg)
    rows = samples.row[cell]
    ok = on_grid & (rows >= 0)  # a row: the cell has a posture
    grasps = np.flatnonzero(ok)
    # Turn the arm about the grasp point from the cell's yaw to the grasp's: a 5 deg
    # snap moves a forearm 0.2 m behind the hand by 2 cm.
    wrapped = (yaw_deg[grasps] + 180.0) % 360.0 - 180.0
    turn = np.deg2rad(cmap.yaw[yaw_cell[grasps]] - wrapped)  # counter-clockwise: yaw turns clockwise from +y
    return Turned(ok, grasps, rows[grasps], np.cos(turn), np.sin(turn), samples)


def arm_points(cmap: CapabilityMap, dx, y, z, yaw_deg) -> np.ndarray:
    """(..., P, 3) the forearm and wrist while the hand holds a grasp, from the grasp point.

    Surface samples of :data:`~dual_retrieval_env.arm.kinematics.FOOTPRINT_LINKS` in the
    measured posture of the nearest cell (the one :meth:`CapabilityMap.seed` gives the
    motion layer's IK), as offsets in world axes from that cell's grasp point, turned
    to the grasp's yaw. NaN where the cell is off the grid or has no posture (or the
    map stores none).
    """
    dx, y, z, yaw = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (dx, y, z, yaw_deg)))
    fp = turned(cmap, dx.ravel(), y.ravel(), z.ravel(), yaw.ravel())
    out = np.full((dx.size, POINTS, 3), np.nan)
    out[fp.grasps] = np.stack(fp.axes(), axis=-1)
    return out.reshape(dx.shape + (POINTS, 3))

"""Where an arm can really make a side grasp: the capability map (pure lookup).

The T-graph needs to know, for a robot, a grasp point (x, y, z) and an approach
yaw, whether the Panda can hold its hand there, horizontal and pointing along that
yaw, and whether it can bring the hand in along that straight line from outside the
opening (and carry the object back out the same way). Hand-set limits (a reach band,
a fixed yaw limit) got this wrong in both directions, so the answer is measured with
the motion layer (:mod:`dual_retrieval_env.calibration.capability_maps`: multi-seed null-space
IK, joint limits, collision against the empty shelf and the arm itself) and kept as
a small grid, shipped for the default layout (see :func:`for_mount` for others).

Frame: the map is relative to the base in x (an empty shelf's floor is the same
under every base x, so one map serves every base x; it spans base-relative x from
-1 to 1 m, so an arm on either side uses it as is); y and z are shelf coordinates (the floor's front edge at y = 0
matters to the forearm). Side walls are left to the corridor surrogate
(:mod:`dual_retrieval_env.tgraph.corridor`), which tests the hand bands against them; the
map is measured in a shelf wide enough that they never touch the arm.

Two grids per height and yaw:

* ``pose[x, y, z, yaw]``: the hand can hold the grasp pose (IK within limits, arm
  collision-free against the empty shelf and itself);
* ``approach[x, y, z, yaw]``: ``pose`` holds at every point of the straight line
  from the grasp point back to ``ENTRY_Y`` in front of the opening, at that yaw.

A lookup takes the nearest measured height and yaw cell, and in x-y a majority vote
of the four grid cells around the point (at least ``MAJORITY`` of them capable; cells
beyond the grid vote no): capability is measured at cell centres, and a point between
them belongs as much to one as to another. Heights more than ``Z_TOLERANCE`` beyond
the measured ones are not capable. The rule was chosen against the motion layer
(precision and recall of the T-graph, ``python benchmarks/validate_tgraph.py``, see
``docs/calibration.md``): the nearest cell alone, and both heights around the grasp height, each
blocked pairs the arm could pick. The lookups are compiled loops
(:mod:`~dual_retrieval_env.arm.capability_kernel`), which the T-graph's own kernels call
per query too.

What a map depends on: :class:`MountKey` names a measured map (the base's distance
from the opening and height, the shelf, the outer side), and :class:`LayoutKey` one
arm of a layout, whose map also leaves out the poses that would touch another arm at
standby. Both name the files the maps and masks are stored in.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field, replace
from functools import cache, lru_cache
from pathlib import Path

import numpy as np

from dual_retrieval_env.world.scene import outer_side

__all__ = [
    "BASE_Z",
    "DATA_DIR",
    "DEFAULT_DX",
    "DEFAULT_Y",
    "DEFAULT_YAW",
    "DEFAULT_Z",
    "ENTRY_Y",
    "GRID_STEP",
    "MAJORITY",
    "VERSION",
    "YAW_STEP",
    "Z_TOLERANCE",
    "CapabilityMap",
    "LayoutKey",
    "MountKey",
    "approach_from_pose",
    "cache_dir",
    "for_bases",
    "for_layout",
    "for_mount",
    "for_robot",
    "layout_key",
    "mount",
    "register",
]

#: Format version of the map; bump it when the measurement changes.
VERSION = 2
#: Default height of the arms' bases (m, the shelf floor is z = 0): their stands' tops.
#: Chosen by ``python benchmarks/layout_study.py`` (see :mod:`dual_retrieval_env.calibration.layout`).
BASE_Z = -0.40


@dataclass(frozen=True)
class MountKey:
    """What a map depends on: the base's distance from the opening and height, the shelf, the side.

    Attributes:
        base_y: Base y (m, the opening is y = 0).
        base_z: Base height (m, the shelf floor is z = 0).
        depth: Shelf depth (m); the back wall bounds the measured grid.
        height: Shelf height (m); the ceiling can meet the elbow.
        side: The arm's outer side (-1: -x, +1: +x), where its place-slot pedestals
            stand (:func:`dual_retrieval_env.world.scene.outer_side`). The elbow swings out
            over them when the hand reaches across to the other side, so a map
            measured for one side is wrong for the other: the two arms of the default
            layout have one map each.
    """

    base_y: float
    base_z: float
    depth: float
    height: float
    side: float = -1.0

    def __post_init__(self) -> None:
        if self.side not in (-1.0, 1.0):
            raise ValueError(f"MountKey.side must be -1 or +1, got {self.side!r}")

    def other_side(self) -> MountKey:
        """The same mount on the other side (the mirror image's key)."""
        return replace(self, side=-self.side)

    def digest(self) -> str:
        """A short stable hash naming the map's file."""
        text = json.dumps({"v": VERSION, **{k: round(v, 4) for k, v in self.__dict__.items()}}, sort_keys=True)
        return hashlib.sha1(text.encode()).hexdigest()[:12]

    def filename(self) -> str:
        """File name of the map for this mount."""
        return f"capability-{self.digest()}.npz"


def mount(scene, robot: int, base_z: float | None = None) -> MountKey:
    """The mount of a scene's robot (its base y, the base height, the shelf's size, its side)."""
    z = BASE_Z if base_z is None else base_z
    shelf = scene.shelf
    return MountKey(float(scene.robots[robot][1]), z, float(shelf.depth), float(shelf.height), outer_side(scene, robot))


@dataclass(frozen=True)
class LayoutKey:
    """One arm in a layout: its mount, its base x and where the other arms stand.

    The other arms wait at standby while this one picks, so a pose that would touch
    one of them is not capable in this layout (:func:`for_layout`).
    """

    mount: MountKey
    base_x: float
    others: tuple[tuple[float, float], ...]

    def filename(self) -> str:
        """File name of the layout's clearance mask."""
        text = json.dumps(
            {
                "m": self.mount.digest(),
                "x": round(self.base_x, 4),
                "o": [[round(a, 4), round(b, 4)] for a, b in self.others],
            }
        )
        return f"clearance-{hashlib.sha1(text.encode()).hexdigest()[:12]}.npz"


def layout_key(scene, robot: int) -> LayoutKey:
    """The :class:`LayoutKey` of a scene's robot."""
    others = tuple((float(x), float(y)) for r, (x, y) in enumerate(scene.robots) if r != robot)
    return LayoutKey(mount(scene, robot), float(scene.robots[robot][0]), others)


#: The approach line starts this far in front of the opening (m, y < 0): a grid row,
#: with the fingertips (7 mm past the grasp point) just outside the shelf.
ENTRY_Y = -0.025
#: Grid spacing in x and y (m) and in yaw (deg) of a measured map.
GRID_STEP = 0.05
YAW_STEP = 10.0
#: Measured grid: base-relative x, shelf y, grasp heights above the floor, yaws (deg
#: from +y, positive towards +x).
DEFAULT_DX = tuple(np.round(np.arange(-1.0, 1.0 + 1e-9, GRID_STEP), 3))
DEFAULT_Y = tuple(np.round(np.arange(-0.075, 0.5 + 1e-9, GRID_STEP), 3))
DEFAULT_Z = (0.13, 0.155, 0.19, 0.225, 0.26)
#: A grasp height farther than this from every measured one is not capable: the map
#: says nothing about it (objects 0.155-0.285 m tall are covered).
Z_TOLERANCE = 0.02
#: Of the four x-y cells around a point, this many must be capable (module docs).
MAJORITY = 2
DEFAULT_YAW = tuple(np.arange(-80.0, 80.0 + 1e-9, YAW_STEP))
#: Where the shipped maps and masks live.
DATA_DIR = Path(__file__).parents[1] / "data"


def cache_dir() -> Path:
    """Directory of maps and masks measured by the user (``$DUAL_RETRIEVAL_CACHE`` or ~/.cache)."""
    return Path(os.environ.get("DUAL_RETRIEVAL_CACHE", Path.home() / ".cache" / "dual-retrieval-env"))


@dataclass(frozen=True, eq=False)
class CapabilityMap:
    """Measured side-grasp capability of one arm mount (module docs).

    Attributes:
        key: The mount it was measured for.
        dx, y, z, yaw: Grid axes (m, m, m, deg).
        pose: (X, Y, Z, T) bool, the hand can hold the pose.
        approach: (X, Y, Z, T) bool, and come in along the straight line.
        q: (X, Y, Z, T, 7) float32, the joint configuration found for each capable
            cell (NaN elsewhere), or None: the motion layer seeds its IK with it, so
            both take the same arm posture.
    """

    key: MountKey
    dx: np.ndarray
    y: np.ndarray
    z: np.ndarray
    yaw: np.ndarray
    pose: np.ndarray
    approach: np.ndarray
    q: np.ndarray | None = None
    _lookups: dict = field(default_factory=dict, init=False, repr=False)  # the kernels' inputs, made once

    def seed(self, dx: float, y: float, z: float, yaw_deg: float) -> np.ndarray | None:
        """The measured configuration of the nearest cell (nearest height), or None."""
        if self.q is None:
            return None
        cell, on_grid, _ = self.cells(dx, y, z, yaw_deg)
        if not on_grid:
            return None
        q = self.q[np.unravel_index(int(cell), self.pose.shape)]
        return None if np.isnan(q).any() else q.astype(float)

    def cells(self, dx, y, z, yaw_deg) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The nearest cell of each query (the height nearest ``z``), as the flat index
        into the grids; whether it lies on the x, y and yaw grid; its yaw index."""
        dx, y, z, yaw = _queries(dx, y, z, yaw_deg)
        flat, yaw_cell = np.empty(dx.shape, dtype=np.int64), np.empty(dx.shape, dtype=np.int64)
        on_grid = np.empty(dx.shape, dtype=bool)
        queries = (dx.ravel(), y.ravel(), z.ravel(), yaw.ravel())
        outputs = (flat.reshape(-1), on_grid.reshape(-1), yaw_cell.reshape(-1))
        _kernel().cells(self.kernel_shape(), *self.kernel_axes(), *queries, *outputs)
        return tuple(a[()] if a.ndim == 0 else a for a in (flat, on_grid, yaw_cell))

    def kernel_axes(self) -> tuple[np.ndarray, ...]:
        """The grid's axes (dx, y, z, yaw) as the compiled lookups take them: contiguous floats."""
        if "axes" not in self._lookups:
            axes = (self.dx, self.y, self.z, self.yaw)
            self._lookups["axes"] = tuple(np.ascontiguousarray(a, dtype=float) for a in axes)
        return self._lookups["axes"]

    def kernel_shape(self) -> np.ndarray:
        """(4,) int64: the grids' shape, as the compiled lookups take it."""
        if "shape" not in self._lookups:
            self._lookups["shape"] = np.array(self.pose.shape, dtype=np.int64)
        return self._lookups["shape"]

    def kernel_grid(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """Grid ``name`` as the compiled lookups take it (contiguous) and its (X + 1, Y + 1, Z, T)
        squares' votes: the four corners of square (a, b), a - 1 and a along x, b - 1 and b
        along y, reach ``MAJORITY`` (corners off the grid vote no). Computed once per grid."""
        if name not in self._lookups:
            grid = np.ascontiguousarray(getattr(self, name))
            pad = np.zeros((grid.shape[0] + 2, grid.shape[1] + 2) + grid.shape[2:], dtype=np.int8)
            pad[1:-1, 1:-1] = grid
            votes = pad[:-1, :-1] + pad[:-1, 1:] + pad[1:, :-1] + pad[1:, 1:]
            self._lookups[name] = (grid, votes >= MAJORITY)
        return self._lookups[name]

    def _lookup(self, name: str, dx, y, z, yaw_deg) -> np.ndarray:
        """Majority of the four cells around (dx, y) of grid ``name``, at the nearest height and yaw cell.

        A point strictly inside a grid square reads its square's vote, counted once per
        grid (:meth:`kernel_grid`); a point on a grid line (up to a rounding of its grid
        coordinates to 6 decimals) repeats its cells, so it is counted from them
        directly. Compiled (:func:`~dual_retrieval_env.arm.capability_kernel.lookup`).
        """
        dx, y, z, yaw = _queries(dx, y, z, yaw_deg)
        out = np.empty(dx.shape, dtype=bool)
        queries = (dx.ravel(), y.ravel(), z.ravel(), yaw.ravel())
        _kernel().lookup(*self.kernel_grid(name), *self.kernel_axes(), *queries, Z_TOLERANCE, MAJORITY, out.reshape(-1))
        return out[()] if out.ndim == 0 else out

    def can_pose(self, dx, y, z, yaw_deg) -> np.ndarray:
        """Bool array: the hand can hold a grasp pose at base-relative (dx, y, z) and yaw."""
        return self._lookup("pose", dx, y, z, yaw_deg)

    def can_approach(self, dx, y, z, yaw_deg) -> np.ndarray:
        """Bool array: as :meth:`can_pose`, and the hand comes in straight along the yaw."""
        return self._lookup("approach", dx, y, z, yaw_deg)

    def reachable(self, dx, y, z) -> np.ndarray:
        """Bool array: some yaw of the grid approaches (dx, y, z) (:meth:`can_approach`)."""
        dx, y, z = _queries(dx, y, z)
        out = np.empty(dx.shape, dtype=bool)
        queries = (dx.ravel(), y.ravel(), z.ravel())
        grid = self.kernel_grid("approach")
        _kernel().reachable(*grid, *self.kernel_axes(), *queries, Z_TOLERANCE, MAJORITY, out.reshape(-1))
        return out[()] if out.ndim == 0 else out

    def mirrored(self) -> CapabilityMap:
        """The map of the other side, mirrored from this one (x -> -x, yaw -> -yaw).

        An approximation for a side nobody measured: the shelf and the slot
        pedestals mirror exactly, the Panda's links nearly. Postures are dropped
        (mirroring a joint configuration is not a sign flip of the odd joints alone:
        the hand sits 45 deg off the flange), so the motion layer seeds its IK as
        without a map. Needs grids symmetric in x and yaw, as the default ones are.
        """
        if not (np.allclose(self.dx, -self.dx[::-1]) and np.allclose(self.yaw, -self.yaw[::-1])):
            raise ValueError("only a map with grids symmetric in x and yaw can be mirrored")
        flip = (slice(None, None, -1), slice(None), slice(None), slice(None, None, -1))
        return CapabilityMap(
            self.key.other_side(), self.dx, self.y, self.z, self.yaw, self.pose[flip], self.approach[flip]
        )

    def save(self, path: str | Path) -> None:
        """Write the map as a compressed ``.npz``."""
        extra = {} if self.q is None else {"q": self.q}
        np.savez_compressed(
            path,
            key=np.array(json.dumps(self.key.__dict__)),
            dx=self.dx,
            y=self.y,
            z=self.z,
            yaw=self.yaw,
            pose=self.pose,
            approach=self.approach,
            **extra,
        )

    @classmethod
    def load(cls, path: str | Path) -> CapabilityMap:
        """Read a map written by :meth:`save`."""
        with np.load(path) as f:
            key = MountKey(**json.loads(str(f["key"])))
            q = f["q"] if "q" in f.files else None
            return cls(key, f["dx"], f["y"], f["z"], f["yaw"], f["pose"], f["approach"], q)


def _queries(*values) -> tuple[np.ndarray, ...]:
    """Lookup queries as float arrays of one (broadcast) shape."""
    arrays = [np.asarray(v, dtype=float) for v in values]
    shape = np.broadcast(*arrays).shape
    out = []
    for a in arrays:
        if a.shape != shape:
            full = np.empty(shape)
            full[...] = a
            a = full
        out.append(a)
    return tuple(out)


@cache
def _kernel():
    """The compiled lookups, imported on first use (numba takes about 0.5 s to load)."""
    from dual_retrieval_env.arm import capability_kernel

    return capability_kernel


def approach_from_pose(pose: np.ndarray, dx: np.ndarray, y: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """``approach`` from ``pose``: every point of the line back to ``ENTRY_Y`` holds.

    The line from a grasp point along ``-yaw`` is sampled at half the grid step and
    each sample takes its nearest cell; a sample beyond the grid in x fails.
    """
    out = np.zeros_like(pose)
    step = (dx[1] - dx[0]) / 2
    for t, a in enumerate(np.deg2rad(yaw)):
        d = np.array([np.sin(a), np.cos(a)])
        for j, y0 in enumerate(y):
            if y0 < 0:
                out[:, j, :, t] = pose[:, j, :, t]
                continue
            s = np.arange(0.0, (y0 - ENTRY_Y) / max(d[1], 1e-6) + 1e-9, step)
            sx, sy = -s * d[0], y0 - s * d[1]
            jj = np.clip(np.rint((sy - y[0]) / (y[1] - y[0])).astype(int), 0, len(y) - 1)
            for i, x0 in enumerate(dx):
                ii = np.rint((x0 + sx - dx[0]) / (dx[1] - dx[0])).astype(int)
                if ii.min() < 0 or ii.max() >= len(dx):
                    continue
                out[i, j, :, t] = pose[ii, jj, :, t].all(axis=0)
    return out


_REGISTERED: dict[MountKey, CapabilityMap] = {}


def register(cmap: CapabilityMap) -> None:
    """Use ``cmap`` for its mount from now on in this process (e.g. a study's maps)."""
    _REGISTERED[cmap.key] = cmap
    for_mount.cache_clear()
    for_bases.cache_clear()


@lru_cache(maxsize=16)
def for_mount(key: MountKey) -> CapabilityMap:
    """The map of a mount: registered, shipped or cached for it, else a shipped one moved.

    A mount with only the other side's map registered gets it mirrored
    (:meth:`CapabilityMap.mirrored`). Any other mount without its own map borrows a
    shipped map whose base height matches, of its own side if there is one (else
    mirrored), shifted in y to this base: exact but for where
    the shelf floor's front edge and the back wall and ceiling stand relative to the
    base. Measure an exact one with
    :func:`dual_retrieval_env.calibration.capability_maps.build_map` (``python -m
    dual_retrieval_env.calibration.capability_maps`` prints how long the default's took) and save
    it to :func:`cache_dir` under ``key.filename()``.
    """
    if key in _REGISTERED:
        return _REGISTERED[key]
    for folder in (DATA_DIR, cache_dir()):
        path = folder / key.filename()
        if path.exists():
            return CapabilityMap.load(path)
    other = key.other_side()
    if other in _REGISTERED:  # e.g. a study measured one side only
        return _REGISTERED[other].mirrored()
    maps = [CapabilityMap.load(p) for p in sorted(DATA_DIR.glob("capability-*.npz"))]
    maps = [m for m in maps if abs(m.key.base_z - key.base_z) < 1e-9] or maps
    if not maps:
        raise ValueError(f"no capability map for {key}: run python -m dual_retrieval_env.calibration.capability_maps")
    m = next((m for m in maps if m.key.side == key.side), None) or maps[0].mirrored()
    shift = key.base_y - m.key.base_y
    return CapabilityMap(key, m.dx, m.y + shift, m.z, m.yaw, m.pose, m.approach, m.q)


@lru_cache(maxsize=32)
def for_layout(key: LayoutKey) -> CapabilityMap:
    """The mount's map without the cells where the arm would touch another arm at standby.

    The mask is shipped for the default layout and read from :func:`cache_dir` for
    others; a layout without one is returned unmasked (the motion layer still checks
    the other arm, so such a pose fails in motion and is replanned). Measure it with
    :func:`~dual_retrieval_env.calibration.capability_maps.measure_clearance` (seconds). A map
    that stores no configurations (the layout study's single-height maps) is
    returned unmasked too.
    """
    base = for_mount(key.mount)
    if not key.others or base.q is None:  # one arm, or a study map without postures
        return base
    mask = None
    for folder in (DATA_DIR, cache_dir()):
        path = folder / key.filename()
        if path.exists():
            with np.load(path) as f:
                mask = f["clear"]
            break
    if mask is None:
        return base  # not measured for this layout: see calibration.capability_maps.measure_clearance
    pose = base.pose & mask
    return CapabilityMap(
        base.key, base.dx, base.y, base.z, base.yaw, pose, approach_from_pose(pose, base.dx, base.y, base.yaw), base.q
    )


def for_robot(scene, robot: int) -> CapabilityMap:
    """The capability map of a scene's robot in its layout (see :func:`for_layout`)."""
    return for_bases(scene.shelf, scene.robots, robot)


@lru_cache(maxsize=64)
def for_bases(shelf, robots: tuple[tuple[float, float], ...], robot: int) -> CapabilityMap:
    """:func:`for_robot` of any scene with this shelf and these robot bases (cached by them:
    the T-graph and the sampler ask for the map of every scene they sweep)."""
    return for_layout(layout_key(_Layout(shelf, robots), robot))


@dataclass(frozen=True)
class _Layout:
    """What :func:`layout_key` reads of a scene."""

    shelf: object
    robots: tuple[tuple[float, float], ...]

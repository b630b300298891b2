"""The world model of one retrieval instance: shelf, robots, objects, target.

A :class:`Scene` is immutable and hashable, so planners can keep it as a snapshot
and cache derived data (the T-graph) on it. Frames follow ``docs/design.md``: z up, the
shelf opening lies along x at y = 0 and y points into the shelf; the interior spans
x in [-width/2, width/2] and y in [0, depth].
"""

from __future__ import annotations

import json
import math
import operator
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field, fields
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from dual_retrieval_env.world.checks import json_get as _get
from dual_retrieval_env.world.checks import json_integer as _integer
from dual_retrieval_env.world.checks import json_mapping as _mapping
from dual_retrieval_env.world.checks import json_number as _number
from dual_retrieval_env.world.checks import json_sequence as _sequence
from dual_retrieval_env.world.pairs import Pair

#: Default robot bases (x, y) in front of the opening, robot 0 on the left: chosen by
#: ``python benchmarks/layout_study.py`` (the most shelf floor both arms can pick).
DEFAULT_ROBOTS: tuple[tuple[float, float], ...] = ((-0.30, -0.30), (0.30, -0.30))
DEFAULT_RADIUS_RANGE = (0.025, 0.040)
DEFAULT_HEIGHT_RANGE = (0.18, 0.25)
#: Minimum free gap between two sampled cylinders (m): room for a finger beside
#: each (finger.obj is 0.021 m thick, plus the 5 mm margin), so every object can
#: be grasped from some side.
DEFAULT_MIN_GAP = 0.03
#: Minimum gap between a sampled cylinder and a wall (m).
DEFAULT_WALL_GAP = 0.01
#: Instances :meth:`Scene.sample` draws before it gives up (the env's resets use it).
DEFAULT_MAX_ATTEMPTS = 200


#: Smallest distance between two robot bases (m): two Panda bases (link0 is about
#: 0.23 m across) and their arms at standby need this much room.
MIN_BASE_SEPARATION = 0.30


#: Cached views of a scene that depend on its objects alone: a derived state shares them.
_GEOMETRY_VIEWS = ("positions", "radii", "heights")
#: What a scene's states share with it: the geometry views and the objects' hash.
_SHARED = (*_GEOMETRY_VIEWS, "_objects_hash")


class _Hashed:
    """A stand-in with a given hash (a tuple's hash combines its items' hashes alone)."""

    __slots__ = ("value",)

    def __init__(self, value: int) -> None:
        self.value = value

    def __hash__(self) -> int:
        return self.value


def _plain_objects(objects: Any, hw: float, depth: float, height: float) -> np.ndarray | None:
    """The (N, 4) array of x, y, radius, height if every object is a finite float cylinder
    inside the shelf with no physics fields; else None.

    The common case checked in one numpy pass; anything else goes to
    :func:`_check_objects`, which finds what is wrong and names it.
    """
    try:
        values = [(o.x, o.y, o.radius, o.height) for o in objects]
        if not all(type(v) is float for row in values for v in row):
            return None
        if any(o.mass is not None or o.friction is not None for o in objects):
            return None
    except AttributeError:
        return None
    a = np.array(values, dtype=float)
    return a if _cylinders_ok(a, hw, depth, height) else None


def _cylinders_ok(a: np.ndarray, hw: float, depth: float, height: float) -> np.ndarray:
    """(...,) bool: whether every row of (..., N, 4) x, y, radius, height is a finite
    cylinder standing inside the shelf."""
    x, y, r, h = np.moveaxis(a, -1, 0)
    inside = (x - r >= -hw) & (x + r <= hw) & (y - r >= 0) & (y + r <= depth)
    return np.isfinite(a).all(axis=(-2, -1)) & ((r > 0) & (h > 0) & (h <= height) & inside).all(axis=-1)


def _overlaps(pos: np.ndarray, rad: np.ndarray, gone: list[int]) -> np.ndarray:
    """(..., N, N) bool: which pairs of the (..., N, 2) cylinders of radii (..., N)
    overlap, the ``gone`` ones aside (the diagonal is False)."""
    d = np.linalg.norm(pos[..., :, None, :] - pos[..., None, :, :], axis=-1)
    d[..., gone, :] = np.inf
    d[..., :, gone] = np.inf
    overlap = d < (rad[..., :, None] + rad[..., None, :]) - 1e-9
    diagonal = np.arange(pos.shape[-2])
    overlap[..., diagonal, diagonal] = False
    return overlap


def valid_scenes(shelf: Shelf, robots: Any, objects: np.ndarray, target: np.ndarray) -> np.ndarray:
    """(K,) bool: which of K scenes (every object present, no failed pair) ``Scene(...)``
    accepts, all checked at once.

    Args:
        shelf, robots: The scenes' layout.
        objects: (K, N, 4) x, y, radius, height of each plain cylinder.
        target: (K,) the targets' indices.
    """
    try:
        check_layout(shelf, robots)
    except ValueError:
        return np.zeros(len(objects), dtype=bool)
    ok = _cylinders_ok(objects, shelf.width / 2, shelf.depth, shelf.height) & (target >= 0)
    ok &= target < objects.shape[1]
    for start in range(0, len(objects), 1024):  # in chunks: (1024, N, N) distances at most
        rows = objects[start : start + 1024]
        ok[start : start + 1024] &= ~_overlaps(rows[..., :2], rows[..., 2], []).any(axis=(-2, -1))
    return ok


def _check_objects(objects: Any, hw: float, depth: float, height: float) -> None:
    """Check each object's fields; raise ValueError naming the first offending one."""
    for i, o in enumerate(objects):
        x, y = _number(o.x, f"objects[{i}].x"), _number(o.y, f"objects[{i}].y")
        r, h = _number(o.radius, f"objects[{i}].radius"), _number(o.height, f"objects[{i}].height")
        if r <= 0:
            raise ValueError(f"objects[{i}].radius must be positive, got {r}")
        if h <= 0:
            raise ValueError(f"objects[{i}].height must be positive, got {h}")
        if h > height:
            raise ValueError(f"objects[{i}].height {h} exceeds shelf.height {height}")
        for k in ("mass", "friction"):  # physics mode: a cylinder needs mass, and friction to be held
            if (v := getattr(o, k)) is not None and not _number(v, f"objects[{i}].{k}") > 0:
                raise ValueError(f"objects[{i}].{k} must be positive, got {v}")
        if x - r < -hw or x + r > hw or y - r < 0 or y + r > depth:
            raise ValueError(f"objects[{i}] at ({x}, {y}) with radius {r} lies outside the shelf")


def check_layout(shelf: Any, robots: Any) -> None:
    """Check a shelf's dimensions and the robot bases in front of it; raise ValueError naming
    the offending field (what :func:`check_scene` checks before the objects)."""
    for k in ("width", "depth", "height"):
        v = _number(getattr(shelf, k), f"shelf.{k}")
        if v <= 0:
            raise ValueError(f"shelf.{k} must be positive, got {v}")
    if len(robots) == 0:
        raise ValueError("robots must not be empty")
    for i, r in enumerate(robots):
        if len(r) != 2:
            raise ValueError(f"robots[{i}] must be an (x, y) pair")
        x, y = _number(r[0], f"robots[{i}].x"), _number(r[1], f"robots[{i}].y")
        if y >= 0 and abs(x) <= shelf.width / 2:
            raise ValueError(f"robots[{i}] stands inside the shelf (y={y} must be < 0)")
        for k in range(i):
            gap = math.dist(robots[k], r)
            if gap < MIN_BASE_SEPARATION:
                raise ValueError(
                    f"robots[{i}] stands {gap:.3f} m from robots[{k}]; bases need at least {MIN_BASE_SEPARATION} m"
                )


def check_scene(s: Any) -> None:
    """Check a :class:`~dual_retrieval_env.world.scene.Scene`'s invariants (its shelf already a
    ``Shelf``); raise ValueError naming the offending field."""
    check_layout(s.shelf, s.robots)
    if len(s.objects) == 0:
        raise ValueError("objects must not be empty")
    hw, depth = s.shelf.width / 2, s.shelf.depth
    a = _plain_objects(s.objects, hw, depth, s.shelf.height)
    if a is None:
        _check_objects(s.objects, hw, depth, s.shelf.height)  # names the first offending field
        a = np.array([[o.x, o.y, o.radius] for o in s.objects], dtype=float)
    # Only present cylinders must not overlap (in physics a pushed one may stand on a vacated spot).
    gone = [i for i in s.removed if isinstance(i, (int, np.integer)) and 0 <= i < len(s.objects)]
    overlap = _overlaps(a[:, :2], a[:, 2], gone)
    if overlap.any():
        i, j = np.argwhere(overlap)[0]
        raise ValueError(f"objects[{i}] and objects[{j}] overlap")
    if isinstance(s.target, bool) or not isinstance(s.target, (int, np.integer)):
        raise ValueError(f"target must be an integer, got {s.target!r}")
    if not 0 <= s.target < len(s.objects):
        raise ValueError(f"target index {s.target} out of range [0, {len(s.objects)})")
    for i in s.removed:
        if not 0 <= i < len(s.objects):
            raise ValueError(f"removed index {i} out of range [0, {len(s.objects)})")
    for r, o in s.failed:
        if not 0 <= r < len(s.robots) or not 0 <= o < len(s.objects):
            raise ValueError(f"failed pair ({r}, {o}) out of range")


#: The keys of a scene's JSON (the public contract), required ones first; any other
#: key is rejected by :meth:`Scene.from_dict`.
SCENE_KEYS = ("shelf", "robots", "objects", "target", "removed", "failed")
SHELF_KEYS = ("width", "depth", "height")
ROBOT_KEYS = ("x", "y")
#: An object's keys: its cylinder, then the physics-mode fields (optional).
OBJECT_KEYS = ("x", "y", "radius", "height", "mass", "friction")

#: The sampler behind :meth:`Scene.sample`, registered by :mod:`dual_retrieval_env.sampling`
#: (a higher layer: sampling needs the T-graph) when the package is imported.
_SAMPLER: Callable[..., Scene] | None = None


def outer_side(scene: Scene, robot: int) -> float:
    """-1 if the robot's outer side is -x (left of centre), +1 otherwise.

    The outer side is where a robot's place slots stand (:mod:`dual_retrieval_env.world.places`),
    so it decides where the arm's elbow can swing: the capability map is measured per
    side (:class:`dual_retrieval_env.arm.capability.MountKey`).
    """
    x = scene.robots[robot][0]
    if abs(x) > 1e-9:
        return math.copysign(1.0, x)
    return -1.0 if robot % 2 == 0 else 1.0


def register_sampler(sampler: Callable[..., Scene]) -> None:
    """Install the function :meth:`Scene.sample` delegates to (``sampling.sample_scene``)."""
    global _SAMPLER
    _SAMPLER = sampler


@dataclass(frozen=True)
class Shelf:
    """The confined space: interior width (x), depth (y) and height (z) in metres."""

    width: float = 1.10
    depth: float = 0.50
    height: float = 0.85


@dataclass(frozen=True)
class SceneObject:
    """An upright cylinder standing on the shelf floor: centre (x, y), radius, height (m).

    ``mass`` (kg) and ``friction`` (lateral, Coulomb) are used by ``motion="physics"``
    only; None: the defaults ``dynamics.DEFAULT_MASS`` / ``DEFAULT_FRICTION``.
    """

    x: float
    y: float
    radius: float
    height: float
    mass: float | None = None
    friction: float | None = None

    @classmethod
    def drawn(
        cls, x: float, y: float, radius: float, height: float, mass: float | None = None, friction: float | None = None
    ) -> SceneObject:
        """``SceneObject(...)`` without the frozen dataclass's per-field setattr: for many
        objects at once (a scene bank's row, an unpickled scene)."""
        o = object.__new__(cls)
        o.__dict__.update(x=x, y=y, radius=radius, height=height, mass=mass, friction=friction)
        return o


@dataclass(frozen=True)
class Scene:
    """An immutable retrieval instance.

    Attributes:
        shelf: Interior dimensions of the shelf.
        robots: Base position (x, y) of every robot, robot 0 first.
        objects: Every object ever in the shelf; indices are stable for the episode.
        target: Index of the target object in ``objects``.
        removed: Indices of objects already relocated out of the shelf. Their spots
            stay in the T-graph as free waypoints.
        failed: :class:`~dual_retrieval_env.world.pairs.Pair` s (robot, object) whose motion
            planning failed; the T-graph drops the robot-object edge for them (the
            paper's replanning).
    """

    shelf: Shelf
    robots: tuple[tuple[float, float], ...]
    objects: tuple[SceneObject, ...]
    target: int
    removed: frozenset[int] = field(default_factory=frozenset)
    failed: frozenset[Pair] = field(default_factory=frozenset)

    def __post_init__(self) -> None:
        if any(type(p) is not Pair for p in self.failed):  # plain (robot, obj) tuples
            pairs = (Pair(*p) if isinstance(p, tuple) and len(p) == 2 else p for p in self.failed)
            object.__setattr__(self, "failed", frozenset(pairs))
        if not isinstance(self.shelf, Shelf):
            raise ValueError("shelf must be a Shelf")
        check_scene(self)

    def __reduce__(self) -> tuple:
        # The fields alone, each object as a plain tuple: a scene crosses a pipe with
        # every step's info (vector envs), and its cached views are rebuilt on demand.
        objects = tuple(map(_object_values, self.objects))
        shelf = (self.shelf.width, self.shelf.depth, self.shelf.height)
        return (_unpickle, (type(self), shelf, self.robots, objects, self.target, self.removed, self.failed))

    def __hash__(self) -> int:
        # The dataclass's own hash (of the field tuple), computed once per instance:
        # planners key their caches on scenes and hash each state many times.
        h = self.__dict__.get("_hash")
        if h is None:
            # The objects' hash is computed once per geometry (its states share it, see
            # ``_with_state``) and stands in for them: a tuple hashes its items' hashes.
            objects = self.__dict__.get("_objects_hash")
            if objects is None:
                objects = self.__dict__["_objects_hash"] = hash(self.objects)
            h = self.__dict__["_hash"] = hash(
                (self.shelf, self.robots, _Hashed(objects), self.target, self.removed, self.failed)
            )
        return h

    # -- derived views -------------------------------------------------------------
    @cached_property
    def base(self) -> Scene:
        """This scene with every object present and no failed pair: the geometry all
        its states share (planners key what depends on the geometry alone on it)."""
        return self._with_state(removed=frozenset(), failed=frozenset()) if self.removed or self.failed else self

    @property
    def n_objects(self) -> int:
        """Number of objects, relocated ones included."""
        return len(self.objects)

    @property
    def num_robots(self) -> int:
        """Number of robots."""
        return len(self.robots)

    @property
    def present(self) -> frozenset[int]:
        """Indices of the objects still in the shelf."""
        return frozenset(range(self.n_objects)) - self.removed

    @property
    def target_present(self) -> bool:
        """Whether the target is still in the shelf."""
        return self.target not in self.removed

    @cached_property
    def positions(self) -> np.ndarray:
        """(N, 2) array of object centres (x, y)."""
        return np.array([[o.x, o.y] for o in self.objects], dtype=float).reshape(-1, 2)

    @cached_property
    def radii(self) -> np.ndarray:
        """(N,) array of object radii."""
        return np.array([o.radius for o in self.objects], dtype=float)

    @cached_property
    def heights(self) -> np.ndarray:
        """(N,) array of object heights."""
        return np.array([o.height for o in self.objects], dtype=float)

    @cached_property
    def present_mask(self) -> np.ndarray:
        """(N,) bool array, True for objects still in the shelf."""
        mask = np.ones(self.n_objects, dtype=bool)
        mask[list(self.removed)] = False
        return mask

    # -- transitions ---------------------------------------------------------------
    def without(self, i: int) -> Scene:
        """The scene after object ``i`` has been relocated out of the shelf."""
        if not 0 <= i < self.n_objects:
            raise ValueError(f"object index {i} out of range [0, {self.n_objects})")
        if i in self.removed:
            raise ValueError(f"object {i} has already been relocated")
        return self._with_state(removed=self.removed | {i})

    def with_failed(self, robot: int, obj: int) -> Scene:
        """The scene after motion planning failed for ``robot`` relocating ``obj``."""
        if not 0 <= robot < self.num_robots:
            raise ValueError(f"robot index {robot} out of range [0, {self.num_robots})")
        if not 0 <= obj < self.n_objects:
            raise ValueError(f"object index {obj} out of range [0, {self.n_objects})")
        return self._with_state(failed=self.failed | {Pair(robot, obj)})

    def clear_failed(self) -> Scene:
        """The scene with no failed (robot, object) pairs."""
        return self._with_state(failed=frozenset()) if self.failed else self

    def after_relocation(self, i: int) -> Scene:
        """The scene after object ``i`` has been relocated successfully.

        The one transition rule the env and every planner share: the object leaves
        the shelf and the failed (robot, object) pairs are cleared, because the
        clutter changed and earlier motion failures no longer hold (they are retried).
        """
        return self.without(i).clear_failed()

    def _with_state(self, **changes: frozenset) -> Scene:
        """A copy with a new ``removed`` or ``failed`` set, checked by the caller.

        The geometry was validated when this scene was built and is shared, so it is
        not validated again: planners derive thousands of states per episode.
        """
        new = object.__new__(Scene)
        for name in _FIELDS:
            object.__setattr__(new, name, changes.get(name, getattr(self, name)))
        if "base" in self.__dict__:  # the geometry is shared
            new.__dict__["base"] = self.__dict__["base"]
        elif not self.removed and not self.failed:
            new.__dict__["base"] = self
        for name in _SHARED:  # views of the objects alone (arrays read-only by convention)
            if name in self.__dict__:
                new.__dict__[name] = self.__dict__[name]
        return new

    @classmethod
    def drawn(
        cls,
        shelf: Shelf,
        robots: tuple[tuple[float, float], ...],
        objects: tuple[SceneObject, ...],
        target: int,
        removed: frozenset[int] = frozenset(),
        failed: frozenset[Pair] = frozenset(),
    ) -> Scene:
        """A new scene whose fields are valid by construction, not checked again.

        For the sampler, whose draws stay inside the shelf and keep their gaps as they
        are made (it checks its arguments and the layout once,
        :func:`~dual_retrieval_env.sampling.check_args`), and for a scene unpickled
        (valid when it was pickled). Anything else builds scenes with ``Scene(...)``,
        which checks every field.
        """
        new = object.__new__(cls)
        for name, value in zip(_FIELDS, (shelf, robots, objects, target, removed, failed)):
            object.__setattr__(new, name, value)
        return new

    # -- sampling ------------------------------------------------------------------
    @classmethod
    def sample(
        cls,
        n_objects: int,
        rng: np.random.Generator,
        *,
        shelf: Shelf | None = None,
        robots: Iterable[tuple[float, float]] = DEFAULT_ROBOTS,
        radius_range: tuple[float, float] = DEFAULT_RADIUS_RANGE,
        height_range: tuple[float, float] = DEFAULT_HEIGHT_RANGE,
        min_gap: float = DEFAULT_MIN_GAP,
        max_attempts: int = DEFAULT_MAX_ATTEMPTS,
    ) -> Scene:
        """Sample a non-trivial, feasible instance (paper assumption iii).

        Objects are placed uniformly without overlap, keeping ``min_gap`` between
        cylinders; the target is placed inside every robot's workspace. Instances
        where some robot reaches the target directly (trivial) or where no robot can
        reach any object (infeasible) are rejected and resampled.

        Args:
            n_objects: Number of objects, the target included (>= 2).
            rng: The only source of randomness (pass the env's ``np_random``).
            shelf: Shelf dimensions; the default shelf if None.
            robots: Robot base positions.
            radius_range: (low, high) radius of the cylinders in metres.
            height_range: (low, high) height of the cylinders in metres.
            min_gap: Minimum free gap between two cylinders in metres.
            max_attempts: Instances drawn before giving up.

        Returns:
            The sampled scene (:func:`dual_retrieval_env.sampling.sample_scene_with_attempts`
            also returns how many draws it needed).

        Raises:
            ValueError: If the arguments are impossible or no valid instance was
                found within ``max_attempts`` draws.
        """
        if _SAMPLER is None:
            raise RuntimeError("no scene sampler registered (import dual_retrieval_env.sampling)")
        return _SAMPLER(
            cls,
            n_objects,
            rng,
            shelf=shelf or Shelf(),
            robots=tuple((float(x), float(y)) for x, y in robots),
            radius_range=radius_range,
            height_range=height_range,
            min_gap=min_gap,
            max_attempts=max_attempts,
        )

    # -- JSON ----------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The scene as the JSON-ready dict of the public contract."""
        d: dict[str, Any] = {
            "shelf": {"width": self.shelf.width, "depth": self.shelf.depth, "height": self.shelf.height},
            "robots": [{"x": x, "y": y} for x, y in self.robots],
            # The physics fields only when set, so files without them stay the same.
            "objects": [
                {"x": o.x, "y": o.y, "radius": o.radius, "height": o.height}
                | {k: v for k in ("mass", "friction") if (v := getattr(o, k)) is not None}
                for o in self.objects
            ],
            "target": self.target,
        }
        if self.removed:
            d["removed"] = sorted(self.removed)
        if self.failed:
            d["failed"] = [list(p) for p in sorted(self.failed)]
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Scene:
        """Build a scene from a dict, validating every field.

        Raises:
            ValueError: Naming the field that is missing, malformed or impossible.
        """
        if not isinstance(d, Mapping):
            raise ValueError(f"scene must be a dict, got {type(d).__name__}")
        _mapping(d, "scene", SCENE_KEYS)
        for key in SCENE_KEYS[:4]:
            if key not in d:
                raise ValueError(f"scene is missing the key '{key}'")
        sh = _mapping(d["shelf"], "shelf", SHELF_KEYS)
        shelf = Shelf(*(_number(_get(sh, k, "shelf"), f"shelf.{k}") for k in SHELF_KEYS))
        robots = []
        for i, r in enumerate(_sequence(d["robots"], "robots")):
            r = _mapping(r, f"robots[{i}]", ROBOT_KEYS)
            robots.append(tuple(_number(_get(r, k, f"robots[{i}]"), f"robots[{i}].{k}") for k in ROBOT_KEYS))
        objects = []
        for i, o in enumerate(_sequence(d["objects"], "objects")):
            o = _mapping(o, f"objects[{i}]", OBJECT_KEYS)
            size = (_number(_get(o, k, f"objects[{i}]"), f"objects[{i}].{k}") for k in OBJECT_KEYS[:4])
            extra = {k: _number(o[k], f"objects[{i}].{k}") for k in OBJECT_KEYS[4:] if o.get(k) is not None}
            objects.append(SceneObject(*size, **extra))
        target = _integer(d["target"], "target")
        removed = frozenset(_integer(v, "removed[]") for v in _sequence(d.get("removed", []), "removed"))
        failed = set()
        for p in _sequence(d.get("failed", []), "failed"):
            p = _sequence(p, "failed[]")
            if len(p) != 2:
                raise ValueError("failed entries must be [robot, object] pairs")
            failed.add(Pair(_integer(p[0], "failed[].robot"), _integer(p[1], "failed[].object")))
        return cls(shelf, tuple(robots), tuple(objects), target, removed, frozenset(failed))

    def save(self, path: str | Path) -> None:
        """Write the scene as JSON (exact round trip through :meth:`load`)."""
        Path(path).write_text(json.dumps(self.to_dict(), indent=2))

    @classmethod
    def load(cls, path: str | Path) -> Scene:
        """Read a scene saved by :meth:`save`.

        Raises:
            ValueError: If the file is not valid JSON or not a valid scene.
        """
        try:
            d = json.loads(Path(path).read_text())
        except (ValueError, RecursionError) as e:  # JSON, UTF-8, NUL in path, deep nesting
            raise ValueError(f"scene file {path} is not valid JSON: {e}") from None
        except OSError as e:
            raise ValueError(f"cannot read scene file {path}: {e.strerror}") from None
        return cls.from_dict(d)


#: The fields of a scene and of an object, in their dataclasses' order.
_FIELDS = tuple(f.name for f in fields(Scene))
_OBJECT_FIELDS = tuple(f.name for f in fields(SceneObject))
_object_values = operator.attrgetter(*_OBJECT_FIELDS)


def _unpickle(
    cls: type[Scene], shelf: tuple, robots: tuple, objects: tuple, target: int, removed: frozenset, failed: frozenset
) -> Scene:
    """A pickled :class:`Scene` (:meth:`Scene.__reduce__`)."""
    return cls.drawn(Shelf(*shelf), robots, tuple(SceneObject.drawn(*o) for o in objects), target, removed, failed)

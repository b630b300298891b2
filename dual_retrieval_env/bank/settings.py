"""What a bank's scenes depend on, and the key that names its file.

A scene sampled for a seed depends on the sampling arguments (:class:`BankSettings`),
on the code that samples and accepts it (this package's ``sampling.py`` and its
``world``, ``arm`` and ``tgraph`` subpackages), on the capability maps the T-graph
reads for the layout (shipped, measured into the user cache or registered in the
process) and on numpy's random streams. The key hashes all of them with the format
version, so a bank is only ever used by the settings and the code that built it:
after any change, its file is simply not found, and the env samples.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from functools import cache, lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from dual_retrieval_env.arm import capability
from dual_retrieval_env.sampling import check_args
from dual_retrieval_env.world.scene import (
    DEFAULT_HEIGHT_RANGE,
    DEFAULT_MIN_GAP,
    DEFAULT_RADIUS_RANGE,
    DEFAULT_ROBOTS,
    Scene,
    SceneObject,
    Shelf,
)

__all__ = ["BANKS_ENV", "FORMAT_VERSION", "SAMPLING_CODE", "BankSettings", "bank_dir", "code_digest"]

#: Version of the bank file format; part of every key.
FORMAT_VERSION = 2
#: Environment variable naming the directory of banks (default: :func:`bank_dir`).
BANKS_ENV = "DUAL_RETRIEVAL_BANKS"
#: The package's files and folders whose code decides which scene a seed gives.
SAMPLING_CODE = ("sampling.py", "world", "arm", "tgraph")
_PACKAGE = Path(__file__).resolve().parents[1]


def bank_dir() -> Path:
    """The directory of banks: ``$DUAL_RETRIEVAL_BANKS``, else ``banks/`` in the user cache.

    The user cache is the one the measured capability maps use
    (:func:`dual_retrieval_env.arm.capability.cache_dir`: ``$DUAL_RETRIEVAL_CACHE``,
    else ``~/.cache/dual-retrieval-env``).
    """
    folder = os.environ.get(BANKS_ENV)
    return Path(folder) if folder else capability.cache_dir() / "banks"


@cache
def code_digest() -> str:
    """A hash of the source of :data:`SAMPLING_CODE` (read once per process)."""
    h = hashlib.blake2b(digest_size=16)
    for entry in SAMPLING_CODE:
        path = _PACKAGE / entry
        for file in sorted(path.rglob("*.py")) if path.is_dir() else [path]:
            h.update(file.relative_to(_PACKAGE).as_posix().encode() + b"\0" + file.read_bytes() + b"\0")
    return h.hexdigest()


@lru_cache(maxsize=32)
def _map_digest(cmap: capability.CapabilityMap) -> str:
    """A hash of a capability map's grids (maps compare by identity: one digest per loaded map)."""
    h = hashlib.blake2b(digest_size=16)
    h.update(json.dumps(cmap.key.__dict__, sort_keys=True).encode())
    for a in (cmap.dx, cmap.y, cmap.z, cmap.yaw, cmap.pose, cmap.approach):
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype.str}{a.shape}".encode() + a.tobytes())
    return h.hexdigest()


def _pair(values: Any) -> tuple[float, float]:
    lo, hi = values
    return float(lo), float(hi)


@dataclass(frozen=True)
class BankSettings:
    """The arguments of :func:`~dual_retrieval_env.sampling.sample_scene_with_attempts`
    that decide which scene a seed gives (``max_attempts`` does not: a bank keeps how
    many draws each scene took).

    Attributes:
        n_objects: Objects per scene, the target included.
        shelf: The shelf's interior.
        robots: Robot bases (x, y), robot 0 first.
        radius_range: Sampled cylinder radii (m).
        height_range: Sampled cylinder heights (m).
        min_gap: Least gap between sampled cylinders (m).

    Raises:
        ValueError: If the arguments are impossible (as the sampler would).
    """

    n_objects: int
    shelf: Shelf = field(default_factory=Shelf)
    robots: tuple[tuple[float, float], ...] = DEFAULT_ROBOTS
    radius_range: tuple[float, float] = DEFAULT_RADIUS_RANGE
    height_range: tuple[float, float] = DEFAULT_HEIGHT_RANGE
    min_gap: float = DEFAULT_MIN_GAP

    def __post_init__(self) -> None:
        shelf = Shelf(**self.shelf) if isinstance(self.shelf, dict) else self.shelf
        if not isinstance(shelf, Shelf):
            raise ValueError(f"shelf must be a Shelf or a dict, got {type(self.shelf).__name__}")
        normal = {
            "shelf": Shelf(float(shelf.width), float(shelf.depth), float(shelf.height)),
            "robots": tuple((float(x), float(y)) for x, y in self.robots),
            "radius_range": _pair(self.radius_range),
            "height_range": _pair(self.height_range),
            "min_gap": float(self.min_gap),
        }
        for name, value in normal.items():
            object.__setattr__(self, name, value)
        check_args(self.n_objects, self.radius_range, self.height_range, self.min_gap, 1, self.shelf)

    def sample_kwargs(self, max_attempts: int) -> dict[str, Any]:
        """The keyword arguments of ``sample_scene_with_attempts`` after ``n_objects`` and ``rng``."""
        return {
            "shelf": self.shelf,
            "robots": self.robots,
            "radius_range": self.radius_range,
            "height_range": self.height_range,
            "min_gap": self.min_gap,
            "max_attempts": max_attempts,
        }

    def to_dict(self) -> dict[str, Any]:
        """The settings as JSON-ready data (a bank file keeps them)."""
        return {
            "n_objects": self.n_objects,
            "shelf": {"width": self.shelf.width, "depth": self.shelf.depth, "height": self.shelf.height},
            "robots": [list(r) for r in self.robots],
            "radius_range": list(self.radius_range),
            "height_range": list(self.height_range),
            "min_gap": self.min_gap,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> BankSettings:
        """The settings of :meth:`to_dict`'s data.

        Raises:
            ValueError: If a key is missing or a value impossible.
        """
        try:
            return cls(
                int(d["n_objects"]),
                Shelf(**d["shelf"]),
                tuple(tuple(r) for r in d["robots"]),
                tuple(d["radius_range"]),
                tuple(d["height_range"]),
                float(d["min_gap"]),
            )
        except (KeyError, TypeError) as e:
            raise ValueError(f"bank settings are malformed: {e!r}") from None

    def maps(self) -> tuple[capability.CapabilityMap, ...]:
        """The capability map of every robot in this layout, as the T-graph reads them now."""
        probe = _probe(self.shelf, self.robots)
        return tuple(capability.for_robot(probe, r) for r in range(len(self.robots)))

    def fingerprint(self) -> dict[str, Any]:
        """What besides the settings decides the scenes: the code, the layout's capability maps, numpy."""
        return _fingerprint(self.maps())

    def key(self) -> str:
        """The hash that names a bank of these settings built by this code (16 hex digits)."""
        return _key(self, self.maps())

    def filename(self, key: str | None = None) -> str:
        """The bank's file name: ``n<N>-<key>.npz``."""
        return f"n{self.n_objects}-{key or self.key()}.npz"


@lru_cache(maxsize=32)
def _probe(shelf: Shelf, robots: tuple[tuple[float, float], ...]) -> Scene:
    """A scene of this layout (the capability maps depend on the layout alone)."""
    return Scene(shelf, robots, (SceneObject(0.0, shelf.depth / 2, 0.01, 0.1),), 0)


def _fingerprint(maps: tuple[capability.CapabilityMap, ...]) -> dict[str, Any]:
    return {"code": code_digest(), "maps": [_map_digest(m) for m in maps], "numpy": np.__version__}


@lru_cache(maxsize=64)
def _key(settings: BankSettings, maps: tuple[capability.CapabilityMap, ...]) -> str:
    """:meth:`BankSettings.key` (once per settings and loaded maps: env resets ask for it)."""
    text = json.dumps({"format": FORMAT_VERSION, "settings": settings.to_dict(), **_fingerprint(maps)}, sort_keys=True)
    return hashlib.blake2b(text.encode(), digest_size=8).hexdigest()

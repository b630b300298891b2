"""A bank of sampled scenes by seed: its arrays, its ``.npz`` file, and reading it once per process.

For each seed a bank keeps the scene :func:`~dual_retrieval_env.sampling.sample_scene_with_attempts`
drew from ``gymnasium.utils.seeding.np_random(seed)`` (the generator of
``env.reset(seed=seed)``), how many draws it took, and the generator's state before
and after, so a reset from the bank leaves ``np_random`` exactly as sampling would.

The file is an uncompressed ``.npz`` (sampled floats do not compress) of plain arrays,
read without pickle:

| array | shape, dtype | contents |
|---|---|---|
| ``meta`` | (), str | JSON: ``format``, ``key``, ``settings``, ``fingerprint``, ``checksum`` |
| ``seeds`` | (K,), int64 | the seeds, strictly increasing |
| ``objects`` | (K, N, 4), float64 | x, y, radius, height of each object |
| ``target`` | (K,), int64 | the target's index |
| ``attempts`` | (K,), int64 | draws the scene took (>= 1) |
| ``rng`` | (K, 8), uint64 | :data:`RNG_COLUMNS`: PCG64 state before and after sampling |
| ``tables_<name>`` | (K, ...) | optional (``meta["tables"]``): each scene's T-graph tables |

With ``tables`` (``dual-retrieval bank build --tables``), the bank also keeps each
scene's T-graph tables, one array per name of
:data:`dual_retrieval_env.tgraph.tables.ARRAYS` (shapes:
:func:`~dual_retrieval_env.tgraph.tables.array_shapes`), so a reset from it sweeps no
corridor: it hands them to the T-graph (:func:`~dual_retrieval_env.tgraph.tables.provide`).
They are what the T-graph computes for the scene, float for float, so the episodes
are the same either way. They make the file 30-40 times larger (16 kB a scene at
N = 12 against 0.5 kB: ``python -m benchmarks.bank_speed`` prints each bank's size), and
a process holds the whole file in memory once it reads it (:func:`read`).

``checksum`` hashes the other arrays, so a damaged file is refused, never read as
other scenes.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import tempfile
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property, lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from dual_retrieval_env.bank.settings import FORMAT_VERSION, BankSettings
from dual_retrieval_env.tgraph import tables
from dual_retrieval_env.tgraph.corridor import DEFAULT_GEOMETRY
from dual_retrieval_env.world.scene import Scene, SceneObject, valid_scenes

__all__ = ["ARRAYS", "RNG_COLUMNS", "TABLES_PREFIX", "BankEntry", "BankError", "SceneBank", "read"]

#: The arrays of a bank file besides ``meta``, in checksum order.
ARRAYS = ("seeds", "objects", "target", "attempts", "rng")
#: The columns of ``rng``: the 128-bit PCG64 ``state`` and ``inc`` as high and low
#: 64 bits, before sampling, then after it with the buffered 32 bits.
RNG_COLUMNS = ("state_hi", "state_lo", "inc_hi", "inc_lo", "after_hi", "after_lo", "has_uint32", "uinteger")
#: The file names of the table arrays: this prefix and a name of ``tgraph.tables.ARRAYS``.
TABLES_PREFIX = "tables_"
_MASK = (1 << 64) - 1


class BankError(ValueError):
    """A bank file that cannot be used: unreadable, damaged, or of other settings."""


@dataclass(frozen=True)
class BankEntry:
    """One seed's scene, its draws and the generator's state before and after sampling."""

    seed: int
    scene: Scene
    attempts: int
    before: dict[str, Any]
    after: dict[str, Any]


def _rng_row(before: dict[str, Any], after: dict[str, Any]) -> list[int]:
    s, inc = before["state"]["state"], before["state"]["inc"]
    a = after["state"]["state"]
    return [s >> 64, s & _MASK, inc >> 64, inc & _MASK, a >> 64, a & _MASK, after["has_uint32"], after["uinteger"]]


def _checksum(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.blake2b(digest_size=16)
    for name in (*ARRAYS, *(TABLES_PREFIX + t for t in tables.ARRAYS if TABLES_PREFIX + t in arrays)):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}{a.dtype.str}{a.shape}".encode() + a.tobytes())
    return h.hexdigest()


@dataclass(frozen=True, eq=False)
class SceneBank:
    """The scenes of one :class:`BankSettings` for a set of seeds (module docs).

    Attributes:
        settings: What the scenes were sampled with.
        key: :meth:`BankSettings.key` of the code that sampled them.
        fingerprint: :meth:`BankSettings.fingerprint` of that code (for ``bank info``).
        seeds, objects, target, attempts, rng: The arrays of the module docs.
        tables: Each scene's T-graph tables by name of ``tgraph.tables.ARRAYS``,
            scene first, or None when the bank keeps none.
    """

    settings: BankSettings
    key: str
    fingerprint: dict[str, Any]
    seeds: np.ndarray
    objects: np.ndarray
    target: np.ndarray
    attempts: np.ndarray
    rng: np.ndarray
    tables: dict[str, np.ndarray] | None = None

    @classmethod
    def from_entries(
        cls, settings: BankSettings, key: str, fingerprint: dict[str, Any], entries: Sequence[BankEntry]
    ) -> SceneBank:
        """A bank of these entries (sorted by seed; one entry per seed)."""
        entries = sorted(entries, key=lambda e: e.seed)
        n = settings.n_objects
        objects = np.array(
            [[(o.x, o.y, o.radius, o.height) for o in e.scene.objects] for e in entries], dtype=np.float64
        ).reshape(len(entries), n, 4)
        return cls(
            settings,
            key,
            fingerprint,
            np.array([e.seed for e in entries], dtype=np.int64),
            objects,
            np.array([e.scene.target for e in entries], dtype=np.int64),
            np.array([e.attempts for e in entries], dtype=np.int64),
            np.array([_rng_row(e.before, e.after) for e in entries], dtype=np.uint64).reshape(len(entries), 8),
        )

    def __len__(self) -> int:
        return len(self.seeds)

    def index(self, seed: int) -> int | None:
        """The row of ``seed``, or None when the bank does not hold it."""
        i = int(np.searchsorted(self.seeds, seed))
        return i if i < len(self.seeds) and self.seeds[i] == seed else None

    def scene(self, i: int) -> Scene:
        """The scene of row ``i`` (validated as every scene is: :attr:`valid`).

        Raises:
            ValueError: If the stored scene is not a valid scene (naming what is wrong).
        """
        objects = tuple(SceneObject.drawn(*row) for row in self.objects[i].tolist())
        if self.valid[i]:
            return Scene.drawn(self.settings.shelf, self.settings.robots, objects, int(self.target[i]))
        return Scene(self.settings.shelf, self.settings.robots, objects, int(self.target[i]))  # raises

    @cached_property
    def valid(self) -> np.ndarray:
        """(K,) bool: which rows hold a scene ``Scene(...)`` accepts, checked for every row
        at once on first use (:func:`~dual_retrieval_env.world.scene.valid_scenes`)."""
        return valid_scenes(self.settings.shelf, self.settings.robots, self.objects, self.target)

    def with_tables(self) -> SceneBank:
        """This bank keeping each scene's T-graph tables too (itself if it does already)."""
        if self.tables is not None:
            return self
        n, r = self.settings.n_objects, len(self.settings.robots)
        shapes = tables.array_shapes(n, r, DEFAULT_GEOMETRY)
        out = {name: np.empty((len(self), *shape), dtype) for name, (shape, dtype) in shapes.items()}
        for i in range(len(self)):
            # A scene sampled just now has its tables cached: the sampler's acceptance test built them.
            for name, a in tables.tables_arrays(tables.view(self.scene(i), DEFAULT_GEOMETRY)[0]).items():
                out[name][i] = a
        return dataclasses.replace(self, tables=out)

    def scene_tables(self, i: int) -> dict[str, np.ndarray] | None:
        """The T-graph tables of row ``i``'s scene (:func:`tgraph.tables.provide` takes them), or None."""
        return None if self.tables is None else {name: a[i] for name, a in self.tables.items()}

    def before(self, i: int) -> tuple[int, int]:
        """The generator's (state, inc) before sampling row ``i``: that of a fresh ``np_random(seed)``."""
        r = self.rng[i].tolist()
        return (r[0] << 64) | r[1], (r[2] << 64) | r[3]

    def after(self, i: int) -> dict[str, Any]:
        """The generator's ``bit_generator.state`` after sampling row ``i``."""
        r = self.rng[i].tolist()
        state = {"state": (r[4] << 64) | r[5], "inc": (r[2] << 64) | r[3]}
        return {"bit_generator": "PCG64", "state": state, "has_uint32": r[6], "uinteger": r[7]}

    def merged(self, other: SceneBank) -> SceneBank:
        """This bank with the seeds of ``other`` it lacks (both of one key).

        If either keeps tables, so does the result: the other's are computed.

        Raises:
            ValueError: If the banks have different keys.
        """
        if other.key != self.key:
            raise ValueError(f"cannot merge banks of keys {self.key} and {other.key}")
        a, b = self, other
        if (a.tables is None) != (b.tables is None):
            a, b = a.with_tables(), b.with_tables()
        new = ~np.isin(b.seeds, a.seeds)
        order = np.argsort(np.concatenate([a.seeds, b.seeds[new]]), kind="stable")

        def joined(x: np.ndarray, y: np.ndarray) -> np.ndarray:
            return np.concatenate([x, y[new]])[order]

        plain = {name: joined(getattr(a, name), getattr(b, name)) for name in ARRAYS}
        held = None if a.tables is None else {name: joined(x, b.tables[name]) for name, x in a.tables.items()}
        return SceneBank(self.settings, self.key, self.fingerprint, **plain, tables=held)

    def arrays(self) -> dict[str, np.ndarray]:
        """The file's arrays besides ``meta`` by file name (the tables' with :data:`TABLES_PREFIX`)."""
        out = {name: getattr(self, name) for name in ARRAYS}
        for name, a in (self.tables or {}).items():
            out[TABLES_PREFIX + name] = a
        return out

    def meta(self) -> dict[str, Any]:
        """The file's ``meta`` record."""
        return {
            "format": FORMAT_VERSION,
            "key": self.key,
            "settings": self.settings.to_dict(),
            "fingerprint": self.fingerprint,
            "tables": self.tables is not None,
            "checksum": _checksum(self.arrays()),
        }

    def save(self, path: str | Path) -> None:
        """Write the bank to ``path`` atomically (a reader sees the old file or the new one)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        try:
            os.chmod(tmp, 0o644)  # mkstemp's 0600 would hide a shared cache's banks from other users
            with os.fdopen(fd, "wb") as f:
                np.savez(f, meta=np.array(json.dumps(self.meta())), **self.arrays())
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    @classmethod
    def load(cls, path: str | Path) -> SceneBank:
        """Read and check a bank file.

        Raises:
            BankError: If the file cannot be read, is not a bank of this format, or
                its arrays do not match their checksum or each other.
        """
        try:
            with np.load(path, allow_pickle=False) as f:
                arrays = {name: f[name] for name in ("meta", *ARRAYS)}
                table_names = [TABLES_PREFIX + t for t in tables.ARRAYS]
                arrays |= {name: f[name] for name in table_names if name in f.files}
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as e:
            raise BankError(f"scene bank {path} cannot be read: {e}") from None
        try:
            meta = json.loads(str(arrays.pop("meta")))
            if meta.get("format") != FORMAT_VERSION:
                raise BankError(f"scene bank {path} has format {meta.get('format')!r}, not {FORMAT_VERSION}")
            settings = BankSettings.from_dict(meta["settings"])
            key, fingerprint, checksum = str(meta["key"]), dict(meta["fingerprint"]), meta["checksum"]
            with_tables = bool(meta["tables"])
        except (ValueError, KeyError, TypeError, AttributeError) as e:
            if isinstance(e, BankError):
                raise
            raise BankError(f"scene bank {path} has a malformed meta record: {e}") from None
        if checksum != _checksum(arrays):
            raise BankError(f"scene bank {path} is damaged: its arrays do not match their checksum")
        held = {name[len(TABLES_PREFIX) :]: arrays.pop(name) for name in table_names if name in arrays}
        if len(held) != (len(tables.ARRAYS) if with_tables else 0):
            raise BankError(f"scene bank {path} is damaged: it holds {len(held)} of {len(tables.ARRAYS)} table arrays")
        bank = cls(settings, key, fingerprint, **arrays, tables=held or None)
        bank._check(path)
        return bank

    def _check(self, path: str | Path) -> None:
        """Raise :class:`BankError` unless the arrays' shapes and dtypes agree with each other."""
        k, n = len(self.seeds), self.settings.n_objects
        shapes = {"seeds": (k,), "objects": (k, n, 4), "target": (k,), "attempts": (k,), "rng": (k, 8)}
        kinds = {"seeds": "i", "objects": "f", "target": "i", "attempts": "i", "rng": "u"}
        for name, shape in shapes.items():
            a = getattr(self, name)
            if a.shape != shape or a.dtype.kind != kinds[name]:
                raise BankError(f"scene bank {path}: {name} has shape {a.shape} ({a.dtype}), expected {shape}")
        if self.tables is not None:
            for name, (shape, dtype) in tables.array_shapes(n, len(self.settings.robots), DEFAULT_GEOMETRY).items():
                a = self.tables[name]
                if a.shape != (k, *shape) or a.dtype != dtype:
                    raise BankError(
                        f"scene bank {path}: tables {name} has shape {a.shape} ({a.dtype}), expected {(k, *shape)}"
                    )
        if k and (np.any(np.diff(self.seeds) <= 0) or self.seeds[0] < 0):
            raise BankError(f"scene bank {path}: seeds are not strictly increasing non-negative integers")


def read(path: str | Path) -> SceneBank:
    """:meth:`SceneBank.load`, once per process for each version of the file.

    A file replaced since (another build) is read again; a file that could not be
    used is not read again until it changes.

    Raises:
        BankError: As :meth:`SceneBank.load`; FileNotFoundError if there is no file.
    """
    st = os.stat(path)
    bank = _read(str(path), (st.st_mtime_ns, st.st_size, st.st_ino))
    if isinstance(bank, BankError):
        raise bank
    return bank


@lru_cache(maxsize=8)
def _read(path: str, signature: tuple[int, int, int]) -> SceneBank | BankError:
    try:
        return SceneBank.load(path)
    except BankError as e:
        return e

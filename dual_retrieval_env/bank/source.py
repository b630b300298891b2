"""Where an env's seeded resets find their scenes (the env's ``scene_bank`` argument).

A bank serves ``reset(seed=k)`` only when it holds seed k, was built with the env's
settings by this code (its key, :meth:`~dual_retrieval_env.bank.settings.BankSettings.key`),
the scene took no more draws than the env allows, and a fresh ``np_random(k)`` starts
where the bank's did. Then the scene and the generator's state afterwards are exactly
those of sampling, and a bank that keeps the scenes' T-graph tables hands the scene's
to the T-graph, so the reset sweeps nothing. Otherwise the env samples, and a bank that cannot be used for a
reason other than a missing file or seed says why in a :class:`BankWarning`.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from dual_retrieval_env.bank import store
from dual_retrieval_env.bank.settings import BankSettings, bank_dir
from dual_retrieval_env.tgraph import tables
from dual_retrieval_env.tgraph.corridor import DEFAULT_GEOMETRY
from dual_retrieval_env.world.scene import DEFAULT_MAX_ATTEMPTS, Scene

__all__ = ["AUTO", "BankSource", "BankWarning"]

#: ``scene_bank="auto"``: the bank of the env's settings in :func:`~dual_retrieval_env.bank.settings.bank_dir`, if any.
AUTO = "auto"


class BankWarning(UserWarning):
    """A bank was found but not used (damaged, or not what its name says); the env sampled instead."""


class BankSource:
    """The bank an env's seeded resets read, from its ``scene_bank`` argument.

    Args:
        spec: ``"auto"`` (the directory of :func:`bank_dir`, read when the env is
            made), a directory holding banks, or one bank file.
        settings: The env's sampling settings.
        max_attempts: The draws the env's sampler allows.

    Raises:
        ValueError: If ``spec`` is a path that does not exist, or a bank file that
            cannot be read or was built with other settings or other code.
    """

    def __init__(self, spec: str | Path, settings: BankSettings, max_attempts: int = DEFAULT_MAX_ATTEMPTS) -> None:
        self.settings, self.max_attempts = settings, max_attempts
        self._file: Path | None = None
        self._dir: Path | None = None
        if isinstance(spec, str) and spec == AUTO:
            self._dir = bank_dir()
            return
        if not isinstance(spec, (str, Path)):
            raise ValueError(f"scene_bank must be 'auto', None or a path, got {type(spec).__name__}")
        path = Path(spec).expanduser()
        if path.is_dir():
            self._dir = path
        elif path.is_file():
            self._file = path
            self._check_file(path)
        else:
            raise ValueError(f"scene_bank {str(spec)!r} is neither 'auto' nor an existing directory or bank file")

    def _check_file(self, path: Path) -> None:
        """Refuse a chosen bank file that this env would never use."""
        try:
            bank = store.read(path)
        except store.BankError as e:
            raise ValueError(str(e)) from None
        if bank.key == self.settings.key():
            return
        if bank.settings != self.settings:
            mine, theirs = self.settings.to_dict(), bank.settings.to_dict()
            diff = ", ".join(f"{k}={theirs[k]} (env: {mine[k]})" for k in mine if mine[k] != theirs[k])
            raise ValueError(f"scene bank {path} was built with other settings: {diff}")
        raise ValueError(
            f"scene bank {path} was built by other sampling code or capability maps; "
            "rebuild it with dual-retrieval bank build"
        )

    @property
    def path(self) -> Path:
        """The bank file this source reads (it may not exist)."""
        if self._file is not None:
            return self._file
        return self._dir / self.settings.filename()

    def lookup(self, seed: int, rng: np.random.Generator) -> Scene | None:
        """The bank's scene of ``seed``, leaving ``rng`` as sampling it would; None (``rng`` untouched) if none.

        A bank that keeps T-graph tables provides the scene's
        (:func:`~dual_retrieval_env.tgraph.tables.provide`).

        Args:
            seed: The reset's seed.
            rng: The env's ``np_random``, freshly seeded with ``seed``.
        """
        key = self.settings.key()
        path = self._file or self._dir / self.settings.filename(key)
        try:
            bank = store.read(path)
        except FileNotFoundError:
            return None
        except store.BankError as e:
            return _refuse(f"{e}; sampling instead")
        if bank.key != key:
            return _refuse(f"scene bank {path} holds key {bank.key}, not {key}; sampling instead")
        i = bank.index(seed)
        if i is None or bank.attempts[i] > self.max_attempts:
            return None
        state, inc = bank.before(i)
        now = rng.bit_generator.state
        if now["bit_generator"] != "PCG64" or now["state"] != {"state": state, "inc": inc} or now["has_uint32"]:
            return _refuse(f"np_random({seed}) does not start where scene bank {path} did; sampling instead")
        try:
            scene = bank.scene(i)
        except ValueError as e:
            return _refuse(f"scene bank {path} holds an invalid scene for seed {seed} ({e}); sampling instead")
        rng.bit_generator.state = bank.after(i)
        if bank.tables is not None:
            tables.provide(scene, DEFAULT_GEOMETRY, bank.scene_tables(i))
        return scene


def _refuse(message: str) -> None:
    warnings.warn(message, BankWarning, stacklevel=4)
    return None

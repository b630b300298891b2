"""Sampling a bank's scenes: each seed exactly as ``env.reset(seed=seed)`` samples it."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from gymnasium.utils import seeding

from dual_retrieval_env.bank.settings import BankSettings
from dual_retrieval_env.bank.store import BankEntry, BankError, SceneBank
from dual_retrieval_env.sampling import sample_scene_with_attempts

__all__ = ["sample_bank", "sample_entry", "update"]


def sample_entry(settings: BankSettings, seed: int, max_attempts: int) -> BankEntry | None:
    """The scene of ``seed`` and the generator's states around it, or None if no draw was valid.

    The generator is ``gymnasium.utils.seeding.np_random(seed)``, the one
    ``gym.Env.reset(seed=seed)`` gives the env, so the entry is what the env's reset
    would sample.
    """
    rng, _ = seeding.np_random(int(seed))
    before = rng.bit_generator.state
    try:
        scene, attempts = sample_scene_with_attempts(settings.n_objects, rng, **settings.sample_kwargs(max_attempts))
    except ValueError:
        return None  # every draw failed: the env's reset raises, as it would without a bank
    return BankEntry(int(seed), scene, attempts, before, rng.bit_generator.state)


def sample_bank(
    settings: BankSettings, seeds: Iterable[int], max_attempts: int, with_tables: bool = False
) -> tuple[SceneBank, list[int]]:
    """A bank of these seeds' scenes (and their T-graph tables, ``with_tables``), and the
    seeds for which every draw failed (not in the bank)."""
    entries, failed = [], []
    for seed in seeds:
        entry = sample_entry(settings, seed, max_attempts)
        if entry is None:
            failed.append(int(seed))
        else:
            entries.append(entry)
    bank = SceneBank.from_entries(settings, settings.key(), settings.fingerprint(), entries)
    return (bank.with_tables() if with_tables else bank), failed


def update(path: Path, bank: SceneBank) -> SceneBank:
    """Write ``bank`` to ``path``, keeping the seeds of a bank already there; returns what was written.

    Raises:
        BankError: If the file there is damaged or of another key (it is left alone).
    """
    if path.exists():
        old = SceneBank.load(path)
        if old.key != bank.key:
            raise BankError(f"scene bank {path} holds key {old.key}, not {bank.key}")
        bank = old.merged(bank)
    bank.save(path)
    return bank

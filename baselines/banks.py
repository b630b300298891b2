"""The scene banks ``dual-retrieval bank`` manages: building them in parallel, listing, clearing.

A bank (:mod:`dual_retrieval_env.bank`) holds the scenes ``env.reset(seed=k)`` samples
for a range of seeds, so those resets read their scene instead of sampling it.
Building one samples each seed exactly as the env does, in this process or a
``spawn`` process pool, and adds the seeds to the bank already in the directory (an
interrupted build keeps what it finished).
"""

from __future__ import annotations

import math
import multiprocessing
from collections.abc import Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from dual_retrieval_env.bank.build import sample_bank, update
from dual_retrieval_env.bank.settings import BankSettings
from dual_retrieval_env.bank.store import BankError, SceneBank

__all__ = ["BankFile", "Built", "build", "clear", "listing", "parse_seeds"]

#: Seeds per pool task at most (a task's bank travels back pickled).
MAX_CHUNK = 50
#: The file names banks and their unfinished writes have.
PATTERNS = ("n*-*.npz", ".n*-*.npz.*.tmp")


def parse_seeds(text: str) -> range:
    """``K`` (seeds 0..K-1) or ``A:B`` (seeds A..B-1).

    Raises:
        ValueError: If the text is neither, or the range is empty or negative.
    """
    lo, sep, hi = text.partition(":")
    try:
        seeds = range(int(lo), int(hi)) if sep else range(int(lo))
    except ValueError:
        raise ValueError(f"--seeds expects K or A:B (non-negative integers), got {text!r}") from None
    if not seeds or seeds.start < 0:
        raise ValueError(f"--seeds {text} is empty or negative: give K >= 1 or A:B with 0 <= A < B")
    return seeds


@dataclass(frozen=True)
class Built:
    """What a build did to one bank: its file, its seeds now, the seeds it added, the seeds without a scene."""

    path: Path
    seeds: int
    added: int
    failed: tuple[int, ...]


def build(
    settings: Sequence[BankSettings],
    seeds: range,
    max_attempts: int,
    directory: Path,
    workers: int = 1,
    progress: bool = True,
    with_tables: bool = False,
) -> list[Built]:
    """Add the scenes of ``seeds`` to the bank of each settings in ``directory``.

    Seeds a bank already holds are skipped. A damaged bank file is replaced. On an
    interruption the scenes sampled so far are written before the exception goes on.
    ``with_tables`` keeps each scene's T-graph tables too (:mod:`dual_retrieval_env.bank.store`);
    a bank that keeps them keeps them for the seeds added later as well.

    Returns:
        One :class:`Built` per settings, in order.
    """
    plans = []
    for s in settings:
        path = directory / s.filename()
        held = _held_seeds(path, s.key())
        plans.append((s, path, [k for k in seeds if k not in held]))
    chunks = [
        (i, todo[j : j + size])
        for i, (_, _, todo) in enumerate(plans)
        if todo
        for size in [_chunk_size(len(todo), workers)]
        for j in range(0, len(todo), size)
    ]
    parts: list[list[SceneBank]] = [[] for _ in plans]
    failed: list[list[int]] = [[] for _ in plans]
    total = sum(len(todo) for _, _, todo in plans)
    try:
        with _bar(total, progress) as bar:
            for i, (bank, lost) in _sample(chunks, [p[0] for p in plans], max_attempts, workers, with_tables):
                parts[i].append(bank)
                failed[i] += lost
                bar.update(len(bank) + len(lost))
    finally:
        written = [_write(path, parts[i], with_tables) for i, (_, path, _) in enumerate(plans)]
    return [
        Built(path, len(bank) if bank is not None else 0, sum(len(b) for b in parts[i]), tuple(sorted(failed[i])))
        for i, ((_, path, _), bank) in enumerate(zip(plans, written))
    ]


def _held_seeds(path: Path, key: str) -> set[int]:
    """The seeds of the bank at ``path``; none if there is none, or it is damaged or of another
    key (it is deleted, to be rebuilt)."""
    if not path.exists():
        return set()
    try:
        bank = SceneBank.load(path)
    except BankError:
        bank = None
    if bank is None or bank.key != key:
        path.unlink()
        return set()
    return set(bank.seeds.tolist())


def _chunk_size(n: int, workers: int) -> int:
    """Seeds per task: about 8 tasks per worker, at most :data:`MAX_CHUNK`."""
    return max(1, min(MAX_CHUNK, math.ceil(n / (8 * workers))))


def _sample(chunks, settings, max_attempts, workers, with_tables) -> Iterator[tuple[int, tuple[SceneBank, list[int]]]]:
    """Each chunk's (index of its settings, (bank, failed seeds)), in completion order."""
    if workers <= 1:
        for i, seeds in chunks:
            yield i, sample_bank(settings[i], seeds, max_attempts, with_tables)
        return
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        futures = {pool.submit(sample_bank, settings[i], seeds, max_attempts, with_tables): i for i, seeds in chunks}
        try:
            for fut in as_completed(futures):
                yield futures[fut], fut.result()
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise


def _write(path: Path, parts: list[SceneBank], with_tables: bool) -> SceneBank | None:
    """Merge the new parts into the bank at ``path``; returns the bank there now (None: none)."""
    if not parts:
        if not path.exists():
            return None
        bank = SceneBank.load(path)
        if with_tables and bank.tables is None:  # every seed held already, but not its tables
            bank = bank.with_tables()
            bank.save(path)
        return bank
    bank = parts[0]
    for part in parts[1:]:
        bank = bank.merged(part)
    return update(path, bank)


@contextmanager
def _bar(total: int, enabled: bool):
    from tqdm import tqdm

    with tqdm(total=total, desc="scenes", unit="scene", disable=not enabled, dynamic_ncols=True) as bar:
        yield bar


@dataclass(frozen=True)
class BankFile:
    """A bank file as ``bank info`` lists it.

    Attributes:
        path: The file.
        size: Its size in bytes.
        bank: The bank, or None if it cannot be read.
        current: Whether this code would use it (its key is the one its settings have here).
        error: Why it cannot be read, or "".
    """

    path: Path
    size: int
    bank: SceneBank | None
    current: bool
    error: str = ""


def listing(directory: Path) -> list[BankFile]:
    """The banks in ``directory``, by file name (none if it does not exist)."""
    files = []
    for path in sorted(directory.glob(PATTERNS[0])):
        try:
            bank = SceneBank.load(path)
        except BankError as e:
            files.append(BankFile(path, path.stat().st_size, None, False, str(e)))
            continue
        current = bank.key == bank.settings.key() and path.name == bank.settings.filename(bank.key)
        files.append(BankFile(path, path.stat().st_size, bank, current))
    return files


def clear(directory: Path, stale_only: bool = False) -> list[Path]:
    """Delete the banks in ``directory`` (only those this code would not use, with ``stale_only``).

    Returns:
        The files deleted.
    """
    gone = [f.path for f in listing(directory) if not (stale_only and f.current)]
    if not stale_only:
        gone += sorted(directory.glob(PATTERNS[1]))
    for path in gone:
        path.unlink(missing_ok=True)
    return gone

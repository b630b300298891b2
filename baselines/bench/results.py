"""A bench's results directory: the crash-safe episode log, its manifest and its lock.

Layout of a results directory (``docs/design.md``, "Public contract")::

    episodes.csv   one row per finished episode (columns: episodes.COLUMNS)
    bench.json     the manifest: what the bench runs (env id, schedule, policies, instances, motion, ...)
    bench.lock     present while a bench or a report works on the directory
    scenes/        the instances' scene JSON

Crash safety. Each finished episode is appended to ``episodes.csv`` as one
``os.write`` of one line, then fsynced, so a bench killed at any point (SIGKILL, a
power cut) loses at most the episode being written. A torn last line -- no trailing
newline, or the wrong number of fields -- is dropped on read (:func:`read_rows`); a
malformed line anywhere else is an error, since no crash can produce it.

Row order. While a bench runs the log is in completion order (which depends on the
backend); the final report rewrites it sorted in job order -- the order of the
manifest's policies, then N, then episode -- through a temporary file and
``os.replace``, so the final file is the same whatever the backend, the interruptions
and the resumes (:func:`sort_rows`, :func:`write_rows`).

Locking. :class:`BenchLock` takes an exclusive ``flock`` on ``bench.lock`` and
writes its PID into it. The kernel releases the lock when its process ends, however
it ends, so a lock file left by a killed bench (its PID dead) is stale and is taken
over, with a note; a lock held by a live process is refused with its PID.
"""

from __future__ import annotations

import csv
import io
import json
import os
import socket
import sys
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from baselines.bench.jobs import COLUMNS, HEADERS

__all__ = [
    "CSV_NAME",
    "LOCK_NAME",
    "MANIFEST_NAME",
    "BenchLock",
    "LockedError",
    "ResultsError",
    "ResultsLog",
    "read_manifest",
    "read_rows",
    "row_key",
    "sort_rows",
    "write_manifest",
    "write_rows",
]

CSV_NAME = "episodes.csv"
MANIFEST_NAME = "bench.json"
LOCK_NAME = "bench.lock"


class ResultsError(ValueError):
    """A results directory that cannot be used as asked (a usage error: exit status 2 on the command line)."""


class LockedError(ResultsError):
    """Another live process holds the directory's lock."""


def row_key(row: Mapping[str, Any]) -> tuple[str, int, int]:
    """(policy, N, episode) of a row: the same key as :attr:`baselines.bench.jobs.Job.key`."""
    return str(row["policy"]), int(row["n_objects"]), int(row["episode"])


def _line(values: Iterable[Any]) -> str:
    """One CSV record as the csv module writes it (quoting as needed), newline included."""
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(list(values))
    return buf.getvalue()


def read_rows(path: str | Path, columns: Sequence[str] | None = None) -> tuple[list[dict[str, str]], int]:
    """Read an episode log, dropping a torn last line.

    Values stay the strings in the file, so rewriting them reproduces the file's
    bytes (numbers are parsed by the reports, not here). Every record is one
    physical line: no field of a row holds a newline.

    Args:
        path: The ``episodes.csv`` to read.
        columns: The expected header; None accepts every bench header
            (:data:`~baselines.bench.jobs.HEADERS`: ``COLUMNS``, ``PHYSICS_COLUMNS`` of a
            physics bench, or either without the measures added since).

    Returns:
        The rows, and how many torn lines were dropped (0 or 1).

    Raises:
        ResultsError: If the header is not ``columns`` or a line other than the
            last is malformed; the message names the file and the line.
    """
    path = Path(path)
    text = path.read_bytes().decode("utf-8", errors="replace")
    lines = text.split("\n")
    # After a clean write the text ends with "\n", so the last piece is empty; anything
    # else there is the prefix of a line whose write was cut short.
    torn = int(lines[-1] != "")
    lines = lines[:-1]
    if not lines:
        return [], torn
    header = next(csv.reader([lines[0]]))
    accepted = [list(columns)] if columns is not None else [list(h) for h in HEADERS]
    if header not in accepted:
        want = accepted[0]
        raise ResultsError(f"{path}: line 1 is not the episodes.csv header ({len(want)} columns: {want[0]}, ...)")
    columns = header
    rows = []
    for number, line in enumerate(lines[1:], start=2):
        try:
            values = next(csv.reader([line]))
        except csv.Error:
            values = []
        if len(values) != len(columns):
            if number == len(lines) and not torn:  # a last line with its newline, yet short: torn too
                torn = 1
                break
            raise ResultsError(f"{path}: line {number} has {len(values)} fields, expected {len(columns)}")
        rows.append(dict(zip(columns, values)))
    return rows, torn


def write_rows(rows: Iterable[Mapping[str, Any]], path: str | Path, columns: Sequence[str] = COLUMNS) -> None:
    """Write rows atomically: a temporary file, fsynced, then ``os.replace``."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w", newline="") as f:
        f.write(_line(columns))
        for row in rows:
            f.write(_line(row.get(c, "") for c in columns))
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def sort_rows(rows: Iterable[Mapping[str, Any]], policies: Sequence[str] = ()) -> list[Mapping[str, Any]]:
    """Rows in job order: ``policies`` order (labels; others after, by first appearance), N, episode."""
    rows = list(rows)
    order = {p: i for i, p in enumerate(dict.fromkeys([*policies, *(str(r["policy"]) for r in rows)]))}
    return sorted(rows, key=lambda r: (order[str(r["policy"])], int(r["n_objects"]), int(r["episode"])))


class ResultsLog:
    """The append-only ``episodes.csv`` of a running bench.

    Args:
        path: The CSV file.
        resume: Keep the rows already there (a torn last line dropped); otherwise
            start a new log with the header only.
        columns: The header (``episodes.columns_for(motion)``).
    """

    def __init__(self, path: str | Path, resume: bool = False, columns: Sequence[str] = COLUMNS) -> None:
        self.path = Path(path)
        self.columns = tuple(columns)
        self.rows: list[dict[str, str]] = []
        self.dropped = 0
        if resume and self.path.exists():
            self.rows, self.dropped = read_rows(self.path, self.columns)
        elif self.path.exists():
            # Starting over is the default (as before the log existed): say what it discards.
            try:
                earlier = len(read_rows(self.path)[0])
            except (ResultsError, OSError):
                earlier = 0  # not an episode log (an older format): replaced all the same
            if earlier:
                print(f"note: a new {self.path} replaces {earlier} earlier rows (--resume keeps them)", file=sys.stderr)
        # Rewrite what is kept before appending: a torn tail must not prefix the next row.
        write_rows(self.rows, self.path, self.columns)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)

    @property
    def done(self) -> set[tuple[str, int, int]]:
        """The (policy, N, episode) keys already logged."""
        return {row_key(r) for r in self.rows}

    def append(self, row: Mapping[str, Any]) -> None:
        """Append one row: a single write, flushed to disk (fsync) before returning."""
        data = _line(row.get(c, "") for c in self.columns).encode()
        while data:  # os.write may write less than asked
            data = data[os.write(self._fd, data) :]
        os.fsync(self._fd)

    def close(self) -> None:
        """Close the file (the rows already appended are on disk)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> ResultsLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def write_manifest(directory: str | Path, manifest: Mapping[str, Any]) -> None:
    """Write ``bench.json`` (what the bench runs; read back by reports and ``--resume``)."""
    path = Path(directory) / MANIFEST_NAME
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(dict(manifest), indent=2) + "\n")
    os.replace(tmp, path)


def read_manifest(directory: str | Path) -> dict[str, Any] | None:
    """The directory's ``bench.json``, or None if it has none (a results directory of an older version).

    Raises:
        ResultsError: If the file is not valid JSON.
    """
    path = Path(directory) / MANIFEST_NAME
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ResultsError(f"corrupt {path}: {e}") from None


class BenchLock:
    """An exclusive lock on a results directory (module docs, "Locking").

    Use as a context manager; :class:`LockedError` when a live process holds it.

    Args:
        directory: The results directory (created if missing).
        what: What takes the lock, for the message another process sees.
    """

    def __init__(self, directory: str | Path, what: str = "bench") -> None:
        self.path = Path(directory) / LOCK_NAME
        self.what = what
        self._fd: int | None = None
        self.stale: dict[str, Any] | None = None

    def acquire(self) -> None:
        """Take the lock, or raise :class:`LockedError` naming its holder."""
        import fcntl

        self.path.parent.mkdir(parents=True, exist_ok=True)
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = _holder(fd)
                os.close(fd)
                raise LockedError(self._busy_message(holder)) from None
            # The holder before us may have unlinked the file between our open and our
            # flock; then we hold a lock on a dead inode and must try again.
            try:
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        previous = _holder(fd)
        if previous.get("pid") and previous.get("pid") != os.getpid():
            self.stale = previous  # its process is gone (else the flock would have failed)
            print(
                f"note: took over the stale lock {self.path} of PID {previous['pid']} (no longer running)",
                file=sys.stderr,
            )
        record = {"pid": os.getpid(), "host": socket.gethostname(), "what": self.what, "started": time.time()}
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(record) + "\n").encode(), 0)
        os.fsync(fd)
        self._fd = fd

    def _busy_message(self, holder: Mapping[str, Any]) -> str:
        who = f"PID {holder['pid']}" if holder.get("pid") else "another process"
        if holder.get("host") and holder["host"] != socket.gethostname():
            who += f" on {holder['host']}"
        doing = holder.get("what", "bench")
        return (
            f"{self.path.parent} is locked by a running {doing} ({who}, lock file {self.path}); "
            "wait for it to finish or use another --out (a lock whose process has died is stale and is taken over)"
        )

    def release(self) -> None:
        """Release the lock and remove the lock file."""
        if self._fd is None:
            return
        try:
            self.path.unlink()  # before unlocking, so a waiter re-checks the inode (acquire)
        except FileNotFoundError:
            pass
        os.close(self._fd)
        self._fd = None

    def __enter__(self) -> BenchLock:
        self.acquire()
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def _holder(fd: int) -> dict[str, Any]:
    """The record in a lock file ({} if empty or unreadable)."""
    try:
        text = os.pread(fd, 4096, 0).decode()
        record = json.loads(text) if text.strip() else {}
        return record if isinstance(record, dict) else {}
    except (OSError, ValueError):
        return {}

"""Where a bench's jobs run: this process, a local process pool, or Ray.

Every backend runs :func:`baselines.bench.jobs.run_job` on each job and hands each row
to a callback the moment its episode ends (the bench appends it to the crash-safe
log, :mod:`baselines.bench.results`); completion order depends on the backend, the rows do
not (same seeds, same rows: each episode resets its env on its scene with its seed
and clears the T-graph caches first).

* ``local`` (:class:`LocalBackend`): ``workers=1`` runs in this process, more in a
  ``spawn`` process pool, one env per process.
* ``ray`` (:class:`RayBackend`, the ``ray`` extra): one Ray task per (instance,
  policy). It starts a local Ray instance with ``num_cpus=workers``, or joins a
  running cluster at ``address`` (or ``RAY_ADDRESS``). A task is retried when its
  worker dies (``max_retries``) and when it raises (``retry_exceptions``). Ray is
  imported only here and only then, so the default install stays light.

Fault injection (for the tests): ``DUAL_RETRIEVAL_FAULTS`` holds comma-separated
entries, read by the worker before each job. ``raise:MARKER`` makes the first job that
creates the file ``MARKER`` raise; ``exit:MARKER`` makes it kill its worker process;
``sleep:SECONDS`` delays every job (a wider window to kill a bench in).
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any, Protocol

from baselines.bench.jobs import Job, run_job

__all__ = [
    "BACKENDS",
    "FAULTS_ENV",
    "MAX_RETRIES",
    "Backend",
    "BackendUnavailable",
    "JobFailed",
    "LocalBackend",
    "RayBackend",
    "make_backend",
]

#: The ``--backend`` names.
BACKENDS: tuple[str, ...] = ("local", "ray")
#: Ray retries of a task whose worker died or that raised.
MAX_RETRIES = 3
#: Environment variable of the fault-injection hook (module docs).
FAULTS_ENV = "DUAL_RETRIEVAL_FAULTS"

#: The callback a backend hands each finished row to: (index of the job, row).
OnRow = Callable[[int, dict[str, Any]], None]


class BackendUnavailable(RuntimeError):
    """The backend's package is not installed (a usage error: the message says how to install it)."""


class JobFailed(RuntimeError):
    """A job failed for good (after Ray's retries); the rows finished before it are kept."""


class Backend(Protocol):
    """Runs jobs, handing each row to ``on_row`` as soon as it is finished."""

    def run(self, jobs: Sequence[Job], on_row: OnRow, bar: Any) -> None:
        """Run every job; ``bar.update()`` once per finished episode."""


def inject_faults() -> None:
    """The fault-injection hook of the tests (module docs); a no-op unless :data:`FAULTS_ENV` is set."""
    for entry in filter(None, os.environ.get(FAULTS_ENV, "").split(",")):
        kind, _, arg = entry.partition(":")
        if kind == "sleep":
            time.sleep(float(arg))
        elif kind in ("raise", "exit") and _claim(arg):
            if kind == "exit":
                os._exit(3)  # a worker dying mid-task, no cleanup
            raise RuntimeError(f"injected fault ({entry})")


def _claim(marker: str) -> bool:
    """Create ``marker`` if nobody has; True for the one process that did (atomic: O_EXCL)."""
    try:
        os.close(os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
    except FileExistsError:
        return False
    return True


def _run(job: Job) -> dict[str, Any]:
    """A job as a worker runs it: the fault hook, then the episode."""
    inject_faults()
    return run_job(job)


class LocalBackend:
    """This process (``workers=1``) or a ``spawn`` process pool of ``workers`` processes."""

    def __init__(self, workers: int = 1) -> None:
        self.workers = workers

    def run(self, jobs: Sequence[Job], on_row: OnRow, bar: Any) -> None:
        """Run the jobs; rows are handed over in completion order."""
        if self.workers <= 1:
            for i, job in enumerate(jobs):
                on_row(i, _run(job))
                bar.update()
            return
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=self.workers, mp_context=ctx) as pool:
            futures = {pool.submit(_run, job): i for i, job in enumerate(jobs)}
            try:
                for fut in as_completed(futures):
                    on_row(futures[fut], fut.result())
                    bar.update()
            except BaseException:
                # Do not run the queued jobs on the way out (the pool would wait for them).
                pool.shutdown(wait=False, cancel_futures=True)
                raise


class RayBackend:
    """One Ray task per job, on a local Ray instance or a cluster (module docs).

    Args:
        workers: CPUs of a local instance (None: all of this machine's); ignored
            when joining a cluster, whose CPUs are used.
        address: A cluster to join (``ray://...`` or ``HOST:PORT``); None reads
            ``RAY_ADDRESS``, and starts a local instance when that is unset too.
    """

    def __init__(self, workers: int | None = None, address: str | None = None) -> None:
        self.workers = workers
        self.address = address or os.environ.get("RAY_ADDRESS") or None

    def run(self, jobs: Sequence[Job], on_row: OnRow, bar: Any) -> None:
        """Submit every job, then hand rows over as :func:`ray.wait` reports them finished."""
        ray = import_ray()
        started = not ray.is_initialized()  # a caller's own session is reused, and left running
        if started:
            options: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
            options["logging_level"] = logging.WARNING
            if self.address:
                ray.init(address=self.address, **options)
            else:
                ray.init(num_cpus=self.workers, **options)
        try:
            task = ray.remote(num_cpus=1, max_retries=MAX_RETRIES, retry_exceptions=True)(_run)
            refs = {task.remote(job): i for i, job in enumerate(jobs)}
            pending = list(refs)
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for ref in done:
                    try:
                        row = ray.get(ref)
                    except ray.exceptions.RayError as e:
                        for other in pending:
                            ray.cancel(other, force=True)
                        job = jobs[refs[ref]]
                        raise JobFailed(f"episode {job.key} failed after {MAX_RETRIES} retries: {e}") from None
                    on_row(refs[ref], row)
                    bar.update()
        finally:
            if started:
                ray.shutdown()


def import_ray() -> Any:
    """The ``ray`` module, or :class:`BackendUnavailable` saying how to install it."""
    try:
        import ray
    except ImportError as e:
        raise BackendUnavailable(f'--backend ray needs Ray ({e}): pip install -e ".[ray]"') from None
    return ray


def make_backend(name: str, workers: int | None = None, address: str | None = None) -> Backend:
    """The backend ``name`` of :data:`BACKENDS`.

    Args:
        name: ``"local"`` or ``"ray"``.
        workers: Local processes (None: 1), or the CPUs of a local Ray instance
            (None: all).
        address: Ray only: the cluster to join.

    Raises:
        ValueError: For an unknown name, or ``address`` with the local backend.
        BackendUnavailable: For ``"ray"`` when Ray is not installed.
    """
    if name == "local":
        if address:
            raise ValueError("--address needs --backend ray")
        return LocalBackend(workers or 1)
    if name == "ray":
        import_ray()  # fail before any work, with the install command
        return RayBackend(workers, address)
    raise ValueError(f"unknown backend {name!r}; valid: {', '.join(BACKENDS)}")

"""Shared helpers of the benchmarks: tables, statistics, machine facts, RSS, quiet pybullet."""

from __future__ import annotations

import atexit
import contextlib
import datetime as _dt
import os
import platform
import shutil
import sys
import tempfile
import time
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

NA = "n/a"


def without_scene_banks() -> None:
    """Make every env of this process and its children sample its scenes (no scene bank).

    ``scene_bank="auto"`` reads ``$DUAL_RETRIEVAL_BANKS``; pointing it at an empty
    directory (removed at exit) keeps a bank in the user cache out of figures that
    measure sampling (``benchmarks/bank_speed.py`` measures the banks).
    """
    empty = tempfile.mkdtemp(prefix="no-scene-banks-")
    atexit.register(shutil.rmtree, empty, True)
    os.environ["DUAL_RETRIEVAL_BANKS"] = empty


def rss_mb() -> float:
    """Resident set size of this process in MiB (``VmRSS`` of /proc/self/status)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    raise RuntimeError("VmRSS not found in /proc/self/status")


def cpu_model() -> str:
    """The CPU model name from /proc/cpuinfo (or platform.processor())."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine() -> dict[str, str]:
    """Facts printed above the tables."""
    import gymnasium
    import pybullet  # noqa: F401  (version only)

    try:
        from importlib.metadata import version

        pb = version("pybullet")
        ompl = version("ompl")
    except Exception:  # pragma: no cover - metadata missing
        pb = ompl = "?"
    return {
        "date": _dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z"),
        "nproc": str(os.cpu_count()),
        "cpu": cpu_model(),
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "packages": f"gymnasium {gymnasium.__version__}, pybullet {pb}, ompl {ompl}, numpy {np.__version__}",
    }


def fmt(v: Any, digits: int = 3) -> str:
    """A table cell: floats to ``digits`` significant figures, None as n/a."""
    if v is None:
        return NA
    if isinstance(v, str):
        return v
    if isinstance(v, (bool, np.bool_)):
        return str(bool(v))
    if isinstance(v, (int, np.integer)):
        return f"{int(v):,}"
    v = float(v)
    if not np.isfinite(v):
        return NA
    if v == 0:
        return "0"
    if abs(v) >= 10**digits:
        return f"{v:,.0f}"
    return f"{v:.{digits}g}"


def ms(seconds: float | None) -> str:
    """Seconds shown as milliseconds."""
    return NA if seconds is None else fmt(1000.0 * seconds)


def us(seconds: float | None) -> str:
    """Seconds shown as microseconds."""
    return NA if seconds is None else fmt(1e6 * seconds)


def table(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    """A Markdown table; cells that are not strings go through :func:`fmt`."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for row in rows:
        lines.append("| " + " | ".join(c if isinstance(c, str) else fmt(c) for c in row) + " |")
    return "\n".join(lines)


def mean(xs: Sequence[float]) -> float | None:
    return float(np.mean(xs)) if len(xs) else None


def p95(xs: Sequence[float]) -> float | None:
    return float(np.percentile(xs, 95)) if len(xs) else None


@contextlib.contextmanager
def quiet_stdout():
    """Silence C-level stdout (pybullet prints ``argv[0]=`` on every connect)."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            try:
                yield
            finally:
                sys.stdout.flush()
                os.dup2(saved, 1)
    finally:
        os.close(saved)


#: The shelf of the scale rows (N = 40, 60): twice the default width (2.20 m), with
#: the default depth, height and arm layout. The depth stays 0.50 m because the Pandas
#: reach no deeper; a longer shelf is how a bigger store of clutter grows, and it keeps
#: the object density of the default shelf at N = 20 (N = 40) and N = 30 (N = 60).
SCALE_SHELF_WIDTH = 2.20


def scale_shelf():
    """The :class:`~dual_retrieval_env.world.scene.Shelf` of the scale rows (``SCALE_SHELF_WIDTH`` wide)."""
    from dual_retrieval_env.world.scene import Shelf

    return Shelf(width=SCALE_SHELF_WIDTH)


def sample_scene(n: int, seed: int, tries: int = 3, shelf=None):
    """A sampled scene of ``n`` objects, or (None, reason) when sampling gives up.

    Tries seeds ``seed, seed + 1000, ...`` so one unlucky draw does not hide N.
    ``shelf``: a :class:`~dual_retrieval_env.world.scene.Shelf` (the default shelf if None).
    """
    from dual_retrieval_env.world.scene import Scene

    reason = None
    for k in range(tries):
        try:
            return Scene.sample(n, np.random.default_rng(seed + 1000 * k), shelf=shelf), None
        except ValueError as e:
            reason = str(e)
    return None, reason


def vector_masks(infos: dict) -> np.ndarray:
    """(workers, A) action masks of a vector env's last step; a worker whose episode just
    ended has an empty row (its terminal info has no mask; its next step autoresets)."""
    return infos["action_mask"] & infos["_action_mask"][:, None]


def random_action(mask: np.ndarray, rng: np.random.Generator) -> int:
    """A uniformly random legal action of one env's ``mask``: ``rng.choice(np.flatnonzero(mask))``.

    Drawn as ``Generator.choice`` draws it (one ``integers(0, k)``, the same number), at a
    quarter of its cost: the throughput benchmarks time the env, not the harness.
    ``tests/test_bank.py`` checks that the two draw alike.
    """
    legal = np.flatnonzero(mask)
    return int(legal[rng.integers(len(legal))])


def random_legal(masks: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One uniformly random legal action per row of ``masks`` (0 for an empty row)."""
    return np.array([random_action(m, rng) if m.any() else 0 for m in masks])


def play_vector(envs, infos: dict, rng: np.random.Generator, seconds: float) -> tuple[int, float]:
    """Random legal actions on a vector env for ``seconds``: (live worker steps, wall s)."""
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        masks = vector_masks(infos)
        _, _, _, _, infos = envs.step(random_legal(masks, rng))
        steps += int(masks.any(axis=1).sum())
    return steps, time.perf_counter() - t0

"""Sweeps: a grid of benches from one TOML file, into one results tree with one combined report.

``dual-retrieval sweep config.toml`` runs policies x N x layouts x motion modes x
schedules x seeds. The config (``examples/sweep.toml``)::

    [sweep]
    policies = ["search", "greedy"]   # required: built-in names or ppo:PATH
    n_objects = [12, 16]              # required: positive ints
    episodes = 10                     # instances per (layout, seed, N); default 10
    seeds = [0, 1]                    # bench seeds; default [0]
    motions = ["geometric"]           # "geometric" / "planned" / "physics"; default ["planned"]
    env_ids = ["DualRetrieval-v1"]    # registered ids; default ["DualRetrieval-v1"] (async)
    schedules = ["sync", "async"]     # override each id's schedule; default: each id's own
    layouts = ["default", "wide"]     # names of layouts; default ["default"]
    time_limit = 200.0                # TAMP time limit per episode (s); default 200
    max_objects = 16                  # env object slots; default: each instance's N
    out = "results/sweep"             # default results/<config file stem>

    [layouts]                         # named layouts: robot bases [x, y] (m), robot 0 first
    wide = [[-0.40, -0.30], [0.40, -0.30]]

A layout is the scene JSON's ``robots`` list, written as ``[x, y]`` pairs; the name
``default`` is built in (``scene.DEFAULT_ROBOTS``, the bases of every bench). Every
key is checked: an unknown key, a wrong type, an unknown policy, motion mode, env
id, schedule or layout raises :class:`ConfigError` naming the field, e.g.
``sweep.n_objects[1]: expected a positive int, got 'x'`` (exit status 2 on the
command line).

Env ids and schedules. ``env_ids`` x ``schedules`` are the runs of each (layout,
motion, seed); without ``schedules`` each id runs its own (``DualRetrieval-v0``: sync,
``DualRetrieval-v1``: async). The two ids differ only in their default schedule, so
two runs that come to the same schedule would be the same bench: such a config is
refused (name one id).

Results tree. Each cell (layout, motion, schedule, seed) is an ordinary bench
directory, ``OUT/<layout>/<motion>/<schedule>/seed<seed>/`` (``episodes.csv``,
``bench.json``, reports, ``scenes/``), whose instances are sampled for its layout
from its seed, so the motion modes and schedules of a (layout, seed) share
instances. The jobs of every cell go to one backend at once. ``OUT/sweep.json``
lists the cells; ``OUT/summary.md`` holds every cell's tables, ``OUT/summary.json``
every cell's summary rows and ``OUT/episodes.csv`` every row, each with the cell's
``layout``, ``motion``, ``env_id``, ``schedule`` and ``bench_seed``
(:data:`CELL_KEYS`). Where a (layout, motion, seed) ran both schedules,
``summary.md`` ends with the paired makespan of async against sync for each policy
(:func:`~baselines.bench.paired.schedule_comparison`), also in
``OUT/paired_schedules.json``. ``dual-retrieval report OUT`` rebuilds them all.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from baselines.bench import report
from baselines.bench.backends import Backend
from baselines.bench.instances import Instance
from baselines.bench.jobs import COLUMNS, DEFAULT_ENV_ID, PHYSICS_COLUMNS, PHYSICS_KEYS, resolve_schedule
from baselines.bench.paired import schedule_comparison, schedule_markdown
from baselines.bench.results import CSV_NAME, read_rows, write_rows
from baselines.bench.runner import LoggedBench, make_jobs, run_logged, sample_instances, save_instances
from baselines.policies import registry
from dual_retrieval_env import ENV_ID, ENV_IDS
from dual_retrieval_env.env import MOTION_ALIASES, MOTIONS, SCHEDULES, resolve_motion
from dual_retrieval_env.world.scene import DEFAULT_ROBOTS, Scene, SceneObject, Shelf

__all__ = ["CELL_KEYS", "Cell", "ConfigError", "SweepConfig", "cell_dirs", "is_sweep", "load_config", "plan"]

#: The manifest of a sweep's results tree.
SWEEP_MANIFEST = "sweep.json"
#: The paired comparison of the schedules, where a (layout, motion, seed) ran both.
SCHEDULES_JSON = "paired_schedules.json"
#: Columns the combined ``episodes.csv`` puts before the bench's own.
CELL_KEYS: tuple[str, ...] = ("layout", "motion", "env_id", "schedule", "bench_seed")
#: The env of a cell that ``sweep.json`` does not name (a tree written before it did: v0's).
LEGACY_CELL = {"env_id": ENV_ID, "schedule": ENV_IDS[ENV_ID]}
#: Keys of the ``[sweep]`` table.
SWEEP_KEYS: tuple[str, ...] = (
    "policies",
    "n_objects",
    "episodes",
    "seeds",
    "motions",
    "env_ids",
    "schedules",
    "layouts",
    "time_limit",
    "max_objects",
    "out",
)
_NAME = re.compile(r"^[A-Za-z0-9_.-]+$")  # layout names become directory names


class ConfigError(ValueError):
    """A malformed sweep config; the message names the file and the field."""


@dataclass(frozen=True)
class SweepConfig:
    """A validated sweep config (module docs).

    Attributes:
        policies: Policy specs.
        n_objects: The N values.
        episodes: Instances per (layout, seed, N).
        seeds: Bench seeds.
        motions: Motion modes.
        runs: The (env id, schedule) of each bench of a (layout, motion, seed):
            ``env_ids`` x ``schedules``, each schedule resolved (module docs).
        layouts: Layout name -> robot bases, in the order of ``sweep.layouts``.
        time_limit: TAMP time limit per episode (s).
        max_objects: Env object slots (None: each instance's N).
        out: The results tree.
    """

    policies: tuple[str, ...]
    n_objects: tuple[int, ...]
    episodes: int
    seeds: tuple[int, ...]
    motions: tuple[str, ...]
    runs: tuple[tuple[str, str], ...]
    layouts: dict[str, tuple[tuple[float, float], ...]]
    time_limit: float
    max_objects: int | None
    out: Path


@dataclass
class Cell:
    """One (layout, motion, env id, schedule, seed) bench of a sweep and its directory."""

    layout: str
    motion: str
    env_id: str
    schedule: str
    seed: int
    bench: LoggedBench

    @property
    def out(self) -> Path:
        """The cell's bench directory."""
        return self.bench.out

    def keys(self) -> dict[str, Any]:
        """The cell's :data:`CELL_KEYS` values."""
        return {
            "layout": self.layout,
            "motion": self.motion,
            "env_id": self.env_id,
            "schedule": self.schedule,
            "bench_seed": self.seed,
        }


def load_config(path: str | Path) -> SweepConfig:
    """Read and validate a sweep config (module docs).

    Raises:
        ConfigError: If the file cannot be read, is not TOML, or a field is wrong.
    """
    path = Path(path)
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib
    try:
        data = tomllib.loads(path.read_text())
    except OSError as e:
        raise ConfigError(f"cannot read sweep config {path}: {e.strerror or e}") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML: {e}") from None
    try:
        return _validate(data, path)
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from None


def _validate(data: dict[str, Any], path: Path) -> SweepConfig:
    _known(data, ("sweep", "layouts"), "")
    sweep = data.get("sweep")
    if not isinstance(sweep, dict):
        raise ConfigError("sweep: missing [sweep] table" if sweep is None else "sweep: expected a table")
    _known(sweep, SWEEP_KEYS, "sweep.")
    for key in ("policies", "n_objects"):
        if key not in sweep:
            raise ConfigError(f"sweep.{key}: missing (required)")
    policies = _items(sweep, "policies", "policy specs", _policy, None)
    try:
        registry.check_labels(list(policies))
    except ValueError as e:
        raise ConfigError(f"sweep.policies: {e}") from None
    n_objects = _items(sweep, "n_objects", "positive ints", _positive_int, None)
    seeds = _items(sweep, "seeds", "non-negative ints", _seed, [0])
    motions = _items(sweep, "motions", "motion modes", _motion, ["planned"])
    runs = _runs(sweep)
    defined = _layouts(data.get("layouts", {}))
    names = _items(sweep, "layouts", "layout names", _layout_name(defined), ["default"])
    episodes = _positive_int(sweep.get("episodes", 10), "sweep.episodes")
    time_limit = _positive_number(sweep.get("time_limit", 200.0), "sweep.time_limit")
    max_objects = sweep.get("max_objects")
    if max_objects is not None:
        _positive_int(max_objects, "sweep.max_objects")
        if max_objects < max(n_objects):
            raise ConfigError(f"sweep.max_objects: {max_objects} is smaller than the largest N ({max(n_objects)})")
    out = sweep.get("out", f"results/{path.stem}")
    if not isinstance(out, str) or not out:
        raise ConfigError(f"sweep.out: expected a directory path (a string), got {out!r}")
    return SweepConfig(
        policies,
        n_objects,
        episodes,
        seeds,
        motions,
        runs,
        {n: defined[n] for n in names},
        time_limit,
        max_objects,
        Path(out),
    )


def _known(table: dict[str, Any], keys: Sequence[str], prefix: str) -> None:
    for key in table:
        if key not in keys:
            raise ConfigError(f"{prefix}{key}: unknown key (expected one of: {', '.join(keys)})")


def _items(table: dict[str, Any], key: str, what: str, check: Callable[[Any, str], Any], default: Any) -> tuple:
    """``table[key]`` as a tuple of checked, distinct items (``default`` if absent)."""
    value = table.get(key, default)
    if not isinstance(value, list) or not value:
        raise ConfigError(f"sweep.{key}: expected a non-empty list of {what}, got {value!r}")
    items = tuple(check(v, f"sweep.{key}[{i}]") for i, v in enumerate(value))
    for i, item in enumerate(items):
        if item in items[:i]:
            raise ConfigError(f"sweep.{key}[{i}]: {value[i]!r} is listed twice")
    return items


def _positive_int(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ConfigError(f"{name}: expected a positive int, got {value!r}")
    return value


def _seed(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ConfigError(f"{name}: expected a non-negative int, got {value!r}")
    return value


def _positive_number(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
        raise ConfigError(f"{name}: expected a positive number, got {value!r}")
    return float(value)


def _policy(value: Any, name: str) -> str:
    if not isinstance(value, str):
        raise ConfigError(f"{name}: expected a policy name (a string), got {value!r}")
    try:
        return registry.check_policy(value)
    except ValueError as e:
        raise ConfigError(f"{name}: {e}") from None


def _motion(value: Any, name: str) -> str:
    if value in MOTION_ALIASES:  # a former name: warns, and the results say the current one
        return resolve_motion(value)
    if value not in MOTIONS:
        raise ConfigError(f"{name}: unknown motion mode {value!r}; valid: {', '.join(MOTIONS)}")
    return value


def _env_id(value: Any, name: str) -> str:
    if value not in ENV_IDS:
        raise ConfigError(f"{name}: unknown env id {value!r}; valid: {', '.join(ENV_IDS)}")
    return value


def _schedule(value: Any, name: str) -> str:
    if value not in SCHEDULES:
        raise ConfigError(f"{name}: unknown schedule {value!r}; valid: {', '.join(SCHEDULES)}")
    return value


def _runs(sweep: dict[str, Any]) -> tuple[tuple[str, str], ...]:
    """``env_ids`` x ``schedules`` as (env id, resolved schedule); two runs of one schedule are refused."""
    env_ids = _items(sweep, "env_ids", "env ids", _env_id, [DEFAULT_ENV_ID])
    schedules = _items(sweep, "schedules", "schedules", _schedule, [None]) if "schedules" in sweep else (None,)
    runs: dict[str, str] = {}  # schedule -> the env id that runs it
    for env_id in env_ids:
        for schedule in schedules:
            resolved = resolve_schedule(env_id, schedule)
            if resolved in runs:
                raise ConfigError(
                    f"sweep.env_ids: {runs[resolved]} and {env_id} would both run schedule {resolved!r}, the same "
                    "bench (the ids differ only in their default schedule); list one of them"
                )
            runs[resolved] = env_id
    return tuple((env_id, schedule) for schedule, env_id in runs.items())


def _layout_name(defined: dict[str, Any]) -> Callable[[Any, str], str]:
    def check(value: Any, name: str) -> str:
        if not isinstance(value, str) or value not in defined:
            raise ConfigError(f"{name}: unknown layout {value!r}; defined: {', '.join(defined)}")
        return value

    return check


def _layouts(table: Any) -> dict[str, tuple[tuple[float, float], ...]]:
    """The ``[layouts]`` table, validated as scenes' ``robots``, after the built-in ``default``."""
    if not isinstance(table, dict):
        raise ConfigError(f"layouts: expected a table of name = [[x, y], ...], got {table!r}")
    out = {"default": tuple(DEFAULT_ROBOTS)}
    for name, bases in table.items():
        field = f"layouts.{name}"
        if name == "default":
            raise ConfigError(f"{field}: 'default' is built in ({list(map(list, DEFAULT_ROBOTS))}); use another name")
        if not _NAME.match(name):
            raise ConfigError(f"{field}: a layout name may hold only letters, digits, '_', '-' and '.'")
        ok = isinstance(bases, list) and all(
            isinstance(b, list)
            and len(b) == 2
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in b)
            for b in bases
        )
        if not ok or len(bases) != 2:
            raise ConfigError(f"{field}: expected two robot bases [[x, y], [x, y]] (m), got {bases!r}")
        robots = tuple((float(x), float(y)) for x, y in bases)
        try:  # the scene's own checks: bases outside the shelf, far enough apart
            Scene(Shelf(), robots, (SceneObject(0.0, 0.25, 0.03, 0.2),), 0)
        except ValueError as e:
            raise ConfigError(f"{field}: {e}") from None
        out[name] = robots
    return out


def plan(config: SweepConfig, out: Path) -> list[Cell]:
    """The cells of the grid, layouts x seeds x motions x runs in config order, with their jobs.

    Raises:
        ValueError: If a layout's scenes cannot be sampled, or the env refuses a
            (motion, schedule) (the message says why).
    """
    cells = []
    for layout, robots in config.layouts.items():
        for seed in config.seeds:
            instances: list[Instance] = sample_instances(config.n_objects, config.episodes, seed, robots)
            for motion in config.motions:
                for env_id, schedule in config.runs:
                    jobs = make_jobs(
                        config.policies, instances, motion, config.time_limit, config.max_objects, env_id, schedule
                    )
                    title = (
                        f"layout {layout}, {env_id} ({schedule}), {motion} motion, seed {seed}, "
                        f"time limit {config.time_limit:g} s"
                    )
                    where = out / layout / motion / schedule / f"seed{seed}"
                    bench = LoggedBench(where, jobs, {"title": title, "seed": seed})
                    cells.append(Cell(layout, motion, env_id, schedule, seed, bench))
    return cells


def save_scenes(cells: Sequence[Cell]) -> None:
    """Write every cell's scenes under its ``scenes/``."""
    for cell in cells:
        save_instances(list({j.instance.name: j.instance for j in cell.bench.jobs}.values()), cell.out / "scenes")


def run(config: SweepConfig, cells: Sequence[Cell], out: Path, backend: Backend, resume: bool, progress: bool) -> int:
    """Write ``sweep.json``, then run every cell's jobs on one backend (:func:`~baselines.bench.runner.run_logged`).

    Returns:
        How many episodes ran.
    """
    manifest = {
        "policies": [registry.policy_label(p) for p in config.policies],
        "n_objects": list(config.n_objects),
        "episodes": config.episodes,
        "seeds": list(config.seeds),
        "motions": list(config.motions),
        "runs": [{"env_id": env_id, "schedule": schedule} for env_id, schedule in config.runs],
        "layouts": {name: [list(b) for b in bases] for name, bases in config.layouts.items()},
        "time_limit": config.time_limit,
        "max_objects": config.max_objects,
        "cells": [{**c.keys(), "dir": c.out.relative_to(out).as_posix()} for c in cells],
    }
    (out / SWEEP_MANIFEST).write_text(json.dumps(manifest, indent=2) + "\n")
    return run_logged([c.bench for c in cells], backend, resume, progress)


def is_sweep(directory: str | Path) -> bool:
    """Whether ``directory`` is a sweep's results tree (it has ``sweep.json``)."""
    return (Path(directory) / SWEEP_MANIFEST).is_file()


def _manifest(root: Path) -> dict[str, Any]:
    try:
        return json.loads((root / SWEEP_MANIFEST).read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ConfigError(f"cannot read {root / SWEEP_MANIFEST}: {e}") from None


def cell_dirs(root: str | Path) -> list[Path]:
    """The cell directories a sweep's ``sweep.json`` lists."""
    root = Path(root)
    return [root / c["dir"] for c in _manifest(root)["cells"]]


def rebuild(root: str | Path) -> str:
    """Rebuild every cell's reports, then the combined ``summary.md``, ``summary.json`` and ``episodes.csv``.

    A cell with no finished episode yet (an interrupted sweep) is listed as such. Where
    a (layout, motion, seed) has cells of both schedules, the combined report ends with
    their paired comparison (module docs), written to :data:`SCHEDULES_JSON` too.

    Returns:
        The combined Markdown.
    """
    root = Path(root)
    manifest = _manifest(root)
    runs = ", ".join(f"{r['env_id']} ({r['schedule']})" for r in manifest.get("runs", [LEGACY_CELL]))
    lines = [
        f"# Sweep: {', '.join(manifest['policies'])}; N = {', '.join(map(str, manifest['n_objects']))}; "
        f"{manifest['episodes']} episodes per N",
        "",
        f"Layouts {', '.join(manifest['layouts'])} x motions {', '.join(manifest['motions'])} x runs {runs} x seeds "
        f"{', '.join(map(str, manifest['seeds']))}. Each cell is a bench directory (its own summary.md, "
        "paired.json and plots) under this one.",
        "",
    ]
    summaries: list[dict[str, Any]] = []
    rows: list[dict[str, Any]] = []
    groups: dict[tuple, list[dict[str, Any]]] = {}  # (layout, motion, seed) -> parsed rows, for the schedules
    for cell in manifest["cells"]:
        keys = {k: cell.get(k, LEGACY_CELL.get(k)) for k in CELL_KEYS}
        cell_dir = root / cell["dir"]
        if not (cell_dir / CSV_NAME).is_file() or not read_rows(cell_dir / CSV_NAME)[0]:
            lines += [f"## {cell['dir']}: no finished episode yet", ""]
            continue
        lines.append(report.rebuild(cell_dir).replace("## ", f"## {cell['dir']}: ", 1))
        summaries += [{**keys, **s} for s in json.loads((cell_dir / "summary.json").read_text())]
        rows += [{**keys, **r} for r in read_rows(cell_dir / CSV_NAME)[0]]
        group = groups.setdefault((keys["layout"], keys["motion"], keys["bench_seed"]), [])
        group += [{**keys, **r} for r in report.read_csv(cell_dir / CSV_NAME)]
    paired = _schedules_section(groups, lines)
    table = "\n".join(lines)
    (root / "summary.md").write_text(table)
    report.write_summary_json(summaries, root / "summary.json")
    (root / SCHEDULES_JSON).write_text(json.dumps(paired, indent=2) + "\n")
    physics = any(k in r for r in rows for k in PHYSICS_KEYS)  # physics cells' columns kept (blank elsewhere)
    write_rows(rows, root / CSV_NAME, CELL_KEYS + (PHYSICS_COLUMNS if physics else COLUMNS))
    return table


def _schedules_section(groups: dict[tuple, list[dict[str, Any]]], lines: list[str]) -> list[dict[str, Any]]:
    """Append the paired async-against-sync tables of the groups that ran both; return their rows.

    The cells of one (layout, motion, seed) share their instances, so an (N, episode)
    names one scene in both schedules' rows.
    """
    paired = []
    for (layout, motion, seed), group in groups.items():
        comparison = schedule_comparison(group)
        if comparison:
            lines += [f"## {layout}/{motion}/seed{seed}: async against sync", "", schedule_markdown(comparison)]
            paired += [{"layout": layout, "motion": motion, "bench_seed": seed, **c} for c in comparison]
    return paired

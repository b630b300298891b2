"""Benchmark reports: per-episode CSV, summary JSON, the paper's tables, plots.

``summary.md`` follows the layout of the paper's Tables I and II: one row per
measure, one column per (N, policy), each cell ``mean (std)``. Standard deviations
are population standard deviations (``ddof=0``) over the episodes.

Solved instances. A failed episode stops early, so its makespan, turn-takings and
relocations are those of a partial run; averaged in, they would make a policy that
fails look faster, and the means could disagree in sign with the paired comparison
(:mod:`baselines.bench.paired`), which uses instances both policies solved. The rows of
:data:`SOLVED_ROWS` are therefore means over the solved episodes (``success`` = 1)
and say so in their label; ``summary.json`` carries both, ``<key>_mean`` over all
episodes and ``<key>_solved_mean`` over the ``solved`` ones (None when none was).

The schedule's measures. Rows that carry ``makespan_lower_bound``, ``idle_fraction``
and ``conflict_delay`` (every bench since they were recorded) add the rows of
:data:`SCHEDULE_ROWS`: the bound, the gap of the makespan to it
(``makespan / makespan_lower_bound - 1`` per episode, :data:`BOUND_GAP`), the idle arm
time and the delay the arm-against-arm conflicts cost, all over the solved episodes.

Comparisons of a learned allocator with the baselines on the same seeds
(:mod:`agents.evaluate`) are reported here too: :func:`summarize_episodes` and
:func:`comparison_table`, by the same solved-instances rule.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from baselines.bench.jobs import COLUMNS, EXTRA_KEYS, METRIC_KEYS, PHYSICS_COLUMNS, PHYSICS_KEYS, SCHEDULE_KEYS
from baselines.bench.paired import paired_comparison, paired_markdown
from baselines.bench.results import CSV_NAME, ResultsError, read_manifest, read_rows, sort_rows, write_rows
from dual_retrieval_env.mmas.schedule import bound_gap

#: Summarised columns: every numeric metric of the env, then the runner's extras.
SUMMARY_KEYS: tuple[str, ...] = METRIC_KEYS + EXTRA_KEYS
#: The gap of an episode's makespan to its lower bound, ``makespan / makespan_lower_bound - 1``:
#: a measure the reports derive from the schedule's columns (:data:`SCHEDULE_KEYS`).
BOUND_GAP = "bound_gap"

#: Label suffix of the rows averaged over solved episodes only.
SOLVED_LABEL = ", mean over solved"

#: Rows of the paper's Tables I/II: (label, summary key, scale, show std). Keys
#: ending in ``_solved`` are means over the solved episodes (module docs).
TABLE_ROWS: tuple[tuple[str, str, float, bool], ...] = (
    ("#turn-taking" + SOLVED_LABEL, "turn_takings_solved", 1.0, True),
    ("Turn-taking rate (%)" + SOLVED_LABEL, "turn_taking_rate_solved", 100.0, True),
    ("#objects relocated" + SOLVED_LABEL, "relocated_solved", 1.0, True),
    ("Success rate (%)", "success_in_time", 100.0, False),
    ("#replanning", "replans", 1.0, False),
    ("TAMP time (s)", "tamp_time", 1.0, True),
    ("TAMP time per task (s)", "tamp_time_per_task", 1.0, True),
    ("Execution time (makespan, s)" + SOLVED_LABEL, "makespan_solved", 1.0, True),
)

#: Rows a physics bench adds (``motion="physics"``): the simulated execution time beside
#: the planned makespan, and what the simulation did to the clutter (per episode).
PHYSICS_ROWS: tuple[tuple[str, str, float, bool], ...] = (
    ("Execution time (physics, s)" + SOLVED_LABEL, "execution_time_solved", 1.0, True),
    ("#drops", "drops", 1.0, True),
    ("#displaced objects", "displaced", 1.0, True),
    ("#toppled objects", "toppled", 1.0, True),
)

#: Rows of the schedule's measures, when the rows have them (a results directory written
#: before they were recorded has not): how far each makespan is from what no schedule of
#: the same tasks can beat, and where the time went.
SCHEDULE_ROWS: tuple[tuple[str, str, float, bool], ...] = (
    ("Makespan lower bound (s)" + SOLVED_LABEL, "makespan_lower_bound_solved", 1.0, True),
    ("Gap to the bound (%)" + SOLVED_LABEL, f"{BOUND_GAP}_solved", 100.0, True),
    ("Idle arm time (%)" + SOLVED_LABEL, "idle_fraction_solved", 100.0, True),
    ("Conflict delay (s)" + SOLVED_LABEL, "conflict_delay_solved", 1.0, True),
)

#: Plots of the paper's Figs. 6 and 7: (file stem, summary key, scale, y label).
PLOTS: tuple[tuple[str, str, float, str], ...] = (
    ("turn_taking_rate", "turn_taking_rate_solved", 100.0, "Turn-taking rate (%), solved"),
    ("makespan", "makespan_solved", 1.0, "Makespan (s), solved"),
    ("tamp_time", "tamp_time", 1.0, "TAMP time (s)"),
)


def write_csv(rows: Sequence[dict[str, Any]], path: str | Path) -> None:
    """Write the per-episode rows atomically (:mod:`baselines.bench.results`), with the columns of
    :data:`COLUMNS`, or :data:`~baselines.bench.jobs.PHYSICS_COLUMNS` if every row has the physics keys."""
    physics = bool(rows) and all(k in r for r in rows for k in PHYSICS_KEYS)
    write_rows(rows, path, PHYSICS_COLUMNS if physics else COLUMNS)


def summarize(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Mean and std of every numeric column per (policy, N), in row order.

    Returns:
        Rows with ``policy``, ``n_objects``, ``episodes``, ``solved`` and, for every
        key of :data:`SUMMARY_KEYS` (and of the schedule's and physics columns the rows
        have, with :data:`BOUND_GAP` beside the schedule's), ``<key>_mean`` /
        ``<key>_std`` over all episodes and ``<key>_solved_mean`` /
        ``<key>_solved_std`` over the solved ones (None when no episode of the group
        was solved).
    """
    groups: dict[tuple[str, int], list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault((row["policy"], row["n_objects"]), []).append(row)
    out = []
    for (policy, n), group in groups.items():
        group = [_with_bound_gap(r) for r in group]
        solved = [r for r in group if is_solved(r)]
        entry: dict[str, Any] = {"policy": policy, "n_objects": n, "episodes": len(group), "solved": len(solved)}
        extra = tuple(k for k in SCHEDULE_KEYS + (BOUND_GAP,) + PHYSICS_KEYS if all(k in r for r in group))
        for key in SUMMARY_KEYS + extra:
            entry.update(_mean_std(group, key, key))
            entry.update(_mean_std(solved, key, f"{key}_solved"))
        out.append(entry)
    return out


def _with_bound_gap(row: dict[str, Any]) -> dict[str, Any]:
    """The row with its :data:`BOUND_GAP` if it has a lower bound
    (:func:`~dual_retrieval_env.mmas.schedule.bound_gap`)."""
    if "makespan_lower_bound" not in row:
        return row
    return {**row, BOUND_GAP: bound_gap(float(row["makespan"]), float(row["makespan_lower_bound"]))}


def is_solved(row: dict[str, Any]) -> bool:
    """Whether an episode row took the target out (the rule :mod:`baselines.bench.paired` pairs on)."""
    return bool(int(row["success"]))


def _mean_std(rows: Sequence[dict[str, Any]], key: str, name: str) -> dict[str, float | None]:
    """``{name_mean, name_std}`` of column ``key`` (None for no rows)."""
    if not rows:
        return {f"{name}_mean": None, f"{name}_std": None}
    values = np.array([float(r[key]) for r in rows])
    return {f"{name}_mean": float(values.mean()), f"{name}_std": float(values.std())}


def write_summary_json(summary: Sequence[dict[str, Any]], path: str | Path) -> None:
    """Write the summary rows as a JSON list."""
    Path(path).write_text(json.dumps(list(summary), indent=2))


def _cell(entry: dict[str, Any] | None, key: str, scale: float, with_std: bool) -> str:
    if entry is None or entry[key + "_mean"] is None:
        return "-"
    mean = f"{entry[key + '_mean'] * scale:.3g}"
    return f"{mean} ({entry[key + '_std'] * scale:.3g})" if with_std else mean


def markdown_table(summary: Sequence[dict[str, Any]], title: str = "") -> str:
    """The paper's Table I/II layout: measures x (N, policy), ``mean (std)``."""
    policies = list(dict.fromkeys(e["policy"] for e in summary))
    ns = sorted({e["n_objects"] for e in summary})
    index = {(e["policy"], e["n_objects"]): e for e in summary}
    episodes = sorted({e["episodes"] for e in summary})
    solved = ", ".join(f"{e['solved']}/{e['episodes']}" for n in ns for p in policies if (e := index.get((p, n))))
    header = ["Measure"] + [f"N={n} {p}" for n in ns for p in policies]
    lines = []
    if title:
        lines += [f"## {title}", ""]
    lines.append(
        f"Episodes per cell: {', '.join(map(str, episodes))}. Cells are mean (std); rows marked "
        f"'{SOLVED_LABEL[2:]}' average the solved episodes only (solved per cell: {solved})."
    )
    lines += ["", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    scheduled = SCHEDULE_ROWS if all(f"{BOUND_GAP}_mean" in e for e in summary) else ()
    physics = PHYSICS_ROWS if all("execution_time_mean" in e for e in summary) else ()
    for label, key, scale, with_std in TABLE_ROWS + scheduled + physics:
        cells = [_cell(index.get((p, n)), key, scale, with_std) for n in ns for p in policies]
        lines.append("| " + " | ".join([label] + cells) + " |")
    return "\n".join(lines) + "\n"


def plot_summary(summary: Sequence[dict[str, Any]], out_dir: str | Path) -> list[Path]:
    """Grouped bar charts with std error bars per policy and N (paper Figs. 6/7).

    Returns:
        The PNG files written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    policies = list(dict.fromkeys(e["policy"] for e in summary))
    ns = sorted({e["n_objects"] for e in summary})
    index = {(e["policy"], e["n_objects"]): e for e in summary}
    width = 0.8 / max(len(policies), 1)
    written = []
    for stem, key, scale, ylabel in PLOTS:
        fig, ax = plt.subplots(figsize=(1.6 + 1.4 * len(ns) * max(len(policies), 1) / 2, 3.6))
        for k, policy in enumerate(policies):
            entries = [index.get((policy, n)) for n in ns]
            mean = [e[f"{key}_mean"] * scale if e and e[f"{key}_mean"] is not None else np.nan for e in entries]
            std = [e[f"{key}_std"] * scale if e and e[f"{key}_std"] is not None else 0.0 for e in entries]
            x = np.arange(len(ns)) + (k - (len(policies) - 1) / 2) * width
            ax.bar(x, mean, width, yerr=std, capsize=3, label=policy)
        ax.set_xticks(np.arange(len(ns)), [f"N = {n}" for n in ns])
        ax.set_ylabel(ylabel)
        ax.legend(
            fontsize="small", ncols=min(len(policies), 4), loc="lower center", bbox_to_anchor=(0.5, 1.0), frameon=False
        )
        ax.grid(axis="y", alpha=0.3)
        fig.tight_layout()
        path = Path(out_dir) / f"{stem}.png"
        fig.savefig(path, dpi=120)
        plt.close(fig)
        written.append(path)
    return written


def write_reports(rows: Sequence[dict[str, Any]], out_dir: str | Path, title: str = "") -> str:
    """Write episodes.csv, then the summaries of :func:`write_summaries`.

    Returns:
        The Markdown of summary.md.
    """
    write_csv(rows, Path(out_dir) / CSV_NAME)
    return write_summaries(rows, out_dir, title)


def rebuild(out_dir: str | Path) -> str:
    """Rebuild a results directory's reports from its ``episodes.csv`` (``dual-retrieval report``).

    The log is read (a torn last line dropped), sorted in job order -- the policies
    of ``bench.json``, then N, then episode -- and rewritten atomically, so the final
    CSV is the same however the bench ran; then the summaries are written from it.

    Returns:
        The Markdown of summary.md.

    Raises:
        ResultsError: If the directory has no ``episodes.csv``, no finished episode
            in it, or a malformed line (the message names it).
    """
    out_dir = Path(out_dir)
    manifest = read_manifest(out_dir) or {}
    path = out_dir / CSV_NAME
    if not path.is_file():
        raise ResultsError(f"no {CSV_NAME} in {out_dir}")
    raw, _ = read_rows(path)
    if not raw:
        raise ResultsError(f"{path} holds no finished episode")
    raw = sort_rows(raw, manifest.get("policies", ()))
    write_rows(raw, path, list(raw[0]))  # the header read (a physics bench has more columns)
    rows = [{k: _parse(v) for k, v in r.items()} for r in raw]
    return write_summaries(rows, out_dir, manifest.get("title", ""))


def write_summaries(rows: Sequence[dict[str, Any]], out_dir: str | Path, title: str = "") -> str:
    """Write summary.json, paired.json, summary.md and the plots of the rows.

    Returns:
        The Markdown of summary.md: the paper's table, then the paired makespan
        comparison of :mod:`baselines.bench.paired` (and, for a physics bench, the paired
        simulated execution time, also in paired_execution_time.json).
    """
    out_dir = Path(out_dir)
    summary = summarize(rows)
    write_summary_json(summary, out_dir / "summary.json")
    paired = paired_comparison(rows)
    (out_dir / "paired.json").write_text(json.dumps(paired, indent=2))
    table = markdown_table(summary, title)
    if paired:
        table += "\n" + paired_markdown(paired)
    if rows and all("execution_time" in r for r in rows):  # a physics bench: the simulated time paired too
        executed = paired_comparison(rows, key="execution_time")
        (out_dir / "paired_execution_time.json").write_text(json.dumps(executed, indent=2))
        if executed:
            table += "\n" + paired_markdown(executed, key="execution_time")
    (out_dir / "summary.md").write_text(table)
    plot_summary(summary, out_dir)
    return table


def read_csv(path: str | Path) -> list[dict[str, Any]]:
    """Read an episodes CSV back (numbers parsed, a torn last line dropped) for re-reporting."""
    return [{k: _parse(v) for k, v in row.items()} for row in read_rows(path)[0]]


def _parse(v: str) -> Any:
    for cast in (int, float):
        try:
            return cast(v)
        except ValueError:
            pass
    return v


# -- comparisons of a learner with the baselines (agents.evaluate) -----------------------
def summarize_episodes(rows: Sequence[Mapping[str, Any]]) -> dict[str, float | None]:
    """Means over episode rows: outcome measures over the solved ones (module docs, "Solved instances").

    Returns:
        ``episodes``, ``solved``, ``success_rate``, ``invalid_actions`` and
        ``decision_ms`` over all episodes; ``makespan`` (and ``makespan_std``),
        ``turn_taking_rate`` and ``relocated`` over the solved episodes (None when
        none was solved); ``makespan_all``, the makespan mean over all episodes.
    """
    col = {k: np.array([r[k] for r in rows], dtype=float) for k in rows[0]}
    ok = col["success"] > 0
    solved = {k: v[ok] for k, v in col.items()}

    def mean(v: np.ndarray) -> float | None:
        return float(v.mean()) if v.size else None

    return {
        "episodes": len(rows),
        "solved": int(ok.sum()),
        "makespan": mean(solved["makespan"]),
        "makespan_std": float(solved["makespan"].std()) if ok.any() else None,
        "makespan_all": float(col["makespan"].mean()),
        "turn_taking_rate": mean(solved["turn_taking_rate"]),
        "success_rate": float(col["success"].mean()),
        "relocated": mean(solved["relocated"]),
        "invalid_actions": int(col["invalid_actions"].sum()),
        "decision_ms": 1e3 * float(col["decision_time"].mean()),
    }


def comparison_table(results: Mapping[str, Mapping[str, Any]], reference: str | None = "ppo") -> str:
    """A Markdown table of :func:`agents.evaluate.compare`'s results; with a paired win rate against ``reference``."""
    ref = results.get(reference, {}).get("rows") if reference else None
    head = (
        "| policy | makespan (s), mean over solved | turn-taking rate, solved | success | tasks, solved "
        "| decision (ms) |"
    )
    lines = [head + (f" {reference} better / tied (both solved) |" if ref else ""), "|" + "---|" * (6 + bool(ref))]
    for name, res in results.items():
        s = res["summary"]
        line = (
            f"| {name} | {_num(s['makespan'])} ± {_num(s['makespan_std'])} | {_num(s['turn_taking_rate'], 3)} "
            f"| {s['success_rate']:.2f} | {_num(s['relocated'])} | {s['decision_ms']:.2f} |"
        )
        if ref:
            line += " — |" if name == reference else f" {_paired_rates(ref, res['rows'])} |"
        lines.append(line)
    return "\n".join(lines)


def _num(v: float | None, digits: int = 2) -> str:
    """A table number, "-" when there is none (no solved episode)."""
    return "-" if v is None else f"{v:.{digits}f}"


def _paired_rates(ref: Sequence[Mapping[str, Any]], rows: Sequence[Mapping[str, Any]]) -> str:
    """ "better / tied" rates of ``ref`` over the seeds both solved (as :mod:`baselines.bench.paired`)."""
    other = {r["seed"]: r for r in rows}
    pairs = [
        (r["makespan"], other[r["seed"]]["makespan"])
        for r in ref
        if r["success"] and r["seed"] in other and other[r["seed"]]["success"]
    ]
    if not pairs:
        return "- / -"
    a, b = np.array(pairs).T
    return f"{np.mean(a < b - 1e-9):.2f} / {np.mean(np.abs(a - b) <= 1e-9):.2f}"

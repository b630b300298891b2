"""Bench reports average outcome measures over solved episodes, as the paired test does.

Synthetic rows: policy "a" solves both instances slowly, policy "b" solves one fast
and fails the other after a short partial run. Over all episodes b would look
faster on the failure alone; over solved instances the means and the paired
comparison agree.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from agents import evaluate as agents_evaluate
from baselines.bench import report
from baselines.bench.jobs import LATER_KEYS, PHYSICS_COLUMNS, SCHEDULE_KEYS
from baselines.bench.paired import paired_comparison
from baselines.bench.results import write_rows
from baselines.bench.runner import COLUMNS


def _row(policy: str, episode: int, makespan: float, success: int) -> dict:
    row = {k: 0 for k in COLUMNS}
    row.update(
        policy=policy,
        n_objects=8,
        episode=episode,
        seed=episode,
        scene=f"s{episode}",
        allocation="[]",
        makespan=makespan,
        success=success,
        success_in_time=success,
        relocated=3 if success else 1,
        turn_takings=2 if success else 0,
        turn_taking_rate=1.0 if success else 0.0,
    )
    return row


ROWS = [_row("a", 0, 10.0, 1), _row("a", 1, 10.0, 1), _row("b", 0, 11.0, 1), _row("b", 1, 1.0, 0)]


def test_summary_means_are_over_solved_episodes():
    a, b = report.summarize(ROWS)
    assert (a["solved"], b["solved"]) == (2, 1)
    assert b["makespan_mean"] == pytest.approx(6.0)  # all episodes, failure included
    assert b["makespan_solved_mean"] == pytest.approx(11.0)
    assert b["relocated_solved_mean"] == 3.0 and b["turn_taking_rate_solved_mean"] == 1.0
    # The solved means agree in sign with the paired comparison (a is faster).
    (c,) = paired_comparison(ROWS, reference="a")
    assert c["reduction_pct"] > 0
    assert a["makespan_solved_mean"] < b["makespan_solved_mean"]


def test_summary_md_labels_and_uses_solved_means(tmp_path):
    md = report.markdown_table(report.summarize(ROWS))
    line = next(x for x in md.splitlines() if x.startswith("| Execution time"))
    assert "mean over solved" in line
    assert line.split("|")[2:4] == [" 10 (0) ", " 11 (0) "]
    assert "solved per cell: 2/2, 1/2" in md


def test_no_solved_episode_gives_no_mean(tmp_path):
    rows = [_row("b", 0, 1.0, 0)]
    (entry,) = report.summarize(rows)
    assert entry["makespan_solved_mean"] is None
    md = report.markdown_table([entry])
    assert next(x for x in md.splitlines() if x.startswith("| Execution time")).endswith("| - |")
    report.write_summary_json([entry], tmp_path / "s.json")
    assert json.loads((tmp_path / "s.json").read_text())[0]["makespan_solved_mean"] is None


def _agent_rows(spec):
    return [
        {
            "seed": s,
            "makespan": m,
            "turn_taking_rate": 0.5,
            "success": ok,
            "relocated": 2,
            "steps": 2,
            "invalid_actions": 0,
            "decision_time": 0.0,
        }
        for s, (m, ok) in enumerate(spec)
    ]


def test_agents_summary_and_paired_rate_use_solved_episodes():
    slow, fast_fail = _agent_rows([(10.0, True), (10.0, True)]), _agent_rows([(11.0, True), (1.0, False)])
    s = agents_evaluate.summarize(fast_fail)
    assert s["solved"] == 1 and s["makespan"] == 11.0 and s["makespan_all"] == 6.0
    results = {
        "ppo": {"summary": agents_evaluate.summarize(slow), "rows": slow},
        "b": {"summary": s, "rows": fast_fail},
    }
    md = agents_evaluate.markdown_table(results, "ppo")
    assert "mean over solved" in md and "(both solved)" in md
    # ppo is faster on the one seed both solved: win rate 1, not 0.5
    assert md.splitlines()[-1].endswith("| 1.00 / 0.00 |")
    assert np.isclose(agents_evaluate.summarize(slow)["makespan"], 10.0)


def test_physics_columns_and_rows_only_in_physics_benches(tmp_path):
    planned = [_row("a", 0, 10.0, 1), _row("b", 0, 12.0, 1)]
    physics = [
        {**r, "execution_time": r["makespan"] + 0.5, "drops": 1, "displaced": 2, "toppled": 0, "fell": 0}
        | {"arm_contacts": 0}
        for r in planned
    ]
    (tmp_path / "p").mkdir()
    (tmp_path / "q").mkdir()
    report.write_reports(planned, tmp_path / "p")
    header = (tmp_path / "p" / "episodes.csv").read_text().splitlines()[0].split(",")
    assert "execution_time" not in header and header == list(COLUMNS)
    assert "physics" not in (tmp_path / "p" / "summary.md").read_text()
    md = report.write_reports(physics, tmp_path / "q")
    header = (tmp_path / "q" / "episodes.csv").read_text().splitlines()[0].split(",")
    assert header[-7:] == ["execution_time", "drops", "displaced", "toppled", "fell", "arm_contacts", "allocation"]
    assert "| Execution time (physics, s), mean over solved | 10.5 (0) | 12.5 (0) |" in md
    assert "| #drops | 1 (0) | 1 (0) |" in md and "### Paired execution_time" in md
    # A physics bench written before arm_contacts was counted is still reported.
    (tmp_path / "r").mkdir()
    write_rows(physics, tmp_path / "r" / "episodes.csv", tuple(c for c in PHYSICS_COLUMNS if c not in LATER_KEYS))
    assert "| #drops | 1 (0) | 1 (0) |" in report.rebuild(tmp_path / "r")
    assert "arm_contacts" not in (tmp_path / "r" / "episodes.csv").read_text()


def test_schedule_measures_and_the_gap_to_the_bound():
    rows = [
        {**_row("a", 0, 10.0, 1), "makespan_lower_bound": 8.0, "idle_fraction": 0.25, "conflict_delay": 1.0},
        {**_row("a", 1, 12.0, 1), "makespan_lower_bound": 12.0, "idle_fraction": 0.5, "conflict_delay": 0.0},
        {**_row("a", 2, 3.0, 0), "makespan_lower_bound": 1.0, "idle_fraction": 0.0, "conflict_delay": 0.0},
    ]
    (a,) = report.summarize(rows)
    assert a["bound_gap_solved_mean"] == pytest.approx((0.25 + 0.0) / 2)  # 10 / 8 - 1 and 12 / 12 - 1
    assert a["bound_gap_mean"] == pytest.approx((0.25 + 0.0 + 2.0) / 3)  # the failure counts only here
    assert a["makespan_lower_bound_solved_mean"] == 10.0 and a["conflict_delay_solved_mean"] == 0.5
    md = report.markdown_table([a])
    assert "| Gap to the bound (%), mean over solved | 12.5 (12.5) |" in md
    assert "| Idle arm time (%), mean over solved | 37.5 (12.5) |" in md
    assert "| Makespan lower bound (s), mean over solved | 10 (2) |" in md
    # a makespan on its bound up to rounding has no gap, not a negative one
    (b,) = report.summarize([{**rows[1], "makespan": 12.0 - 1e-14}])
    assert b["bound_gap_solved_mean"] == 0.0


def test_rows_without_the_schedule_measures_get_no_schedule_rows():
    old = [{k: v for k, v in r.items() if k not in SCHEDULE_KEYS} for r in ROWS]
    summary = report.summarize(old)
    assert "bound_gap_mean" not in summary[0] and "idle_fraction_mean" not in summary[0]
    md = report.markdown_table(summary)
    assert "Gap to the bound" not in md and "| Execution time (makespan, s), mean over solved |" in md

"""Tests of the paired makespan comparison (pure: synthetic bench rows)."""

from __future__ import annotations

import json

import pytest

from baselines.bench.paired import paired_comparison, paired_markdown, schedule_comparison, schedule_markdown


def rows(values: dict[str, list[float]], n: int = 12, failed: dict[str, set[int]] | None = None):
    failed = failed or {}
    return [
        {"policy": p, "n_objects": n, "episode": e, "success": int(e not in failed.get(p, set())), "makespan": v}
        for p, vs in values.items()
        for e, v in enumerate(vs)
    ]


def test_reduction_ci_and_wins_on_identical_instances():
    data = rows({"search": [10.0, 10.0, 8.0, 12.0], "distance": [20.0, 10.0, 16.0, 12.0]})
    (c,) = paired_comparison(data)
    assert (c["reference"], c["other"], c["pairs"]) == ("search", "distance", 4)
    assert c["reduction_pct"] == pytest.approx(100 * (1 - 40 / 58))
    assert c["ci_low_pct"] <= c["reduction_pct"] <= c["ci_high_pct"]
    assert (c["wins"], c["ties"], c["losses"]) == (2, 2, 0)
    assert c["sign_p"] == pytest.approx(0.5)  # 2 wins, 0 losses: 2 * (1/4)


def test_sign_test_matches_the_binomial_tail():
    from baselines.bench.paired import sign_test

    assert sign_test(10, 2) == pytest.approx(2 * (1 + 12 + 66) / 4096)
    assert sign_test(3, 3) == 1.0 and sign_test(0, 0) == 1.0
    assert sign_test(2, 10) == sign_test(10, 2)


def test_constant_gap_has_a_degenerate_interval():
    (c,) = paired_comparison(rows({"search": [5.0] * 6, "random": [10.0] * 6}))
    assert c["reduction_pct"] == c["ci_low_pct"] == c["ci_high_pct"] == pytest.approx(50.0)


def test_only_instances_both_solved_are_paired():
    data = rows({"search": [1.0, 100.0, 3.0], "greedy": [2.0, 2.0, 6.0]}, failed={"search": {1}})
    (c,) = paired_comparison(data)
    assert c["pairs"] == 2 and c["reference_mean"] == 2.0 and c["other_mean"] == 4.0


def test_reference_defaults_to_search_then_first_policy_and_is_checked():
    data = rows({"greedy": [1.0], "search": [1.0], "random": [2.0]})
    assert {c["other"] for c in paired_comparison(data)} == {"greedy", "random"}
    data = rows({"greedy": [1.0], "random": [2.0]})
    assert [c["reference"] for c in paired_comparison(data)] == ["greedy"]
    with pytest.raises(ValueError, match="reference policy 'ppo'"):
        paired_comparison(data, reference="ppo")


def test_markdown_lists_every_pair_and_report_is_reproducible():
    data = rows({"search": [3.0, 4.0, 5.0], "distance": [4.0, 4.0, 7.0]}) + rows(
        {"search": [6.0, 7.0], "distance": [6.5, 9.0]}, n=20
    )
    comparison = paired_comparison(data)
    md = paired_markdown(comparison)
    assert md.count("| distance |") == 2 and "| 12 |" in md and "| 20 |" in md
    assert json.dumps(comparison) == json.dumps(paired_comparison(data)), "fixed bootstrap seed"
    assert paired_markdown([]) == ""


def test_schedule_comparison_pairs_each_policy_across_schedules():
    data = [
        {**r, "schedule": schedule}
        for schedule, values in (
            ("sync", {"search": [10.0, 12.0, 8.0], "greedy": [9.0, 9.0, 9.0]}),
            ("async", {"search": [8.0, 12.0, 6.0], "greedy": [9.0, 10.0, 8.0]}),
        )
        for r in rows(values, failed={"greedy": {2}} if schedule == "async" else None)
    ]
    search, greedy = schedule_comparison(data)
    assert (search["policy"], search["reference"], search["other"], search["pairs"]) == ("search", "async", "sync", 3)
    assert search["reduction_pct"] == pytest.approx(100 * (1 - 26 / 30))
    assert (search["wins"], search["ties"], search["losses"]) == (2, 1, 0)
    assert greedy["pairs"] == 2 and (greedy["wins"], greedy["ties"], greedy["losses"]) == (0, 1, 1)
    md = schedule_markdown([search, greedy])
    assert "async against sync schedule, each policy" in md
    assert "| N | policy | pairs | async (s) | sync (s) |" in md and "| 12 | greedy | 2 |" in md
    # one schedule only: nothing to pair
    assert schedule_comparison([r for r in data if r["schedule"] == "sync"]) == []
    assert schedule_markdown([]) == ""

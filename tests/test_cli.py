"""Tests of the ``dual-retrieval`` command line and the benchmark runner."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from baselines.bench import jobs, report, runner
from baselines.cli import main

ROOT = Path(__file__).resolve().parents[1]
TINY = ["bench", "--n-objects", "5", "--episodes", "2", "--motion", "geometric", "--no-progress"]
#: Wall-clock columns: the only ones allowed to differ between runs.
TIMING = {"planning_time", "planning_time_per_task", "allocation_time", "tamp_time", "tamp_time_per_task"}


def read_rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def tiny_bench(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    assert main(TINY + ["--out", str(out)]) == 0
    return out


def test_bench_writes_every_report(tiny_bench, capsys):
    out = tiny_bench
    for name in (
        "episodes.csv",
        "summary.json",
        "paired.json",
        "summary.md",
        "turn_taking_rate.png",
        "makespan.png",
        "tamp_time.png",
    ):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    assert sorted(p.name for p in (out / "scenes").iterdir()) == ["n05_ep000.json", "n05_ep001.json"]
    rows = read_rows(out / "episodes.csv")
    assert list(rows[0]) == list(runner.COLUMNS)
    assert [(r["policy"], r["episode"]) for r in rows] == [
        (p, str(e)) for p in ("search", "greedy", "distance", "random") for e in range(2)
    ]
    assert all(r["success"] == "1" and r["invalid_actions"] == "0" for r in rows)
    # every policy saw the same scenes
    assert len({r["scene"] for r in rows}) == 2


def test_summary_json_has_mean_and_std_of_every_metric(tiny_bench):
    summary = json.loads((tiny_bench / "summary.json").read_text())
    assert [s["policy"] for s in summary] == ["search", "greedy", "distance", "random"]
    for s in summary:
        assert s["n_objects"] == 5 and s["episodes"] == 2
        assert s["success_mean"] == 1.0 and s["solved"] == 2
    rows = read_rows(tiny_bench / "episodes.csv")
    for s in summary:
        mine = [r for r in rows if r["policy"] == s["policy"]]
        for key in runner.METRIC_KEYS:
            values = np.array([float(r[key]) for r in mine])
            assert s[f"{key}_mean"] == pytest.approx(values.mean()), key
            assert s[f"{key}_std"] == pytest.approx(values.std()), key


def test_summary_md_is_laid_out_like_table_1(tiny_bench):
    md = (tiny_bench / "summary.md").read_text()
    header = next(line for line in md.splitlines() if line.startswith("| Measure"))
    assert header.count("N=5") == 4
    for label, *_ in report.TABLE_ROWS:
        assert f"| {label} |" in md
    assert "TAMP time per task" in md and "makespan" in md


def test_bench_prints_the_table(tmp_path, capsys):
    assert main(TINY + ["--policies", "greedy", "--out", str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    assert "| Turn-taking rate (%), mean over solved |" in printed
    assert (tmp_path / "summary.md").read_text() in printed


def test_workers_match_serial(tmp_path):
    serial, parallel = tmp_path / "serial", tmp_path / "parallel"
    args = TINY + ["--n-objects", "5", "8", "--seed", "3"]
    assert main(args + ["--out", str(serial)]) == 0
    assert main(args + ["--out", str(parallel), "--workers", "2"]) == 0
    a, b = read_rows(serial / "episodes.csv"), read_rows(parallel / "episodes.csv")
    assert len(a) == len(b) == 16
    strip = lambda rows: [{k: v for k, v in r.items() if k not in TIMING} for r in rows]  # noqa: E731
    assert strip(a) == strip(b)


def test_scenes_are_reused_from_files(tiny_bench, tmp_path):
    out = tmp_path / "again"
    assert (
        main(
            [
                "bench",
                "--policies",
                "greedy",
                "--motion",
                "geometric",
                "--no-progress",
                "--scenes",
                str(tiny_bench / "scenes"),
                "--out",
                str(out),
            ]
        )
        == 0
    )
    a = [r for r in read_rows(tiny_bench / "episodes.csv") if r["policy"] == "greedy"]
    b = read_rows(out / "episodes.csv")
    assert [r["allocation"] for r in a] == [r["allocation"] for r in b]


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--policies", "greedy", "nope"], "unknown policy 'nope'"),
        (["--episodes", "0"], "positive integer"),
        (["--n-objects", "-3"], "positive integer"),
        (["--workers", "0"], "positive integer"),
        (["--time-limit", "0"], "positive number"),
        (["--n-objects", "500"], "cannot place"),
        (["--policies", "ppo:/nonexistent/model.zip"], "ppo:"),
    ],
)
def test_bad_input_exits_2(tmp_path, capsys, extra, message):
    assert main(TINY + ["--out", str(tmp_path / "o")] + extra) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("dual-retrieval: error:")
    assert message in err or (message == "ppo:" and ("agents" in err or "model" in err))


def test_policy_labels_name_the_run_and_must_be_unique(tmp_path, capsys):
    assert runner.policy_label("ppo:runs/a/model.zip") == "ppo:a/model"
    assert runner.policy_label("ppo:models/ppo12.zip") == "ppo:ppo12"
    assert runner.policy_label("search") == "search"
    from baselines.cli import UsageError, _check_labels

    assert _check_labels(["ppo:a/model.zip", "ppo:b/model.zip", "search"]) == [
        "ppo:a/model.zip",
        "ppo:b/model.zip",
        "search",
    ]
    with pytest.raises(UsageError, match="would share the label 'ppo:m'"):
        _check_labels(["ppo:x/m.zip", "ppo:y/m.zip"])


def test_unwritable_out_exits_2(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    assert main(TINY + ["--out", str(blocker / "sub")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot write to --out" in err


def test_corrupt_scene_file_exits_2(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text('{"shelf": {"width": 1.1}')
    assert main(TINY + ["--scenes", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "corrupt scene file" in err and "bad.json" in err
    worse = tmp_path / "worse.json"
    worse.write_text(
        '{"shelf": {"width": 1.1, "depth": 0.5, "height": 0.85}, "robots": [], "objects": [], "target": 0}'
    )
    assert main(TINY + ["--scenes", str(worse), "--out", str(tmp_path / "o")]) == 2
    assert "robots" in capsys.readouterr().err


def test_python_dash_m_reports_without_traceback(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.run(
        [sys.executable, "-m", "dual_retrieval_env", "bench", "--policies", "bogus", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=120,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and proc.stderr.strip().count("\n") == 0
    assert "search, greedy, distance, random" in proc.stderr


def test_run_prints_metrics(capsys):
    assert main(["run", "--policy", "search", "--n-objects", "6", "--motion", "geometric"]) == 0
    row = json.loads(capsys.readouterr().out)
    assert row["policy"] == "search" and row["success"] == 1
    assert (row["env_id"], row["schedule"]) == ("DualRetrieval-v1", "async")
    assert row["makespan_lower_bound"] <= row["makespan"] + 1e-9 and 0 <= row["idle_fraction"] < 1


def test_run_takes_the_env_id_and_schedule(capsys):
    args = ["run", "--policy", "greedy", "--n-objects", "8", "--seed", "4", "--motion", "geometric"]
    rows = {}
    for extra in (["--env-id", "DualRetrieval-v0"], ["--schedule", "sync"], ["--schedule", "async"]):
        assert main(args + extra) == 0
        rows[tuple(extra)] = json.loads(capsys.readouterr().out)
    v0, v1_sync, v1 = rows.values()
    assert (v0["env_id"], v0["schedule"]) == ("DualRetrieval-v0", "sync")
    assert (v1_sync["env_id"], v1_sync["schedule"]) == ("DualRetrieval-v1", "sync")
    strip = lambda row: {k: v for k, v in row.items() if k not in TIMING | {"env_id"}}  # noqa: E731
    assert strip(v0) == strip(v1_sync)  # the ids differ only in their default schedule
    assert v1["allocation"] == v0["allocation"]  # greedy does not look at the schedule


def test_bench_names_its_env_in_the_manifest_and_title(tmp_path, capsys):
    runs = {"default": [], "v0": ["--env-id", "DualRetrieval-v0"], "v1-sync": ["--schedule", "sync"]}
    for name, extra in runs.items():
        assert main(TINY + ["--policies", "search", "--out", str(tmp_path / name)] + extra) == 0
    capsys.readouterr()
    expected = {
        "default": ("DualRetrieval-v1", "async"),
        "v0": ("DualRetrieval-v0", "sync"),
        "v1-sync": ("DualRetrieval-v1", "sync"),
    }
    for name, (env_id, schedule) in expected.items():
        manifest = json.loads((tmp_path / name / "bench.json").read_text())
        assert (manifest["env_id"], manifest["schedule"]) == (env_id, schedule)
        assert manifest["title"].startswith(f"{env_id} ({schedule}), geometric motion, seed 0")
        md = (tmp_path / name / "summary.md").read_text()
        assert md.startswith(f"## {env_id} ({schedule}), geometric motion")
        for label, *_ in report.SCHEDULE_ROWS:
            assert f"| {label} |" in md
    strip = lambda rows: [{k: v for k, v in r.items() if k not in TIMING} for r in rows]  # noqa: E731
    assert strip(read_rows(tmp_path / "v0" / "episodes.csv")) == strip(read_rows(tmp_path / "v1-sync" / "episodes.csv"))


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--env-id", "DualRetrieval-v9"], "argument --env-id: invalid choice: 'DualRetrieval-v9'"),
        (["--schedule", "later"], "argument --schedule: invalid choice: 'later'"),
    ],
)
def test_bad_env_settings_exit_2_before_any_episode(tmp_path, capsys, extra, message):
    out = tmp_path / "o"
    assert main(TINY + ["--out", str(out)] + extra) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err
    assert not (out / "episodes.csv").exists()


@pytest.mark.planned
def test_bench_physics_reports_execution_time_drops_displaced(tmp_path, capsys):
    args = ["bench", "--policies", "distance", "--n-objects", "5", "--episodes", "1", "--motion", "physics"]
    try:
        assert main(args + ["--no-progress", "--out", str(tmp_path)]) == 0
    finally:  # the runner keeps one env per (env, motion, N) for the process: release its pybullet client
        for key in [k for k in jobs._ENVS if k[2] == "physics"]:
            jobs._ENVS.pop(key).close()
    (row,) = read_rows(tmp_path / "episodes.csv")
    assert float(row["execution_time"]) >= float(row["makespan"]) > 0
    assert {"drops", "displaced", "toppled"} <= set(row) and row["arm_contacts"] == "0"
    md = (tmp_path / "summary.md").read_text()
    for label in ("Execution time (physics, s)", "#drops", "#displaced objects", "#toppled objects"):
        assert label in md

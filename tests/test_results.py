"""Crash-safe benches: kill and resume, torn lines, the lock, ``dual-retrieval report``.

All runs are geometric mode, N = 12, 3 instances, 2 policies (6 episodes, seconds each).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from tiny_bench import BENCH, TIMING, TOTAL, rows_of, strip

from baselines.bench import results
from baselines.bench.backends import FAULTS_ENV
from baselines.bench.jobs import SCHEDULE_KEYS
from baselines.bench.runner import COLUMNS
from baselines.cli import main

ROOT = Path(__file__).resolve().parents[1]


def summary_without_timing(out: Path) -> list[dict]:
    return [
        {k: v for k, v in s.items() if not any(k.startswith(t) for t in TIMING)}
        for s in json.loads((out / "summary.json").read_text())
    ]


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """An uninterrupted bench."""
    out = tmp_path_factory.mktemp("reference")
    assert main(BENCH + ["--out", str(out)]) == 0
    return out


def assert_same_final_files(out: Path, reference: Path) -> None:
    rows = rows_of(out)
    assert len(rows) == TOTAL and len({results.row_key(r) for r in rows}) == TOTAL  # none missing, none twice
    assert strip(rows) == strip(rows_of(reference))  # same rows, same order, timing aside
    assert summary_without_timing(out) == summary_without_timing(reference)
    assert (out / "paired.json").read_text() == (reference / "paired.json").read_text()
    assert json.loads((out / "bench.json").read_text()) == json.loads((reference / "bench.json").read_text())
    assert not (out / results.LOCK_NAME).exists()


def test_killed_bench_resumes_to_the_same_files(tmp_path, reference, capsys):
    out = tmp_path / "killed"
    env = {**os.environ, FAULTS_ENV: "sleep:0.5"}  # every episode takes 0.5 s: room to kill it mid-bench
    proc = subprocess.Popen(
        [sys.executable, "-m", "baselines", *BENCH, "--out", str(out)],
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    csv_path = out / "episodes.csv"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if csv_path.exists() and csv_path.read_text().count("\n") >= 2:  # the header and one row
            break
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.read().decode()
    proc.stderr.close()
    logged = results.read_rows(csv_path)[0]
    assert 1 <= len(logged) < TOTAL
    assert (out / results.LOCK_NAME).exists()  # left behind by the kill: a stale lock
    assert not (out / "summary.json").exists()

    assert main(BENCH + ["--out", str(out), "--resume"]) == 0
    assert "took over the stale lock" in capsys.readouterr().err
    assert_same_final_files(out, reference)
    # the episodes logged before the kill were kept, not run again (their timings are those of the killed run)
    final = {results.row_key(r): r for r in rows_of(out)}
    assert all(final[results.row_key(r)] == r for r in logged)


def test_torn_last_line_is_dropped_and_its_episode_rerun(tmp_path, reference, capsys):
    out = tmp_path / "torn"
    shutil.copytree(reference, out)
    csv_path = out / "episodes.csv"
    text = csv_path.read_text()
    csv_path.write_text(text[: len(text) - 40])  # the last row cut mid-write, no newline
    rows, torn = results.read_rows(csv_path)
    assert torn == 1 and len(rows) == TOTAL - 1
    assert main(BENCH + ["--out", str(out), "--resume"]) == 0
    assert "dropped a torn last line" in capsys.readouterr().err
    assert_same_final_files(out, reference)


def test_read_rows_tells_torn_from_corrupt(tmp_path):
    path = tmp_path / "episodes.csv"
    header = ",".join(COLUMNS) + "\n"
    row = ",".join(["x"] * len(COLUMNS)) + "\n"
    path.write_text(header + row + "a,b\n")  # a short last line with its newline: torn too
    assert results.read_rows(path) == ([dict.fromkeys(COLUMNS, "x")], 1)
    path.write_text(header + "a,b\n" + row)  # no crash writes a bad line before a good one
    with pytest.raises(results.ResultsError, match="line 2 has 2 fields"):
        results.read_rows(path)
    path.write_text("policy,other\n")
    with pytest.raises(results.ResultsError, match="line 1 is not the episodes.csv header"):
        results.read_rows(path)


def test_second_bench_on_a_locked_directory_exits_2(tmp_path, capsys):
    out = tmp_path / "locked"
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time; from baselines.bench.results import BenchLock; "
            f"BenchLock({str(out)!r}).acquire(); print('locked', flush=True); time.sleep(120)",
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "locked"
        assert main(BENCH + ["--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"is locked by a running bench (PID {holder.pid}" in err
        assert "stale" in err  # the message says a dead holder's lock is taken over
        assert main(["report", str(out)]) == 2
        assert "is locked" in capsys.readouterr().err
    finally:
        holder.kill()
        holder.wait()
        holder.stdout.close()


def test_resume_refuses_another_bench(tmp_path, reference, capsys):
    out = tmp_path / "other"
    shutil.copytree(reference, out)
    assert main(BENCH + ["--out", str(out), "--resume", "--episodes", "2"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("dual-retrieval: error: --resume:") and "(instances differs" in err


def test_report_rebuilds_the_summaries(tmp_path, reference, capsys):
    out = tmp_path / "report"
    shutil.copytree(reference, out)
    for name in ("summary.json", "summary.md", "paired.json", "makespan.png"):
        (out / name).unlink()
    assert main(["report", str(out)]) == 0
    assert capsys.readouterr().out.strip() == (reference / "summary.md").read_text().strip()
    for name in ("summary.json", "summary.md", "paired.json", "episodes.csv"):
        assert (out / name).read_bytes() == (reference / name).read_bytes(), name
    assert (out / "makespan.png").stat().st_size > 0
    assert main(["report", str(tmp_path / "nothing")]) == 2
    (tmp_path / "empty").mkdir()
    assert main(["report", str(tmp_path / "empty")]) == 2
    assert "no episodes.csv" in capsys.readouterr().err


def test_resume_refuses_another_env_id_or_schedule(tmp_path, reference, capsys):
    out = tmp_path / "other-env"
    shutil.copytree(reference, out)
    assert main(BENCH + ["--out", str(out), "--resume", "--schedule", "sync"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "(schedule differs from this one's: 'async' there, 'sync' here)" in err
    assert "resume with --env-id DualRetrieval-v1 --schedule async" in err
    assert main(BENCH + ["--out", str(out), "--resume", "--env-id", "DualRetrieval-v0"]) == 2
    assert (
        "(env_id differs from this one's: 'DualRetrieval-v1' there, 'DualRetrieval-v0' here)" in capsys.readouterr().err
    )
    # the id's own schedule, named: the same bench, which resumes (nothing left to run)
    assert main(BENCH + ["--out", str(out), "--resume", "--schedule", "async"]) == 0
    assert_same_final_files(out, reference)


def test_a_directory_from_before_the_env_was_recorded(tmp_path, reference, capsys):
    """Written before bench.json named the env and the CSV had the schedule's measures: reported, not resumed."""
    out = tmp_path / "older"
    shutil.copytree(reference, out)
    manifest = json.loads((out / "bench.json").read_text())
    del manifest["env_id"], manifest["schedule"]
    (out / "bench.json").write_text(json.dumps(manifest))
    old_columns = [c for c in COLUMNS if c not in SCHEDULE_KEYS]
    results.write_rows(rows_of(reference), out / "episodes.csv", old_columns)
    assert main(BENCH + ["--out", str(out), "--resume"]) == 2
    err = capsys.readouterr().err
    assert "(env_id differs from this one's: None there" in err and "its bench.json records no env_id" in err
    assert main(["report", str(out)]) == 0
    md = capsys.readouterr().out
    assert "| Execution time (makespan, s), mean over solved |" in md and "Gap to the bound" not in md
    assert (out / "episodes.csv").read_text().splitlines()[0] == ",".join(old_columns)

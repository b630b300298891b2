"""``--backend ray``: the rows of a serial run, with a task that raises and a worker that dies retried.

Needs the ``ray`` extra; skipped with the reason without it (failed under
``DUAL_RETRIEVAL_REQUIRE_EXTRAS=1``, as in CI). One local Ray instance with
``num_cpus=2``, started by the bench itself (``--workers 2``).
"""

from __future__ import annotations

from extras import require
from tiny_bench import BENCH, TOTAL, rows_of, strip

from baselines.bench.backends import FAULTS_ENV
from baselines.cli import main


def test_ray_backend_matches_serial_and_retries_failed_tasks(tmp_path, monkeypatch, capsys):
    require("ray", "ray")
    serial, on_ray = tmp_path / "serial", tmp_path / "ray"
    raised, died = tmp_path / "raised.marker", tmp_path / "died.marker"
    # The first task to claim each marker raises / kills its worker; the retries find the marker and run.
    monkeypatch.setenv(FAULTS_ENV, f"raise:{raised},exit:{died}")
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    assert main(BENCH + ["--out", str(on_ray), "--backend", "ray", "--workers", "2"]) == 0
    assert raised.exists() and died.exists()  # both faults fired in a worker
    monkeypatch.delenv(FAULTS_ENV)
    assert main(BENCH + ["--out", str(serial)]) == 0
    rows = rows_of(on_ray)
    assert len(rows) == TOTAL and strip(rows) == strip(rows_of(serial))
    capsys.readouterr()


def test_address_needs_the_ray_backend(tmp_path, capsys):
    assert main(BENCH + ["--out", str(tmp_path), "--address", "127.0.0.1:6379"]) == 2
    assert "--address needs --backend ray" in capsys.readouterr().err


def test_missing_ray_exits_2_naming_the_extra(tmp_path, monkeypatch, capsys):
    import sys

    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    assert main(BENCH + ["--out", str(tmp_path), "--backend", "ray"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and 'pip install -e ".[ray]"' in err

"""``dual-retrieval sweep``: strict config validation, the results tree, the combined report.

The example config (``examples/sweep.toml``) runs in ``tests/test_examples.py``.
"""

from __future__ import annotations

import csv
import json

import pytest
from tiny_bench import rows_of, strip

from baselines.bench import sweep
from baselines.cli import main

GOOD = """
[sweep]
policies = ["search", "distance"]
n_objects = [12]
episodes = 2
seeds = [0]
motions = ["geometric"]
layouts = ["default", "wide"]

[layouts]
wide = [[-0.40, -0.30], [0.40, -0.30]]
"""


@pytest.mark.parametrize(
    "edit, message",
    [
        (("n_objects = [12]", "n_objects = [12, 'x']"), "sweep.n_objects[1]: expected a positive int, got 'x'"),
        (("n_objects = [12]", "n_objects = 12"), "sweep.n_objects: expected a non-empty list of positive ints"),
        (("episodes = 2", "episodes = 0"), "sweep.episodes: expected a positive int, got 0"),
        (("episodes = 2", "episodes = true"), "sweep.episodes: expected a positive int, got True"),
        (("episodes = 2", "episode = 2"), "sweep.episode: unknown key (expected one of: policies,"),
        (('"distance"]', '"nope"]'), "sweep.policies[1]: unknown policy 'nope'"),
        (('motions = ["geometric"]', 'motions = ["teleport"]'), "sweep.motions[0]: unknown motion mode 'teleport'"),
        (('"wide"]', '"narrow"]'), "sweep.layouts[1]: unknown layout 'narrow'; defined: default, wide"),
        (("seeds = [0]", "seeds = [0, 0]"), "sweep.seeds[1]: 0 is listed twice"),
        (("[-0.40, -0.30], [0.40", "[-0.10, -0.30], [0.10"), "layouts.wide: robots[1] stands 0.200 m from robots[0]"),
        (("[0.40, -0.30]]", "[0.40]]"), "layouts.wide: expected two robot bases"),
        (("[layouts]", "[layout]"), "layout: unknown key (expected one of: sweep, layouts)"),
        (("[sweep]", "[sweep]\ntime_limit = 'long'"), "sweep.time_limit: expected a positive number, got 'long'"),
        (("episodes = 2", "episodes = 2\nmax_objects = 8"), "sweep.max_objects: 8 is smaller than the largest N (12)"),
        (("policies", "[broken"), "not valid TOML"),
        (("seeds = [0]", "seeds = [0]\nenv_ids = ['DualRetrieval-v9']"), "sweep.env_ids[0]: unknown env id 'Dual"),
        (("seeds = [0]", "seeds = [0]\nenv_ids = 'DualRetrieval-v1'"), "sweep.env_ids: expected a non-empty list"),
        (("seeds = [0]", "seeds = [0]\nschedules = ['sync', 'later']"), "sweep.schedules[1]: unknown schedule 'later'"),
        (("seeds = [0]", "seeds = [0]\nschedules = []"), "sweep.schedules: expected a non-empty list of schedules"),
        (("seeds = [0]", "seeds = [0]\nschedules = ['sync', 'sync']"), "sweep.schedules[1]: 'sync' is listed twice"),
        (
            ("seeds = [0]", "seeds = [0]\nenv_ids = ['DualRetrieval-v0', 'DualRetrieval-v1']\nschedules = ['async']"),
            "sweep.env_ids: DualRetrieval-v0 and DualRetrieval-v1 would both run schedule 'async'",
        ),
    ],
)
def test_malformed_config_exits_2_naming_the_field(tmp_path, capsys, edit, message):
    path = tmp_path / "bad.toml"
    path.write_text(GOOD.replace(*edit))
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"dual-retrieval: error: {path}: ")
    assert message in err
    assert not (tmp_path / "out").exists()  # nothing ran, nothing written


def test_missing_required_key(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text(GOOD.replace("n_objects = [12]\n", ""))
    with pytest.raises(sweep.ConfigError, match=r"sweep.n_objects: missing \(required\)"):
        sweep.load_config(path)


def test_sweep_tree_combined_report_and_report_command(tmp_path, capsys):
    path = tmp_path / "c.toml"
    path.write_text(GOOD)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--no-progress"]) == 0
    cells = sweep.cell_dirs(out)
    assert [c.relative_to(out).as_posix() for c in cells] == [
        "default/geometric/async/seed0",
        "wide/geometric/async/seed0",
    ]
    for cell in cells:
        assert len(rows_of(cell)) == 4 and (cell / "summary.md").is_file() and (cell / "scenes").is_dir()
    with open(out / "episodes.csv", newline="") as f:
        combined = list(csv.DictReader(f))
    assert [r["layout"] for r in combined] == ["default"] * 4 + ["wide"] * 4
    assert strip([{k: v for k, v in r.items() if k not in sweep.CELL_KEYS} for r in combined[4:]]) == strip(
        rows_of(cells[1])
    )
    # the wide layout's scenes have its bases
    scene = json.loads(next((cells[1] / "scenes").glob("*.json")).read_text())
    assert scene["robots"] == [{"x": -0.4, "y": -0.3}, {"x": 0.4, "y": -0.3}]
    summary = json.loads((out / "summary.json").read_text())
    assert [(s["layout"], s["policy"]) for s in summary] == [
        ("default", "search"),
        ("default", "distance"),
        ("wide", "search"),
        ("wide", "distance"),
    ]
    md = (out / "summary.md").read_text()
    assert "## default/geometric/async/seed0: layout default, DualRetrieval-v1 (async)" in md
    assert "## wide/geometric/async/seed0: layout wide" in md
    assert "async against sync" not in md  # one schedule: nothing to pair
    assert [r["env_id"] for r in combined] == ["DualRetrieval-v1"] * 8 and {r["schedule"] for r in combined} == {
        "async"
    }
    before = {
        name: (out / name).read_bytes() for name in ("summary.md", "summary.json", "episodes.csv", sweep.SCHEDULES_JSON)
    }
    (out / "summary.md").unlink()
    capsys.readouterr()
    assert main(["report", str(out)]) == 0
    assert capsys.readouterr().out.strip() == before["summary.md"].decode().strip()
    assert {name: (out / name).read_bytes() for name in before} == before
    # resuming a finished sweep runs nothing and rebuilds the same files
    assert main(["sweep", str(path), "--out", str(out), "--no-progress", "--resume"]) == 0
    assert {name: (out / name).read_bytes() for name in before} == before


BOTH = """
[sweep]
policies = ["search", "makespan"]
n_objects = [12]
episodes = 3
motions = ["geometric"]
env_ids = ["DualRetrieval-v0"]
schedules = ["sync", "async"]
"""


def test_schedules_are_an_axis_with_a_paired_comparison(tmp_path, capsys):
    path = tmp_path / "c.toml"
    path.write_text(BOTH)
    config = sweep.load_config(path)
    assert config.runs == (("DualRetrieval-v0", "sync"), ("DualRetrieval-v0", "async"))
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--no-progress"]) == 0
    sync, on_async = sweep.cell_dirs(out)
    assert [c.relative_to(out).as_posix() for c in (sync, on_async)] == [
        "default/geometric/sync/seed0",
        "default/geometric/async/seed0",
    ]
    for cell, schedule in ((sync, "sync"), (on_async, "async")):
        manifest = json.loads((cell / "bench.json").read_text())
        assert (manifest["env_id"], manifest["schedule"]) == ("DualRetrieval-v0", schedule)
    # the schedules share their instances: the same scenes, pairs on (N, episode)
    assert [r["seed"] for r in rows_of(sync)] == [r["seed"] for r in rows_of(on_async)]
    md = (out / "summary.md").read_text()
    assert "## default/geometric/seed0: async against sync" in md
    assert "### Paired makespan: async against sync schedule, each policy, same instances" in md
    paired = json.loads((out / sweep.SCHEDULES_JSON).read_text())
    assert [(c["policy"], c["reference"], c["other"], c["pairs"]) for c in paired] == [
        ("search", "async", "sync", 3),
        ("makespan", "async", "sync", 3),
    ]
    by = {(r["schedule"], r["policy"], r["episode"]): float(r["makespan"]) for r in _combined(out)}
    for c in paired:
        sync_mean = sum(by["sync", c["policy"], str(e)] for e in range(3)) / 3
        assert c["other_mean"] == pytest.approx(sync_mean) and c["bench_seed"] == 0
        assert c["reduction_pct"] == pytest.approx(100 * (1 - c["reference_mean"] / c["other_mean"]))
    # report rebuilds the same comparison
    before = (out / "summary.md").read_bytes()
    assert main(["report", str(out)]) == 0
    assert (out / "summary.md").read_bytes() == before


def test_resume_refuses_a_cell_of_another_env(tmp_path, capsys):
    path = tmp_path / "c.toml"
    path.write_text(
        BOTH.replace('schedules = ["sync", "async"]', 'schedules = ["sync"]').replace("episodes = 3", "episodes = 1")
    )
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--no-progress"]) == 0
    # v1 with schedule sync writes the same directory, but is recorded as another env id
    path.write_text(path.read_text().replace("DualRetrieval-v0", "DualRetrieval-v1"))
    capsys.readouterr()
    assert main(["sweep", str(path), "--out", str(out), "--no-progress", "--resume"]) == 2
    err = capsys.readouterr().err
    assert "(env_id differs from this one's: 'DualRetrieval-v0' there, 'DualRetrieval-v1' here)" in err
    assert "resume with --env-id DualRetrieval-v0 --schedule sync" in err


def _combined(out):
    with open(out / "episodes.csv", newline="") as f:
        return list(csv.DictReader(f))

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
    assert [c.relative_to(out).as_posix() for c in cells] == ["default/geometric/seed0", "wide/geometric/seed0"]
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
    assert "## default/geometric/seed0: layout default" in md and "## wide/geometric/seed0: layout wide" in md
    before = {name: (out / name).read_bytes() for name in ("summary.md", "summary.json", "episodes.csv")}
    (out / "summary.md").unlink()
    capsys.readouterr()
    assert main(["report", str(out)]) == 0
    assert capsys.readouterr().out.strip() == before["summary.md"].decode().strip()
    assert {name: (out / name).read_bytes() for name in before} == before
    # resuming a finished sweep runs nothing and rebuilds the same files
    assert main(["sweep", str(path), "--out", str(out), "--no-progress", "--resume"]) == 0
    assert {name: (out / name).read_bytes() for name in before} == before

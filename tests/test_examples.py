"""The examples run, so they never rot (train_allocator runs in test_agents.py; sweep.toml here)."""

from __future__ import annotations

import runpy
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def run_example(name: str, argv: list[str]):
    old = sys.argv
    sys.argv = [name, *argv]
    try:
        return runpy.run_path(str(EXAMPLES / name), run_name="__main__")
    finally:
        sys.argv = old


def test_plan_scene(tmp_path, capsys):
    run_example("plan_scene.py", ["--seed", "0", "--n-objects", "20", "--out", str(tmp_path / "scene.png")])
    out = capsys.readouterr().out
    assert "robot 0: plan" in out and "robot 1: plan" in out
    assert "first task: object" in out and "collision checks:" in out
    assert (tmp_path / "scene.png").stat().st_size > 10_000


@pytest.mark.parametrize("motion", ["geometric", "planned"])
def test_quickstart(tmp_path, capsys, motion):
    run_example(
        "quickstart.py",
        ["--motion", motion, "--n-objects", "8" if motion == "planned" else "12", "--out-dir", str(tmp_path)],
    )
    out = capsys.readouterr().out
    assert "makespan" in out and "success: True" in out
    for png in ("frame_start.png", "frame_end.png", "gantt.png"):
        assert (tmp_path / png).stat().st_size > 5_000


def test_sweep_config(tmp_path, capsys):
    """``examples/sweep.toml`` as shipped (32 geometric episodes), into a temporary tree."""
    from baselines.cli import main

    out = tmp_path / "sweep"
    assert main(["sweep", str(EXAMPLES / "sweep.toml"), "--out", str(out), "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "## wide/geometric/sync/seed1: layout wide" in printed and "## wide/geometric/async/seed1:" in printed
    assert "## wide/geometric/seed1: async against sync" in printed
    assert (out / "episodes.csv").read_text().count("\n") == 1 + 32


@pytest.mark.planned
def test_physics_episode_gif(tmp_path, capsys):
    import re

    from PIL import Image

    out = tmp_path / "physics.gif"
    run_example("physics_episode.py", ["--n-objects", "5", "--seed", "1", "--size", "96", "72", "--out", str(out)])
    text = capsys.readouterr().out
    execution = float(re.search(r"execution time \(simulated\): ([0-9.]+) s", text).group(1))
    assert "success: True" in text and execution > 0
    # a frame every 0.5 simulated seconds, one after the reset and one at the end
    assert Image.open(out).n_frames >= int(execution / 0.5)

"""benchmarks/run.py replaces only its own block of a results file."""

from __future__ import annotations

import pytest

from benchmarks import run  # importable through pyproject's pytest `pythonpath`


def test_a_new_file_gets_the_block_with_its_markers(tmp_path):
    path = tmp_path / "R.md"
    run.write_generated(path, "# Tables\n\n| a |\n")
    assert path.read_text() == f"{run.BEGIN}\n# Tables\n\n| a |\n{run.END}\n"


def test_a_rerun_keeps_the_hand_written_sections(tmp_path):
    path = tmp_path / "R.md"
    path.write_text(f"{run.BEGIN}\nold tables\n{run.END}\n\n## A change, measured\n\nits command\n")
    run.write_generated(path, "new tables")
    assert path.read_text() == f"{run.BEGIN}\nnew tables\n{run.END}\n\n## A change, measured\n\nits command\n"


def test_a_file_without_the_markers_is_not_overwritten(tmp_path):
    path = tmp_path / "R.md"
    path.write_text("## Only hand-written notes\n")
    with pytest.raises(ValueError, match="--out"):
        run.write_generated(path, "new tables")
    assert path.read_text() == "## Only hand-written notes\n"


def test_the_repository_results_file_has_one_block():
    text = run.RESULTS.read_text()
    assert text.count(run.BEGIN) == 1 and text.count(run.END) == 1
    assert text.index(run.BEGIN) < text.index(run.END)

"""The layering and lint contracts (``docs/design.md``, "Layers"): ``lint-imports``, ``ruff check`` and ``ruff format``.

Both tools come with the ``test`` extra; without them these tests skip and say why.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _tool(name: str) -> str:
    """The tool next to this interpreter, else on PATH; skip with the reason if absent."""
    local = Path(sys.executable).with_name(name)
    found = str(local) if local.exists() else shutil.which(name)
    if found is None:
        reason = f"{name} is not installed (pip install -e '.[test]' installs it)"
        print(f"SKIPPED: {reason}")
        pytest.skip(reason)
    return found


def _run(*cmd: str) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)


def test_import_layers_and_no_cycles() -> None:
    """No layer imports a layer above it (agents > baselines > core, and the core's own), no cycles."""
    result = _run(_tool("lint-imports"), "--no-cache")
    assert result.returncode == 0, result.stdout + result.stderr


def test_ruff_check() -> None:
    """``ruff check`` (pyproject.toml: lint rules, complexity limit 12, line length 120) passes."""
    result = _run(_tool("ruff"), "check", ".")
    assert result.returncode == 0, result.stdout + result.stderr


def test_ruff_format() -> None:
    """The tree is formatted as ``ruff format`` leaves it (pyproject.toml's format settings)."""
    result = _run(_tool("ruff"), "format", "--check", ".")
    assert result.returncode == 0, result.stdout + result.stderr

"""A missing optional extra skips with its install command, or fails when required."""

from __future__ import annotations

import pytest
from extras import REQUIRE_ENV, require


def test_missing_extra_skips_saying_how_to_install(monkeypatch):
    monkeypatch.delenv(REQUIRE_ENV, raising=False)
    with pytest.raises(pytest.skip.Exception, match=r"no_such_mod not installed .*pip install -e '\.\[rl\]'"):
        require("no_such_mod", "rl")


def test_missing_extra_fails_when_required(monkeypatch):
    monkeypatch.setenv(REQUIRE_ENV, "1")
    with pytest.raises(pytest.fail.Exception, match="no_such_mod not installed"):
        require("no_such_mod", "rl")


def test_present_module_is_returned():
    assert require("json", "test").__name__ == "json"

"""Settings of the whole test run: scene banks in an empty temporary directory.

Every env's default ``scene_bank="auto"`` reads ``$DUAL_RETRIEVAL_BANKS``; pointing it at
a directory of the run's own keeps the user's cache out of the tests (and out of the
subprocesses they start, which inherit the environment).
"""

from __future__ import annotations

import os
import shutil
import tempfile

#: ``dual_retrieval_env.bank.settings.BANKS_ENV`` (not imported: the package stays unimported here).
BANKS_ENV = "DUAL_RETRIEVAL_BANKS"
_DIR = tempfile.mkdtemp(prefix="dual-retrieval-banks-")
os.environ[BANKS_ENV] = _DIR


def pytest_unconfigure(config) -> None:
    shutil.rmtree(_DIR, ignore_errors=True)

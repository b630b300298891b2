"""Optional extras in the tests: skip with what is missing and how to install it.

The README's test command installs ``.[rl,ray,test]``, so nothing should skip there. Set
``DUAL_RETRIEVAL_REQUIRE_EXTRAS=1`` (e.g. in CI) to make a missing extra fail the
run instead of skipping quietly. Core modules are imported plainly: a broken core
import must fail, never skip.
"""

from __future__ import annotations

import importlib
import os
from types import ModuleType

import pytest

#: Environment variable that turns a missing extra into a failure.
REQUIRE_ENV = "DUAL_RETRIEVAL_REQUIRE_EXTRAS"


def require(module: str, extra: str, *, module_level: bool = False) -> ModuleType:
    """Import ``module`` of the optional ``extra``, or skip (fail under :data:`REQUIRE_ENV`).

    Args:
        module: The module to import, e.g. ``"sb3_contrib"``.
        extra: The extra that provides it, e.g. ``"rl"``.
        module_level: Skip the whole test module (call at import time).

    Returns:
        The imported module.
    """
    try:
        return importlib.import_module(module)
    except ImportError as e:
        reason = f"{module} not installed ({e}): pip install -e '.[{extra}]'"
        if os.environ.get(REQUIRE_ENV):
            pytest.fail(f"{reason} [{REQUIRE_ENV} is set]", pytrace=False)
        print(f"SKIPPED: {reason}")  # in the test's captured output too, not only in pytest's -rs summary
        pytest.skip(reason, allow_module_level=module_level)

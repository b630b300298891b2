"""The public names stay importable from the package roots, and the root import stays light."""

from __future__ import annotations

import subprocess
import sys


def test_public_names_import_from_the_roots():
    from baselines import make_policy
    from dual_retrieval_env import Scene, motion_feasible, tgraph

    assert callable(motion_feasible) and callable(make_policy)
    assert callable(tgraph.relocation_plan) and callable(tgraph.accessible)
    assert Scene.__module__ == "dual_retrieval_env.world.scene"


def test_importing_the_package_loads_no_simulator():
    code = (
        "import sys, dual_retrieval_env, gymnasium as gym; "
        "gym.spec('DualRetrieval-v0'); "
        "print(sorted(m for m in ('pybullet', 'ompl', 'numba', 'networkx') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"

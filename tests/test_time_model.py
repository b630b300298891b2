"""Tests of the per-kind fitted time model of ``motion="geometric"`` (dual_retrieval_env.mmas.time_model)."""

from __future__ import annotations

import re

import numpy as np
import pytest

from dual_retrieval_env import tgraph
from dual_retrieval_env.arm.time_parameterisation import close_time
from dual_retrieval_env.mmas import time_model
from dual_retrieval_env.mmas.time_model import DEFAULT_COEFFICIENTS, FEATURES, KINDS, TimeModel
from dual_retrieval_env.world.scene import Scene


def _scenes(k: int = 6, n: int = 12):
    return [Scene.sample(n, np.random.default_rng(500 + i)) for i in range(k)]


def test_coefficients_cover_the_features():
    assert tuple(DEFAULT_COEFFICIENTS) == KINDS
    for kind in KINDS:
        assert tuple(DEFAULT_COEFFICIENTS[kind]) == FEATURES[kind]


def test_documented_constants_match():
    """The module docs' table lists every kind's coefficients as they are in the code."""
    doc = time_model.__doc__
    for kind in KINDS:
        # A kind's row, and the continuation lines ("   | ...") under it.
        row = re.search(rf"^\s*{kind}\s*\|(.*(?:\n\s+\|.*)*)", doc, re.MULTILINE)
        assert row is not None, f"no docs row for {kind}"
        documented = dict(re.findall(r"(\w+)\s+([-+]?\d+\.\d+)", row.group(1)))
        assert set(documented) == set(DEFAULT_COEFFICIENTS[kind])
        for name, value in DEFAULT_COEFFICIENTS[kind].items():
            assert float(documented[name]) == pytest.approx(value, abs=5e-4), (kind, name)


def test_durations_positive_and_above_the_gripper_time():
    model = TimeModel()
    for scene in _scenes():
        for r in range(scene.num_robots):
            for o in tgraph.accessible(scene, r):
                for slot in range(4):
                    d = model.task_durations(scene, r, o, slot, 1.0)
                    assert len(d) == 4 and all(v > 0 for v in d)
                    assert d[0] > close_time(scene.radii[o]) and d[2] > close_time(scene.radii[o])


def test_durations_increase_with_the_path_in_the_shelf():
    """The in-shelf path length (inside) has a positive slope: a longer way in takes longer."""
    model = TimeModel()
    assert DEFAULT_COEFFICIENTS["pick"]["inside"] > 0 and DEFAULT_COEFFICIENTS["standby_pick"]["inside"] > 0
    scene = _scenes(1)[0]
    o = min(tgraph.accessible(scene, 0))
    g = time_model.geometry(scene, 0, o, 0)
    base = model.movement(g)
    longer = model.movement({**g, "inside": g["inside"] + 0.2})
    assert longer[0] > base[0] and longer[1] > base[1]
    assert longer[2:] == base[2:]


def test_speed_scales_the_movement_only():
    model = TimeModel()
    scene = _scenes(1)[0]
    o = min(tgraph.accessible(scene, 1))
    full, half = model.task_durations(scene, 1, o, 0, 1.0), model.task_durations(scene, 1, o, 0, 0.5)
    grip = close_time(scene.radii[o])
    assert half[0] - grip == pytest.approx(2 * (full[0] - grip))
    assert half[1] == pytest.approx(2 * full[1])


def test_legacy_distance_model():
    scene = _scenes(1)[0]
    o = min(tgraph.accessible(scene, 0))
    old = TimeModel(coefficients=None)
    d = old.task_durations(scene, 0, o, 0, 1.0)
    g = time_model.geometry(scene, 0, o, 0)
    assert d[1] == pytest.approx(g["path"] / 0.6) and d[0] == pytest.approx(d[1] + old.grasp_time)


def test_inaccessible_raises():
    scene = _scenes(1)[0]
    blocked = next(o for o in scene.present if o not in tgraph.accessible(scene, 0))
    with pytest.raises(ValueError):
        TimeModel().task_durations(scene, 0, blocked, 0, 1.0)


def test_calibration_fit_recovers_known_coefficients():
    from benchmarks.calibrate_time_model import fit, report

    rng = np.random.default_rng(0)
    X = np.column_stack([np.ones(400), rng.uniform(0.2, 0.9, 400), rng.uniform(0, 1.2, 400)])
    true = np.array([0.9, 1.3, 0.4])
    y = X @ true + rng.normal(0, 0.01, 400)
    np.testing.assert_allclose(fit(X, y), true, atol=0.02)
    stats = report(X @ fit(X, y), y)
    assert stats["n"] == 400 and stats["r"] > 0.99 and abs(stats["me"]) < 1e-9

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


# -- the conflict rules: synchronised (steps) and asynchronous (time windows) ------------
def _task_actions(scene, robot: int, entry_x: float, slot: int, task: int, durations=(1.5, 1.5, 2.0, 1.8)):
    """The four geometric-mode actions of a task whose pick enters at ``entry_x`` (payloads as task_motions)."""
    from dual_retrieval_env.mmas.schedule import TASK_ACTIONS, Action

    legs = [time_model.Leg(role, entry_x, slot) for role in ("carry_out", "place", "return")]
    return [Action(robot, kind, 0, d, task, m) for kind, d, m in zip(TASK_ACTIONS, durations, [entry_x, *legs])]


def _holds(actions):
    from dual_retrieval_env.mmas.schedule import hold_action

    return [hold_action(b, a, 0.7) for b, a in zip(actions, actions[1:])]


def _pairs():
    """Actions of robot 0 (entering on either side) against robot 1's, holds included."""
    scene = _scenes(1)[0]
    own, other = scene.robots[0][0], scene.robots[1][0]
    near, far = own + 0.2 * (other - own), own + 0.8 * (other - own)  # own side / the other's side
    out = []
    for entry in (near, far):
        mine = _task_actions(scene, 0, entry, 1, task=1)
        theirs = _task_actions(scene, 1, other, 0, task=0)
        for a in mine + _holds(mine):
            for b in theirs + _holds(theirs):
                out.append((a, b))
    return scene, out


def test_roles_of_the_geometric_payloads():
    scene = _scenes(1)[0]
    o = min(tgraph.accessible(scene, 0))
    from dual_retrieval_env.mmas.schedule import TASK_ACTIONS, Action

    actions = [Action(0, k, o, 1.0, 0, m) for k, m in zip(TASK_ACTIONS, time_model.task_motions(scene, 0, o, 2))]
    assert [time_model.action_role(a) for a in actions] == ["pick", "carry_out", "place", "return"]
    assert [time_model.action_role(h) for h in _holds(actions)] == ["wait_grasp", "wait_standby", "wait_slot"]
    assert time_model.task_motions(scene, 0, o) == (time_model.pick_entry_x(scene, 0, o), None, None, None)
    assert set(time_model.ROLES) >= {r for pair in time_model.CONFLICT_WINDOWS for r in pair}


def test_windows_are_fractions():
    for (ra, rb), windows in time_model.CONFLICT_WINDOWS.items():
        for role, (lo, hi) in zip((ra, rb), windows):
            assert 0.0 <= lo < hi <= 1.0
            if role.startswith("wait"):  # a hold is a pose held all along
                assert (lo, hi) == (0.0, 1.0)


def test_window_rule_needs_an_overlap_and_is_symmetric():
    scene, pairs = _pairs()
    rng = np.random.default_rng(3)
    hits = 0
    for a, b in pairs:
        for _ in range(20):
            sa, sb = rng.uniform(0, 4, 2)
            v = time_model.actions_conflict_at(scene, a, sa, b, sb)
            assert v == time_model.actions_conflict_at(scene, b, sb, a, sa)
            hits += v
            if sa + a.duration <= sb or sb + b.duration <= sa:
                assert not v
        # Touching intervals do not overlap.
        assert not time_model.actions_conflict_at(scene, a, 0.0, b, a.duration)
        assert not time_model.actions_conflict_at(scene, b, 0.0, a, b.duration)
    assert hits  # the rule does fire


def test_window_rule_conflicts_only_on_the_other_side_and_inside_the_windows():
    scene, pairs = _pairs()
    own, other = scene.robots[0][0], scene.robots[1][0]
    for a, b in pairs:
        roles = (time_model.action_role(a), time_model.action_role(b))
        entry = a.motion.before if a.kind == "wait" else a.motion
        entry = entry.entry_x if isinstance(entry, time_model.Leg) else entry
        if roles not in time_model.CONFLICT_WINDOWS:
            assert not any(time_model.actions_conflict_at(scene, a, 0.0, b, d) for d in np.arange(-3, 3, 0.05))
            continue
        (a0, a1), (b0, b1) = time_model.CONFLICT_WINDOWS[roles]
        # Where the two windows just meet, and half a window further apart.
        d_in = a0 * a.duration - b0 * b.duration + 0.01  # b's window opens just after a's does
        d_out = a1 * a.duration - b0 * b.duration + 0.01  # b's window opens just after a's closes
        side = abs(entry - other) < abs(entry - own)
        assert time_model.actions_conflict_at(scene, a, 0.0, b, d_in) == side
        assert not time_model.actions_conflict_at(scene, a, 0.0, b, d_out)


def test_sync_rule_unchanged():
    """actions_conflict: a pick against the other robot's place or standby (either standby), when
    its entry is nearer the other robot's base; holds, and role-less payloads, as before."""
    scene, pairs = _pairs()
    own, other = scene.robots[0][0], scene.robots[1][0]
    for a, b in pairs:
        for x, y in ((a, b), (b, a)):
            pick, rest = (x, y) if x.kind == "pick" else (y, x)
            expected = (
                pick.kind == "pick"
                and rest.kind in ("place", "standby")
                and abs(pick.motion - scene.robots[rest.robot][0]) < abs(pick.motion - scene.robots[pick.robot][0])
            )
            assert time_model.actions_conflict(scene, x, y) == expected
    assert own != other


def test_role_less_standbys_fall_back_to_the_whole_overlap():
    """A standby without a leg (task_motions without a slot) is not told carry-out from return:
    the rule over the whole overlap, as before the windows."""
    from dataclasses import replace

    scene, pairs = _pairs()
    for a, b in pairs:
        if "wait" in (a.kind, b.kind) or "standby" not in (a.kind, b.kind):
            continue
        a0 = replace(a, motion=a.motion if a.kind == "pick" else None)
        b0 = replace(b, motion=b.motion if b.kind == "pick" else None)
        for d in np.arange(-3, 3, 0.25):
            overlap = max(0.0, d) < min(a.duration, d + b.duration)
            assert time_model.actions_conflict_at(scene, a0, 0.0, b0, d) == (
                overlap and time_model.actions_conflict(scene, a0, b0)
            )


def test_fitted_geometry_is_the_fitted_part_of_geometry() -> None:
    scene = Scene.sample(12, np.random.default_rng(4))
    for robot in (0, 1):
        for o in tgraph.accessible(scene, robot):
            full, fitted = time_model.geometry(scene, robot, o, 2), time_model.fitted_geometry(scene, robot, o, 2)
            assert set(fitted) == time_model.FITTED_FEATURES | {"drop", "radius"}
            assert all(fitted[k] == full[k] for k in fitted)  # the same arithmetic, bit for bit
    assert time_model.TimeModel()._terms is not None
    assert time_model.TimeModel(coefficients=None)._terms is None


def test_compiled_fits_are_the_python_fits_float_for_float() -> None:
    """The fitted models' sums, compiled with their features, are those of
    :meth:`TimeModel.movement` and the exit model over :func:`geometry` in Python: a model
    with one more feature outside the compiled ones (its coefficient 0, so the sums are
    the same) takes the Python way."""
    from dual_retrieval_env.mmas import time_model_kernel

    assert len(time_model._VECTOR) == time_model_kernel.N_FEATURES
    compiled = TimeModel()
    python = TimeModel(
        coefficients={k: {**c, "path": 0.0} for k, c in DEFAULT_COEFFICIENTS.items()},
        exit_coefficients={**time_model.DEFAULT_EXIT_COEFFICIENTS, "path": 0.0},
    )
    assert compiled._terms is not None and python._terms is None
    rng, checked = np.random.default_rng(3), 0
    for scene in _scenes(4, 20):
        while scene.target_present:
            movable = [(r, o) for r in range(scene.num_robots) for o in sorted(tgraph.accessible(scene, r))]
            if not movable:
                break
            for r, o in movable:
                slot, speed = int(rng.integers(0, 9)), float(rng.choice([0.5, 1.0, 1.7]))
                assert compiled.task_timing(scene, r, o, slot, speed) == python.task_timing(scene, r, o, slot, speed)
                checked += 1
            scene = scene.after_relocation(movable[int(rng.integers(len(movable)))][1])
    assert checked > 100


def test_pairwise_sum_is_numpys_sum() -> None:
    """The compiled path length sums its legs as ``np.sum`` does, past 8 and 128 terms too."""
    from dual_retrieval_env.mmas.time_model_kernel import pairwise_sum

    rng = np.random.default_rng(0)
    for n in [*range(0, 300), 1000, 1031, 4099]:
        a = rng.standard_normal(n) * 10 ** rng.uniform(-3, 3, n)
        assert pairwise_sum(a, 0, n) == float(np.sum(a)), n


def test_geometry_is_the_numpy_reference_float_for_float():
    """The float form of the task geometry gives exactly the numpy form's features, on
    every accessible task of states along random relocations (paths of many hops too)."""
    import reference_time_model

    rng = np.random.default_rng(7)
    checked = 0
    for n in (8, 20, 30):
        for k in range(4):
            scene = Scene.sample(n, np.random.default_rng(900 + 10 * n + k))
            while scene.target_present:
                acc = [sorted(tgraph.accessible(scene, r)) for r in range(scene.num_robots)]
                for r, objs in enumerate(acc):
                    for o in objs:
                        slot = int(rng.integers(0, 9))
                        assert time_model.geometry(scene, r, o, slot) == reference_time_model.geometry(
                            scene, r, o, slot
                        ), (n, k, r, o)
                        checked += 1
                movable = [(r, o) for r, objs in enumerate(acc) for o in objs]
                if not movable:
                    break
                r, o = movable[int(rng.integers(len(movable)))]
                scene = scene.after_relocation(o)
    assert checked > 300

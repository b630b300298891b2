"""Tests of the time parameterisation (pure, no simulator): exact polyline, limits, rest."""

from itertools import pairwise

import numpy as np
import pytest

from dual_retrieval_env.arm import time_parameterisation as tp

TOL = 1.01  # 1 % on finite-difference accelerations


def _densify(waypoints, n=40):
    """Dense samples along straight segments, as MotionPlanner.densify (first included)."""
    out = [waypoints[0][None]]
    for a, b in pairwise(waypoints):
        s = np.arange(1, n + 1)[:, None] / n
        out.append(a + s * (b - a))
    return np.concatenate(out)


WAYPOINTS = [
    np.zeros(7),
    np.array([1.0, 0.5, -0.3, 0.0, 0.2, 0.0, 0.1]),
    np.array([1.2, 0.4, -0.3, -0.5, 0.2, 0.3, 0.1]),
    np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]),
    np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.02]),  # a short move of joint 7 alone
]
PATHS = {
    "corners": _densify(WAYPOINTS),
    "single": _densify(WAYPOINTS[:2], n=3),
    "reversal": _densify([np.zeros(7), np.full(7, 0.3), np.zeros(7)], n=25),
    "uneven": np.concatenate([_densify(WAYPOINTS[:2], n=7), _densify(WAYPOINTS[1:3], n=200)[1:]]),
}
SCALINGS = [(1.0, 1.0), (0.5, 0.5), (0.1, 0.1), (1.0, 0.2), (0.3, 1.0)]


def _fd(path, t):
    v = np.diff(path, axis=0) / np.diff(t)[:, None]
    a = 2 * np.diff(v, axis=0) / (t[2:] - t[:-2])[:, None]
    return v, a


def _on_polyline(q, waypoints, atol=1e-9):
    """Whether q lies on some straight segment between consecutive waypoints."""
    for a, b in pairwise(waypoints):
        d = b - a
        s = np.clip((q - a) @ d / (d @ d), 0, 1)
        if np.linalg.norm(a + s * d - q) < atol:
            return True
    return False


@pytest.mark.parametrize("name", sorted(PATHS))
@pytest.mark.parametrize("vs, acs", SCALINGS)
def test_limits_and_rest(name, vs, acs):
    path = PATHS[name]
    tm = tp.time_path(path, max_velocity_scaling_factor=vs, max_acceleration_scaling_factor=acs)
    t = tm.t
    assert t.shape == (len(path),) and t[0] == 0.0 and np.all(np.diff(t) > 0)
    assert tm.qd.shape == path.shape
    np.testing.assert_array_equal(tm.qd[0], 0.0)
    np.testing.assert_array_equal(tm.qd[-1], 0.0)
    v, a = _fd(path, t)
    vmax, amax = tp.PANDA_VMAX * vs, tp.PANDA_AMAX * acs
    assert np.all(np.abs(v) <= vmax * (1 + 1e-9))
    assert np.all(np.abs(a) <= amax * TOL)
    assert np.all(np.abs(tm.qd) <= vmax * (1 + 1e-9))
    # From rest under the acceleration limit: mean speed over the first / last step
    # is at most sqrt(a |dq| / 2) per joint.
    for step, dt in ((path[1] - path[0], t[1] - t[0]), (path[-1] - path[-2], t[-1] - t[-2])):
        assert np.all(np.abs(step) / dt <= np.sqrt(amax * np.abs(step) / 2) * TOL + 1e-12)


def test_continuous_motion_stays_on_the_polyline_and_within_limits():
    path = PATHS["corners"]
    tm = tp.time_path(path, max_velocity_scaling_factor=0.7, max_acceleration_scaling_factor=0.6)
    # at the stamps, the executed motion is the sample itself
    for q, t in zip(path, tm.t):
        np.testing.assert_allclose(tm.state(t)[0], q, atol=1e-8)
    vmax, amax = tp.PANDA_VMAX * 0.7, tp.PANDA_AMAX * 0.6
    jmax = tp.PANDA_JMAX * 0.6
    for t in np.linspace(0, tm.duration, 3001):
        q, qd, qdd = tm.state(t)
        assert _on_polyline(q, WAYPOINTS)
        assert np.all(np.abs(qd) <= vmax * (1 + 1e-9)) and np.all(np.abs(qdd) <= amax * (1 + 1e-9))
    # jerk: finite differences of the analytic acceleration on a fine grid
    grid = np.linspace(0, tm.duration, 20001)
    acc = np.array([tm.state(t)[2] for t in grid])
    jerk = np.diff(acc, axis=0) / np.diff(grid)[:, None]
    assert np.all(np.abs(jerk) <= jmax * TOL)


def test_segments_are_the_straight_pieces():
    path = PATHS["corners"]
    tm = tp.time_path(path)
    assert len(tm.segments) == len(WAYPOINTS) - 1
    for seg, a, b in zip(tm.segments, WAYPOINTS, WAYPOINTS[1:]):
        np.testing.assert_allclose(seg.q0, a, atol=1e-12)
        np.testing.assert_allclose(seg.q1, b, atol=1e-12)
    # the arm stops at every corner
    idx = tp.corners(path)
    np.testing.assert_array_equal(tm.qd[idx], 0.0)
    assert np.abs(tm.qd[idx[1] - 1]).max() > 0 and np.abs(tm.qd[idx[1] + 1]).max() > 0  # moving around it


def test_halving_velocity_scaling_lengthens_a_long_move():
    path = _densify([np.zeros(7), np.array([2.5, 1.0, -1.5, -1.0, 1.0, 1.0, 2.0])], n=300)
    fast = tp.time_path(path).duration
    slow = tp.time_path(path, max_velocity_scaling_factor=0.5).duration
    # a long move cruises: nearly twice as long, never more
    assert 1.7 * fast < slow <= 2 * fast + 1e-9


def test_one_sample_path_is_at_rest():
    tm = tp.time_path(np.zeros((1, 7)))
    np.testing.assert_array_equal(tm.t, [0.0])
    np.testing.assert_array_equal(tm.qd, np.zeros((1, 7)))


@pytest.mark.parametrize("bad", [0.0, -0.1, 1.01, float("nan"), float("inf"), "1", None, True])
@pytest.mark.parametrize("arg", ["max_velocity_scaling_factor", "max_acceleration_scaling_factor"])
def test_scaling_outside_unit_interval_raises(arg, bad):
    with pytest.raises(ValueError, match=arg):
        tp.time_path(PATHS["single"], **{arg: bad})


def test_repeated_samples_are_rejected_and_droppable():
    path = np.concatenate([PATHS["single"][:2], PATHS["single"][1:]])
    with pytest.raises(ValueError, match="repeated"):
        tp.time_path(path)
    np.testing.assert_array_equal(tp.drop_repeats(path), PATHS["single"])


def test_gripper_times_from_finger_travel():
    assert tp.FINGER_SPEED == 0.05 and tp.FINGER_MAX_OPENING == 0.04
    # radius 0.03: open to 0.036, close to 0.030 -> 6 mm at 0.05 m/s
    assert tp.close_time(0.03) == pytest.approx(0.12)
    assert tp.open_time(0.03) == pytest.approx(0.12)
    assert pytest.approx(0.12) == tp.DEFAULT_GRIPPER_TIME
    # a wide cylinder: the opening is capped at 0.04, so the travel is shorter
    assert tp.close_time(0.037) == pytest.approx(0.003 / 0.05)
    with pytest.raises(ValueError, match="finger_speed"):
        tp.gripper_time(0.01, 0.0)

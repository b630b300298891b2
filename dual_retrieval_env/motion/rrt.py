"""OMPL RRTConnect in joint space, deterministic and budgeted by collision checks.

The planner the paper used (through MoveIt), here through OMPL's Python bindings
(ompl 2.x, nanobind). Two things make it fit a reproducible benchmark:

* Determinism: ``ompl.util.RNG.setSeed`` is called with a per-query seed right
  before a fresh ``SimpleSetup`` is built, so the same query gives the same path
  even after other queries in between.
* No wall clock: planning and simplification stop on a budget of validity checks
  (a ``PlannerTerminationCondition`` over a check counter), never on time.

Edges are validated by the caller's own segment check, so OMPL samples motions
exactly like the straight-line checks of :mod:`dual_retrieval_env.motion`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

ou.setLogLevel(ou.LogLevel.LOG_NONE)

#: Validity checks allowed for shortcutting a found path.
SIMPLIFY_CHECKS = 3000


class _SegmentValidator(ob.MotionValidator):
    """An OMPL motion validator delegating to ``segment_ok(q0, q1)``."""

    def __init__(self, si: ob.SpaceInformation, segment_ok: Callable[[np.ndarray, np.ndarray], bool], dim: int) -> None:
        super().__init__(si)
        self._segment_ok, self._dim = segment_ok, dim

    def checkMotion(self, s1, s2, *args) -> bool:  # noqa: N802 - OMPL API
        return self._segment_ok(_vec(s1, self._dim), _vec(s2, self._dim))


def _vec(s, dim: int) -> np.ndarray:
    return np.array([s[j] for j in range(dim)])


def _over(checks: Callable[[], int], tighten: Callable[[], bool] | None, base: int, limit: int) -> bool:
    """Whether more than ``limit`` checks were made since ``base``, the count made exact as far as needed."""
    while checks() - base > limit:
        if tighten is None or not tighten():
            return True
    return False


def rrt_connect(
    lower: Sequence[float],
    upper: Sequence[float],
    state_ok: Callable[[np.ndarray], bool],
    segment_ok: Callable[[np.ndarray, np.ndarray], bool],
    q0: np.ndarray,
    q1: np.ndarray,
    *,
    seed: int,
    checks: Callable[[], int],
    budget: int,
    tighten: Callable[[], bool] | None = None,
    new_phase: Callable[[], None] | None = None,
) -> list[np.ndarray] | None:
    """Plan q0 -> q1 with RRTConnect, then simplify.

    ``checks`` may over-count (a lazy segment check that stopped early may report the
    checks the in-order scan would at most have made) if ``tighten`` is given: it
    lowers the count towards the exact one by one step and returns False once it is
    exact. The budget is then judged on the exact count, tightened only when the
    upper bound exceeds it, so planning stops exactly where it would with the exact
    count. ``new_phase`` is called before planning and before simplifying (the
    count's slack from before must no longer be tightened away: each phase's budget
    is measured from its own start).

    Args:
        lower: Joint lower limits.
        upper: Joint upper limits.
        state_ok: Validity of one configuration.
        segment_ok: Validity of the straight segment between two configurations.
        q0: Start configuration.
        q1: Goal configuration.
        seed: Per-query seed (any non-negative int).
        checks: Returns the running count of validity checks.
        budget: Checks allowed for planning before giving up.
        tighten: Makes ``checks()`` exact one step at a time (None: it is exact).
        new_phase: Marks the start of planning and of simplification.

    Returns:
        Waypoints from q0 to q1 (simplified), or None if the budget ran out.
    """
    dim = len(q0)
    ou.RNG.setSeed(seed % (2**31 - 1) + 1)  # OMPL rejects seed 0
    space = ob.RealVectorStateSpace(dim)
    bounds = ob.RealVectorBounds(dim)
    for j in range(dim):
        bounds.setLow(j, float(lower[j]))
        bounds.setHigh(j, float(upper[j]))
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    ss.setStateValidityChecker(lambda s: state_ok(_vec(s, dim)))
    si = ss.getSpaceInformation()
    si.setMotionValidator(_SegmentValidator(si, segment_ok, dim))
    start, goal = space.allocState(), space.allocState()
    for j in range(dim):
        start[j], goal[j] = float(q0[j]), float(q1[j])
    ss.setStartAndGoalStates(start, goal)
    ss.setPlanner(og.RRTConnect(si))
    if new_phase is not None:
        new_phase()
    c0 = checks()
    solved = ss.solve(ob.PlannerTerminationCondition(lambda: _over(checks, tighten, c0, budget)))
    if not solved or not ss.haveExactSolutionPath():
        return None
    if new_phase is not None:
        new_phase()
    c1 = checks()
    ss.simplifySolution(ob.PlannerTerminationCondition(lambda: _over(checks, tighten, c1, SIMPLIFY_CHECKS)))
    path = ss.getSolutionPath()
    return [_vec(path.getState(i), dim) for i in range(path.getStateCount())]

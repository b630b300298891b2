"""The motion layer's own verdict on a (robot, object) pair, independent of the T-graph.

:func:`motion_feasible` answers: could a careful user get a full relocation task
(pick, carry out, place, back to standby: a successful
:meth:`~dual_retrieval_env.motion.MotionPlanner.plan_task`) for ``obj`` with
``robot`` in the current scene, from *any* approach worth trying? It never consults
the T-graph, so the T-graph can be judged against it by precision and recall
(``benchmarks/validate_tgraph.py``).

The approaches tried (:func:`approaches`) are, merged and ordered by how far they
turn the wrist from the robot's base-to-object bearing (the arm's success rate falls
with that angle, so successes come early and the search stops there):

* ``None``: straight from the robot base (the bearing itself);
* a fan of entry directions into the object, ``FAN_MIN`` to ``FAN_MAX`` deg from +y
  (the shelf's depth axis) every ``FAN_STEP`` deg;
* the vacated spots of relocated objects (``scene.removed``), approached from.

``plan_task`` brings the hand straight in from the opening along the direction from
``approach_from`` to the object, so a fan direction is passed as a point
``FAN_LENGTH`` behind the object along it; a vacated spot is approached straight in
from the opening in front of it, then on to the object (``approach_path``).

Determinism: the motion planner is seeded per query and budgets RRTConnect by
collision checks, so the verdict depends only on the scene and the planner's seed;
no wall clock enters the result.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dual_retrieval_env.arm.capability import ENTRY_Y
from dual_retrieval_env.world.scene import Scene

__all__ = [
    "FAN_LENGTH",
    "FAN_MAX",
    "FAN_MIN",
    "FAN_STEP",
    "Approach",
    "Feasibility",
    "approaches",
    "motion_feasibility",
    "motion_feasible",
]

FAN_MIN = -80.0  #: first entry direction (deg from +y; negative turns towards -x)
FAN_MAX = 80.0  #: last entry direction (deg from +y; steeper ones cannot come in through the opening)
FAN_STEP = 10.0  #: angular step of the entry fan (deg)
FAN_LENGTH = 0.30  #: distance (m) of a fan direction's approach point behind the object

#: One approach: ``None`` (from the robot base) or an (x, y) point to approach from.
Approach = tuple[float, float] | None


@dataclass(frozen=True)
class Feasibility:
    """The motion layer's verdict on one (robot, object) pair.

    Attributes:
        feasible: Whether some approach gave a full ``plan_task`` success.
        approach: The approach that succeeded (None is also "from the base"; see
            ``kind``), or None when infeasible.
        kind: How the successful approach was made: "base", "fan" or "vacated";
            None when infeasible.
        angle: Direction of the successful approach into the object, deg from +y;
            None when infeasible.
        deviation: Angle (deg) between that direction and the base-to-object
            bearing (the wrist's yaw off its neutral); None when infeasible.
        attempts: ``plan_task`` calls made (the successful one included).
        reason: The last failure's reason (None if the first attempt succeeded).
        collision_checks: Collision queries spent over all attempts.
    """

    feasible: bool
    approach: Approach
    kind: str | None
    angle: float | None
    deviation: float | None
    attempts: int
    reason: str | None
    collision_checks: int


def _bearing(scene: Scene, robot: int, obj: int) -> np.ndarray:
    """Unit vector from the robot base to the object (the zero-yaw approach)."""
    d = scene.positions[obj] - np.asarray(scene.robots[robot], dtype=float)
    return d / np.linalg.norm(d)


def _angle_from_y(d: np.ndarray) -> float:
    """Direction ``d`` as an angle (deg) from +y, positive towards +x."""
    return float(np.degrees(np.arctan2(d[0], d[1])))


def approaches(
    scene: Scene, robot: int, obj: int, *, step: float = FAN_STEP
) -> list[tuple[str, Approach, float, float]]:
    """Every approach :func:`motion_feasible` tries for (robot, obj), in trial order.

    Args:
        scene: The current scene.
        robot: Robot index.
        obj: Object index.
        step: Angular step of the entry fan (deg).

    Returns:
        ``(kind, approach_from, angle, deviation)``: ``kind`` is "base", "fan" or
        "vacated"; ``approach_from`` is what ``plan_task`` takes; ``angle`` is the
        direction into the object in deg from +y; ``deviation`` its angle (deg)
        from the base-to-object bearing. Ordered by deviation from the
        base-to-object bearing (ties keep base, fan, vacated order); directions
        within 0.5 deg of an earlier one are dropped, since ``plan_task`` would
        plan the same grasp.
    """
    _check_indices(scene, robot, obj)
    p = scene.positions[obj]
    bearing = _bearing(scene, robot, obj)
    cands: list[tuple[str, Approach, np.ndarray]] = [("base", None, bearing)]
    for deg in np.arange(FAN_MIN, FAN_MAX + 1e-9, step):
        d = np.array([np.sin(np.radians(deg)), np.cos(np.radians(deg))])
        cands.append(("fan", (float(p[0] - FAN_LENGTH * d[0]), float(p[1] - FAN_LENGTH * d[1])), d))
    for u in sorted(scene.removed):
        d = p - scene.positions[u]
        if np.linalg.norm(d) > 1e-6:
            spot = (float(scene.positions[u][0]), float(scene.positions[u][1]))
            cands.append(("vacated", spot, d / np.linalg.norm(d)))
    dev = [float(np.arccos(np.clip(d @ bearing, -1.0, 1.0))) for _, _, d in cands]
    out: list[tuple[str, Approach, float, float]] = []
    for k in sorted(range(len(cands)), key=lambda k: dev[k]):  # stable: base first on ties
        kind, a, d = cands[k]
        ang = _angle_from_y(d)
        if all(abs(ang - prev) > 0.5 for _, _, prev, _ in out):
            out.append((kind, a, ang, float(np.degrees(dev[k]))))
    return out


def _check_indices(scene: Scene, robot: int, obj: int) -> None:
    if not 0 <= robot < scene.num_robots:
        raise ValueError(f"robot {robot} out of range [0, {scene.num_robots})")
    if not 0 <= obj < scene.n_objects:
        raise ValueError(f"object {obj} out of range [0, {scene.n_objects})")
    if obj not in scene.present:
        raise ValueError(f"object {obj} is not present (already relocated)")


def motion_feasibility(
    scene: Scene, robot: int, obj: int, *, planner=None, reset: bool = True, step: float = FAN_STEP
) -> Feasibility:
    """Try every approach of :func:`approaches` until ``plan_task`` succeeds.

    Args:
        scene: The current scene (``removed`` objects are gone; their spots are
            approach origins).
        robot: Robot index.
        obj: Object index (must be present).
        planner: An existing :class:`~dual_retrieval_env.motion.MotionPlanner` for
            the scene's shelf and robots (e.g. ``execution.PlannedExecutor(scene, 1.0).planner``),
            so that many queries share one Sim. None: a Sim is built and closed.
        reset: Reset ``planner`` with ``scene`` first (re-bases the arms, forgets
            place-slot occupancy so the first slot is used). Pass False only when
            the caller has just reset it with this scene's shelf and robots.
        step: Angular step of the entry fan (deg).

    Returns:
        The verdict with the successful approach or the last failure's reason.

    Raises:
        ValueError: If ``robot`` or ``obj`` is out of range or ``obj`` is not present.
    """
    _check_indices(scene, robot, obj)
    trials = approaches(scene, robot, obj, step=step)
    own = planner is None
    if own:  # local imports: they start pybullet
        from dual_retrieval_env.motion import MotionPlanner
        from dual_retrieval_env.motion.robots import make_robots
        from dual_retrieval_env.sim.client import Sim

        sim = Sim(scene.shelf)
        planner = MotionPlanner(sim, make_robots(sim, scene), speed=1.0)
    try:
        if own or reset:
            planner.reset(scene)
        return _try_all(scene, robot, obj, planner, trials)
    finally:
        if own:
            sim.close()


def _try_all(scene: Scene, robot: int, obj: int, planner, trials) -> Feasibility:
    """First success over ``trials``; otherwise the last failure's reason."""
    reason, checks = None, 0
    for n, (kind, approach, angle, dev) in enumerate(trials, start=1):
        if kind == "vacated":  # straight in to the vacated spot, then on to the object
            spot = np.asarray(approach, dtype=float)
            path = np.vstack([(spot[0], ENTRY_Y), spot, scene.positions[obj]])
            tm = planner.plan_task(scene, robot, obj, approach_path=path)
        else:
            tm = planner.plan_task(scene, robot, obj, approach_from=approach)
        checks += tm.collision_checks
        if tm.ok:
            return Feasibility(True, approach, kind, angle, dev, n, reason, checks)
        reason = tm.reason
    return Feasibility(False, None, None, None, None, len(trials), reason, checks)


def motion_feasible(
    scene: Scene, robot: int, obj: int, *, planner=None, reset: bool = True, step: float = FAN_STEP
) -> bool:
    """Whether the motion layer can relocate ``obj`` with ``robot`` from any approach.

    A full ``MotionPlanner.plan_task`` success (pick, carry out, place, standby)
    along one of :func:`approaches`, whatever the T-graph says. Arguments and
    errors as :func:`motion_feasibility`.
    """
    return motion_feasibility(scene, robot, obj, planner=planner, reset=reset, step=step).feasible

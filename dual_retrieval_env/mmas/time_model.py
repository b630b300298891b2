"""The time model of ``motion="geometric"`` (pure, no simulator): per-kind linear fits.

In the geometry-only mode no arm moves, so each action's duration is predicted
from the scene. The planned motions (``motion="planned"``, :mod:`motion`) are
rest-to-rest jerk-limited joint moves that stop at every corner, so every kind has
a large constant part (the stops, the pre-grasp / lift / retreat legs) plus a part
that grows with how far the joints travel. The joints are not known here, so the
model uses joint-free proxies measured from the T-graph's geometry
(:func:`geometry`):

* ``entry``: the straight Cartesian distance (m) from the standby point to the entry
  point just outside the opening (``motion.ENTRY_Y``) on the access path's first hop:
  the planner joins standby and entry directly in joint space.
* ``inside``: the length (m) of the access path from the entry point to the object,
  along which the hand comes in level (and goes out again, lifted);
* ``reach``: the straight distance (m) from standby to the pre-grasp point (the
  joint-space leg of the previous motion layer; kept for comparison).
* ``bearing``: |angle| (rad) between the base-to-object direction and +y (the
  standby hand points along +y): how far joint 1 turns.
* ``yaw``: |angle| (rad) between the approach direction (the access path's last
  hop, the first approach the motion layer tries) and the base-to-object direction:
  how far the wrist turns the hand off the bearing.
* ``drop``: standby height minus grasp height (m): how far the hand descends.
* ``slot``: angle (rad) of the place slot on its arc around the base, from +y
  towards the outer side (``places.SLOT_ANGLES``): the joint-1 turn of a place.
* ``path``: the old model's end-effector path length (m): standby -> entry point ->
  T-graph access path through vacated spots -> object.

* ``slot0`` .. ``slot3``: 1 for the place slot used (round robin), else 0: the
  place and the return from it are nearly the same joint motion every time, and
  not monotone in the slot angle, so every slot has its own constant;
  ``drop0`` .. ``drop3`` and ``radius0`` .. ``radius3``: ``drop`` and the object's
  radius for the slot used (else 0), each slot's own slope (into slot 1 a wide
  object takes a longer way round).

Each action's duration at ``speed=1`` is ``gripper + sum_f c[kind][f] * x_f``
(``x_const`` = 1) with the gripper close (pick) / open (place) time of the motion
layer (:func:`~dual_retrieval_env.arm.time_parameterisation.close_time`, finger travel over finger speed) and 0 for
the standbys; the movement part is divided by ``speed`` (exact in the
velocity-limited regime). ``FEATURES`` names the features of each kind and
``DEFAULT_COEFFICIENTS`` holds the least-squares fit (s per unit) printed by

    python benchmarks/calibrate_time_model.py --episodes 20 --n-objects 12 20 --workers 2

(360 executed tasks of 80 planned-mode episodes of the ``distance`` and ``random``
policies, seeds 0-19, fitted on half of the 40 instances; ``--data FILE`` keeps the
collected tasks so a refit is seconds):

    pick          | const 0.8271  entry 0.8784  inside 3.9903  bearing -0.5424  yaw -0.5740
    standby_pick  | const 1.1022  entry 0.2466  inside 3.9303  bearing -0.2704  yaw -0.4846
    place         | slot0 1.4780  slot1 -1.6859  slot2 -0.1503  slot3 1.9689
                  | drop0 1.1640  drop1 5.9900  drop2 3.5252  drop3 0.0163
                  | radius0 0.0031  radius1 39.9318  radius2 16.4146  radius3 -0.0099
    standby_place | slot0 1.2488  slot1 -0.3500  slot2 1.5391  slot3 1.7399
                  | drop0 1.4492  drop1 4.6008  drop2 0.3008  drop3 0.3004

Held out (the other 20 instances, 176 tasks) the Pearson r between model and
planned durations is 0.86 (pick), 0.86 (standby after pick), 0.77 (place) and
0.85 (standby after place), mean errors within 0.012 s, MAE 0.17 / 0.16 / 0.06 /
0.03 s. Place varies little (its MAE is 0.06 s), so its r is the lowest. The hand
comes in level along the access path, so the length of that path (``inside``) is
most of a pick, and it replaced the straight ``reach`` to the pre-grasp point. The
previous model (one end-effector speed for every kind, calibrated on the mean only)
is kept as ``TimeModel(coefficients=None)``.

Conflicts. Geometric mode has no trajectories, so a rule says when the two arms would
collide. The synchronised schedule asks :func:`actions_conflict` (a pick beside the
other robot's place or standby, when :func:`pick_conflict` says it enters on that
robot's side). The asynchronous timeline asks :func:`actions_conflict_at`, which adds
when: each action is in the other arm's way during a window of its motion only
(:data:`CONFLICT_WINDOWS`, fractions of its duration), and a pair of roles conflicts
when its two windows overlap in time and the task going in or out enters on the other
robot's side. A pick meets the other arm's place in the middle of both motions, and
its return in all but the last quarter of the return; the carry-out meets the return
in the middle of the return; an arm holding its object at the grasp (its carry-out
delayed) meets the other's place or return in their middle. Every other pair never
conflicts: a carry-out beside a place, or an arm's hold at standby, rarely collides;
a pick beside the other arm's hold at its slot (a yielding return) collides only when
the pick reaches far over, in a short part of the pick, and no window fits those
better than none. Nor do the pairs the asynchronous shelf rule adds (a pick, or the
hold at its grasp, beside the rest of the other arm's carry-out once that object has
left the shelf) or a yielding place (the other arm's hold at standby with its object):
swept over the offsets the shelf rule allows, they collide at 27 of 1,352 points on
the calibration instances and 1 of 1,564 held out, and no window catches more of those
than it would wrongly flag (``--sweep-roles`` below). The windows were fitted, per pair of roles, to the planned verdicts
(``PlannedExecutor.conflict_at``) of every pair the planned timeline checked, swept
over offsets on a 0.1 s grid (holds as 0.1 s probes), by

    python benchmarks/conflicts.py --episodes 12 --n-objects 20 --seed 202 --calibration-seed 101 --workers 2

(Search, Random and Distance in planned mode, async and sync; calibrated on the 12
instances of bench seed 101, reported on the 12 of seed 202), and the new pairs by

    python benchmarks/conflicts.py --episodes 6 --n-objects 20 --seed 202 --calibration-seed 101 \
        --workers 2 --policies search random --no-sync --sweep-roles pick/carry_out \
        wait_grasp/carry_out carry_out/carry_out pick/wait_standby carry_out/wait_standby wait_grasp/wait_standby

which also prints the rule against the timeline's own planned checks with today's
yielding orders and shelf exits: precision 91.9 %, recall 79.6 % (715 held-out checks). Like for like (the
same pairs at the same offsets, the rule's verdict against the planned one):

    instances    points                rule            precision  recall
    calibration  offset sweeps         window          78.6 %     72.0 %
                                       whole overlap   57.7 %     53.2 %
                 the timeline's checks window          93.2 %     68.1 %
                                       whole overlap   72.2 %     67.1 %
    held out     offset sweeps         window          84.0 %     81.6 %
                                       whole overlap   57.1 %     56.6 %
                 the timeline's checks window          87.3 %     76.6 %
                                       whole overlap   66.3 %     74.3 %

("whole overlap": the rule before the windows, :func:`actions_conflict` over the
whole overlap of the two intervals.) Most misses are collisions of tasks that enter
just on their own side (deep objects), which :func:`pick_conflict` lets through, and
a pick beside the other arm's hold at its slot, which collides only when the pick
reaches far over (no window separates those from the rest).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from types import ModuleType
from typing import Mapping, NamedTuple

import numpy as np

from dual_retrieval_env import tgraph
from dual_retrieval_env.arm import capability
from dual_retrieval_env.arm.time_parameterisation import DEFAULT_GRIPPER_TIME, close_time, open_time
from dual_retrieval_env.mmas.schedule import Hold
from dual_retrieval_env.world import places
from dual_retrieval_env.world.scene import Scene

#: The four actions of a task: pick, standby after the pick, place, standby after the place.
KINDS = ("pick", "standby_pick", "place", "standby_place")

#: The roles of a task's actions and of a robot's holds between them (a standby is the
#: carry-out after the pick or the return after the place; a hold is named after where
#: the robot waits: at the grasp after its pick, at standby before its place, at its
#: slot before its return).
ROLES = ("pick", "carry_out", "place", "return", "wait_grasp", "wait_standby", "wait_slot")
#: The roles of an arm going into or coming out of the shelf, whose task's entry point
#: says on which side of the opening it passes (:func:`crosses`).
MOVERS = ("pick", "carry_out", "wait_grasp")
#: The role of a hold, by the role of the action before it.
HOLD_ROLES = {"pick": "wait_grasp", "carry_out": "wait_standby", "place": "wait_slot"}

#: The time-window rule of :func:`actions_conflict_at`: per pair of roles (the arm going
#: into or coming out of the shelf first), the window of each action, as fractions
#: (start, end) of its duration, in which the two arms meet when the first enters on the
#: other robot's side; a hold's window is all of it (the pose is held throughout). Fitted
#: on planned verdicts; the module docs give the command and its precision and recall.
CONFLICT_WINDOWS: dict[tuple[str, str], tuple[tuple[float, float], tuple[float, float]]] = {
    ("carry_out", "return"): ((0.35, 1.0), (0.45, 0.85)),
    ("pick", "place"): ((0.35, 0.75), (0.1, 0.95)),
    ("pick", "return"): ((0.35, 0.85), (0.0, 0.75)),
    ("wait_grasp", "place"): ((0.0, 1.0), (0.3, 0.75)),
    ("wait_grasp", "return"): ((0.0, 1.0), (0.15, 0.65)),
}

#: Features of the shelf-exit model: seconds into the carry-out (at speed 1) after which
#: the carried object is wholly in front of the opening (:meth:`TimeModel.shelf_exit`),
#: the carry-out's own features.
EXIT_FEATURES: tuple[str, ...] = ("const", "entry", "inside", "bearing", "yaw")
#: Fitted shelf-exit coefficients (s per unit of each feature), on the exits planned mode
#: measures (``MotionPlanner.shelf_exit``) by
#: ``python benchmarks/calibrate_time_model.py --episodes 20 --n-objects 12 20 --workers 2``.
#: On the held-out half of its instances (158 tasks): r = 0.837, mean absolute error
#: 0.21 s, mean error -0.002 s; the planned exit comes at 79.9 % of the carry-out on
#: average, so the next pick may start about 0.4 s before the carry-out ends.
DEFAULT_EXIT_COEFFICIENTS: dict[str, float] = {
    "const": 1.2681,
    "entry": -0.9655,
    "inside": 3.3081,
    "bearing": 0.3488,
    "yaw": -0.8012,
}

#: Pre-grasp stand-off of the motion layer (``motion.PRE``; motion imports pybullet).
PRE_GRASP = 0.12
#: Where the motion layer's approach starts, just outside the opening (``motion.ENTRY_Y``).
ENTRY_Y = capability.ENTRY_Y

_SLOTS = tuple(f"slot{k}" for k in range(places.N_SLOTS))
_DROPS = tuple(f"drop{k}" for k in range(places.N_SLOTS))
#: Features of each kind's linear model, in coefficient order (``const`` is 1).
FEATURES: dict[str, tuple[str, ...]] = {
    "pick": ("const", "entry", "inside", "bearing", "yaw"),
    "standby_pick": ("const", "entry", "inside", "bearing", "yaw"),
    "place": _SLOTS + _DROPS + tuple(f"radius{k}" for k in range(places.N_SLOTS)),
    "standby_place": _SLOTS + _DROPS,
}

#: Fitted coefficients (s per unit of each feature); see the module docs for the command.
DEFAULT_COEFFICIENTS: dict[str, dict[str, float]] = {
    "pick": {"const": 0.8271, "entry": 0.8784, "inside": 3.9903, "bearing": -0.5424, "yaw": -0.5740},
    "standby_pick": {"const": 1.1022, "entry": 0.2466, "inside": 3.9303, "bearing": -0.2704, "yaw": -0.4846},
    "place": {
        "slot0": 1.4780,
        "slot1": -1.6859,
        "slot2": -0.1503,
        "slot3": 1.9689,
        "drop0": 1.1640,
        "drop1": 5.9900,
        "drop2": 3.5252,
        "drop3": 0.0163,
        "radius0": 0.0031,
        "radius1": 39.9318,
        "radius2": 16.4146,
        "radius3": -0.0099,
    },
    "standby_place": {
        "slot0": 1.2488,
        "slot1": -0.3500,
        "slot2": 1.5391,
        "slot3": 1.7399,
        "drop0": 1.4492,
        "drop1": 4.6008,
        "drop2": 0.3008,
        "drop3": 0.3004,
    },
}


def _angle(cross: float, dot: float) -> float:
    """Unsigned angle (rad) between two 2-D vectors from their cross and dot products."""
    return abs(math.atan2(cross, dot))


def slot_point(scene: Scene, robot: int, k: int, obj: int) -> np.ndarray:
    """End-effector position when ``obj`` stands in place slot ``k`` of the robot."""
    x, y = places.slot_positions(scene, robot)[k % places.N_SLOTS]
    z = places.SLOT_TOP_Z + float(tgraph.DEFAULT_GEOMETRY.grasp_height(scene.heights[obj]))
    return np.array([x, y, z])


#: The features :func:`fitted_geometry` computes: those of :data:`FEATURES` and :data:`EXIT_FEATURES`.
FITTED_FEATURES: frozenset[str] = frozenset(f for names in FEATURES.values() for f in names) | set(EXIT_FEATURES)


def fitted_geometry(scene: Scene, robot: int, obj: int, slot: int) -> dict[str, float]:
    """The quantities of :func:`geometry` that the fitted models use (:data:`FITTED_FEATURES`).

    The compiled features (:mod:`~dual_retrieval_env.mmas.time_model_kernel`) that
    :meth:`TimeModel.task_timing` sums with the fits' coefficients in the same call, here
    by name; :func:`geometry` adds the rest.

    Raises:
        ValueError: If ``obj`` is not accessible to ``robot`` under the T-graph.
    """
    return _geometry(scene, robot, obj, slot, full=False)


def geometry(scene: Scene, robot: int, obj: int, slot: int) -> dict[str, float]:
    """Every joint-free quantity of task (robot, obj) placing in ``slot`` (module docs).

    Raises:
        ValueError: If ``obj`` is not accessible to ``robot`` under the T-graph.
    """
    return _geometry(scene, robot, obj, slot, full=True)


def _geometry(scene: Scene, robot: int, obj: int, slot: int, full: bool) -> dict[str, float]:
    g = _task_vector(scene, robot, obj, slot, _NO_TERMS)
    features = dict(zip(_VECTOR, g))
    if not full:
        return features
    # The rest in numpy: only the calibration and the studies of the time model ask.
    z, ax, ay = g[len(_VECTOR) : len(_VECTOR) + 3]
    path = tgraph.access_path(scene, robot, obj)
    standby, target = np.array(_standby(scene, robot)), path[-1]
    rx, ry = (float(c) for c in target - np.asarray(scene.robots[robot], dtype=float))
    pts3 = np.column_stack([path, np.full(len(path), z)])
    pre = np.r_[target - PRE_GRASP * np.array([ax, ay]), z]
    side = places.outer_side(scene, robot)
    slot_pt = slot_point(scene, robot, slot, obj)
    return {
        **features,
        "path": float(np.linalg.norm(pts3[0] - standby) + np.linalg.norm(np.diff(pts3, axis=0), axis=1).sum()),
        "reach": float(np.linalg.norm(pre - standby)),
        "outward": math.atan2(side * rx, ry),  # signed bearing, + towards the outer side
        "depth": float(target[1]),
        "lateral": abs(float(target[0]) - float(scene.robots[robot][0])),
        "radius_xy": math.sqrt(rx * rx + ry * ry),
        "hops": float(len(path) - 1),
        "slot": math.radians(places.SLOT_ANGLES[slot % places.N_SLOTS]),
        "place_dist": float(np.linalg.norm(slot_pt - standby)),
    }


#: The features of :func:`_task_vector`'s result, in its order (the kernel's layout), and
#: of the fitted models' coefficients; the grasp height and the approach's x and y follow.
_VECTOR: tuple[str, ...] = (
    "const",
    "entry",
    "inside",
    "bearing",
    "yaw",
    "drop",
    "radius",
    *(f"{name}{k}" for name in ("slot", "drop", "radius") for k in range(places.N_SLOTS)),
)
#: Linear-model terms (:func:`_task_vector`'s ``terms``) of no model: the features alone.
_NO_TERMS = (np.zeros((0, 0), np.int64), np.zeros((0, 0)), np.zeros(0, np.int64))


def _task_vector(scene: Scene, robot: int, obj: int, slot: int, terms: tuple) -> list[float]:
    """:func:`~dual_retrieval_env.mmas.time_model_kernel.task_geometry` of task (robot, obj):
    the fitted features, the grasp height and approach, then the sums of ``terms``.

    Raises:
        ValueError: If ``obj`` is not accessible to ``robot`` under the T-graph.
    """
    path = tgraph.access_path(scene, robot, obj)
    if path is None:
        raise ValueError(f"object {obj} is not accessible to robot {robot}")
    sx, sy, sz = _standby(scene, robot)
    bx, by = scene.robots[robot]
    return (
        _kernel()
        .task_geometry(
            path,
            sx,
            sy,
            sz,
            float(bx),
            float(by),
            float(scene.heights[obj]),
            float(scene.radii[obj]),
            slot,
            tgraph.DEFAULT_GEOMETRY.grasp_below_top,
            ENTRY_Y,
            *terms,
        )
        .tolist()
    )


@functools.lru_cache(maxsize=4096)
def _grip(radius: float) -> tuple[float, float, float, float]:
    """The gripper's part of each action of a task on an object of ``radius``: close at the
    pick, open at the place (cached: a scene's radii recur in every task on them)."""
    return (close_time(radius), 0.0, open_time(radius), 0.0)


@functools.cache
def _kernel() -> ModuleType:
    """:mod:`~dual_retrieval_env.mmas.time_model_kernel`, imported on the first task (numba
    takes about 0.5 s to load, and importing the package stays light)."""
    from dual_retrieval_env.mmas import time_model_kernel as compiled

    return compiled


#: Each layout's standby points as floats, by (robot bases, robot).
_STANDBY: dict[tuple, tuple[float, float, float]] = {}


def _standby(scene: Scene, robot: int) -> tuple[float, float, float]:
    """The robot's standby point (:func:`~dual_retrieval_env.world.places.standby_point`, fixed by
    the bases) as floats."""
    key = (scene.robots, robot)
    point = _STANDBY.get(key)
    if point is None:
        if len(_STANDBY) >= 256:
            _STANDBY.clear()
        x, y, z = places.standby_point(scene, robot).tolist()
        point = _STANDBY[key] = (x, y, z)
    return point


def pick_entry_x(scene: Scene, robot: int, obj: int) -> float | None:
    """The x (m) at which a pick of ``obj`` by ``robot`` enters, in front of the opening:
    the T-graph access path's entry point (None if ``obj`` is not accessible)."""
    path = tgraph.access_path(scene, robot, obj)
    return None if path is None else float(path[0, 0])


def pick_conflict(scene: Scene, picker: int, other: int, entry_x: float) -> bool:
    """geometric mode's arm-vs-arm conflict rule: may a pick by ``picker`` entering at
    ``entry_x`` (:func:`pick_entry_x`) not share a step with a place of ``other``, or
    with its return from the place slot?

    In planned mode those are the motions the sequencer serialises most (a pick
    beside the other arm's place or return; two standbys rarely collide, and a pick
    never meets the other arm's carry-out, which the shelf rule already keeps
    apart). They collide when the picking arm comes in on the other arm's side of the
    opening, where that arm turns between its standby pose and its slots: here, when
    the entry point is nearer in x to the other robot's base than to the picker's.
    ``python benchmarks/time_model_ranking.py`` prints the rule's precision and
    recall against the planned conflict checks, and how the model ranks with it.
    """
    own, them = scene.robots[picker][0], scene.robots[other][0]
    return abs(entry_x - them) < abs(entry_x - own)


class Leg(NamedTuple):
    """Geometric mode's payload of a task's carry-out, place or return (a pick's is its entry x).

    Attributes:
        role: "carry_out", "place" or "return" (:data:`ROLES`): what the window rule
            needs to tell the two standbys apart.
        entry_x: The task's pick entry x (:func:`pick_entry_x`); the carry-out leaves
            the shelf the way the pick came in.
        slot: The place slot of the task (the robot's count of earlier tasks).
    """

    role: str
    entry_x: float | None
    slot: int


def task_motions(scene: Scene, robot: int, obj: int, slot: int | None = None) -> tuple:
    """The motion payloads geometric mode gives a task's four actions.

    The pick's is its entry x (:func:`pick_entry_x`), what :func:`actions_conflict`
    reads. With ``slot`` the carry-out, place and return get a :class:`Leg` each, what
    :func:`actions_conflict_at` reads besides; without, nothing (the synchronised rule
    needs nothing else).
    """
    entry = pick_entry_x(scene, robot, obj)
    if slot is None:
        return (entry, None, None, None)
    return (entry, *(Leg(role, entry, slot) for role in ("carry_out", "place", "return")))


def actions_conflict(scene: Scene, a, b) -> bool:
    """:func:`pick_conflict` for two sequencer actions whose payloads are :func:`task_motions`'.

    Only a pick beside the other robot's place or standby can conflict; a pick without
    a payload (its entry unknown) never does.
    """
    pick, other = (a, b) if a.kind == "pick" else (b, a)
    if pick.kind != "pick" or other.kind not in ("place", "standby") or pick.motion is None:
        return False
    return pick_conflict(scene, pick.robot, other.robot, pick.motion)


def _payload_role(kind: str, payload) -> str | None:
    """The role of an action of ``kind`` with a geometric-mode payload (None: not known)."""
    if kind in ("pick", "place"):
        return kind
    if isinstance(payload, Leg):
        return payload.role
    if kind == "wait" and isinstance(payload, Hold):
        before = _payload_role("pick" if isinstance(payload.before, float) else "standby", payload.before)
        return HOLD_ROLES.get(before) if before else None
    return None


def action_role(action) -> str | None:
    """The role (:data:`ROLES`) of a geometric-mode sequencer action, or None if its payload does not say.

    A standby's role is its :class:`Leg`'s; a hold (a ``"wait"`` with a
    :class:`~dual_retrieval_env.mmas.schedule.Hold` payload) is named after the action
    before it (:data:`HOLD_ROLES`): a pick's payload is a bare entry x.
    """
    return _payload_role(action.kind, action.motion)


def task_entry_x(action) -> float | None:
    """The entry x of the task of a pick, a carry-out or the hold between them."""
    m = action.motion
    if isinstance(m, Hold):
        m = m.before
    if isinstance(m, Leg):
        return m.entry_x
    return m if isinstance(m, float) else None


def actions_conflict_at(
    scene: Scene,
    a,
    start_a: float,
    b,
    start_b: float,
    windows: Mapping[tuple[str, str], tuple[tuple[float, float], tuple[float, float]]] | None = None,
) -> bool:
    """Whether two robots' actions collide, started at these times: the time-window rule.

    The asynchronous schedule's form of :func:`pick_conflict`. A pair of roles listed
    in :data:`CONFLICT_WINDOWS` (the first is the arm coming out of the shelf or going
    in: a pick, a carry-out or the hold between them) conflicts when that arm's task
    enters on the other robot's side (:func:`pick_conflict` on its entry x) and the two
    windows overlap in time: each action is in the other's way only during its window,
    a fraction of its duration (a hold: its whole length). Every other pair of roles
    never conflicts. A pair with an action whose role is unknown (:func:`action_role`:
    a standby of :func:`task_motions` without a slot, or a hold next to one) falls back
    to :func:`actions_conflict` over the whole overlap of the two intervals.
    ``windows`` replaces :data:`CONFLICT_WINDOWS` (to measure another fit).
    """
    windows = CONFLICT_WINDOWS if windows is None else windows
    lo, hi = max(start_a, start_b), min(start_a + a.duration, start_b + b.duration)
    if hi <= lo:
        return False
    ra, rb = action_role(a), action_role(b)
    if ra is None or rb is None:
        return actions_conflict(scene, a, b)
    if (ra, rb) in windows:
        (wa, wb), (mover, sm), (other, so) = windows[ra, rb], (a, start_a), (b, start_b)
    elif (rb, ra) in windows:
        (wa, wb), (mover, sm), (other, so) = windows[rb, ra], (b, start_b), (a, start_a)
    else:
        return False
    if not crosses(scene, mover, other):
        return False
    lo = max(sm + wa[0] * mover.duration, so + wb[0] * other.duration)
    hi = min(sm + wa[1] * mover.duration, so + wb[1] * other.duration)
    return hi > lo


def crosses(scene: Scene, mover, other) -> bool:
    """Whether ``mover`` (a :data:`MOVERS` role) passes the opening on ``other``'s side.

    :func:`pick_conflict` on the entry x of ``mover``'s task. When ``other`` goes in or
    out too (a pick beside the rest of the other arm's carry-out, once that object has
    left the shelf), either task passing on the other's side counts.
    """
    entry = task_entry_x(mover)
    if entry is not None and pick_conflict(scene, mover.robot, other.robot, entry):
        return True
    if action_role(other) not in MOVERS:
        return False
    entry = task_entry_x(other)
    return entry is not None and pick_conflict(scene, other.robot, mover.robot, entry)


def task_features(
    scene: Scene, robot: int, obj: int, slot: int, features: Mapping[str, tuple[str, ...]] | None = None
) -> dict[str, np.ndarray]:
    """Per kind, the feature vector of :data:`FEATURES` (or ``features``)."""
    g = geometry(scene, robot, obj, slot)
    return {k: np.array([g[f] for f in names]) for k, names in (features or FEATURES).items()}


@dataclass(frozen=True, eq=False)
class TimeModel:
    """Durations of the four actions of a task without planning any motion.

    Attributes:
        coefficients: Per kind (:data:`KINDS`), feature name -> coefficient (s per
            unit) of the linear model; the fitted :data:`DEFAULT_COEFFICIENTS` by
            default. None: the old distance model (path length / ``ee_speed`` plus
            ``grasp_time``, the same for every kind).
        ee_speed: End-effector speed (m/s) of the old distance model only.
        grasp_time: Gripper time (s) of the old distance model only; the fitted
            model takes the motion layer's radius-dependent close / open times.
        exit_coefficients: Feature name (:data:`EXIT_FEATURES`) -> coefficient of the
            shelf-exit model; None (or the old distance model): the object counts as in
            the shelf until the carry-out ends.
    """

    coefficients: Mapping[str, Mapping[str, float]] | None = field(default_factory=lambda: DEFAULT_COEFFICIENTS)
    ee_speed: float = 0.6
    grasp_time: float = DEFAULT_GRIPPER_TIME
    exit_coefficients: Mapping[str, float] | None = field(default_factory=lambda: DEFAULT_EXIT_COEFFICIENTS)

    def standby_point(self, scene: Scene, robot: int) -> np.ndarray:
        """End-effector position of the robot at standby (the motion layer's)."""
        return places.standby_point(scene, robot)

    def slot_point(self, scene: Scene, robot: int, k: int, obj: int) -> np.ndarray:
        """End-effector position when ``obj`` stands in place slot ``k`` of the robot."""
        return slot_point(scene, robot, k, obj)

    def movement(self, g: Mapping[str, float]) -> tuple[float, ...]:
        """Movement parts (s, at speed 1) of the four actions from :func:`geometry` output."""
        c = self.coefficients
        return tuple(sum(v * g[f] for f, v in c[k].items()) for k in KINDS)

    def task_durations(self, scene: Scene, robot: int, obj: int, slot: int, speed: float) -> tuple[float, ...]:
        """Durations (pick, standby, place, standby) of task (robot, obj) in seconds.

        Raises:
            ValueError: If ``obj`` is not accessible to ``robot`` under the T-graph.
        """
        return self.task_timing(scene, robot, obj, slot, speed)[0]

    def task_timing(
        self, scene: Scene, robot: int, obj: int, slot: int, speed: float
    ) -> tuple[tuple[float, ...], float | None]:
        """:meth:`task_durations` and :meth:`shelf_exit` of task (robot, obj), from one geometry.

        Raises:
            ValueError: If ``obj`` is not accessible to ``robot`` under the T-graph.
        """
        if self._terms is not None:  # the fitted models, compiled with their features
            sums = _task_vector(scene, robot, obj, slot, self._terms)[len(_VECTOR) + 3 :]
            movement, exit_sum = sums[: len(KINDS)], sums[len(KINDS) :]
        else:
            g = geometry(scene, robot, obj, slot)
            if self.coefficients is None:  # the old distance model
                v = self.ee_speed * speed
                reach, out = g["path"], g["place_dist"]
                return (reach / v + self.grasp_time, reach / v, out / v + self.grasp_time, out / v), None
            movement = self.movement(g)
            exits = [] if self.exit_coefficients is None else [self.exit_coefficients]
            exit_sum = [sum(v * g[f] for f, v in m.items()) for m in exits]
        grip = _grip(float(scene.radii[obj]))
        # A fit is linear, so clamp far outside the data: never below the gripper time.
        durations = tuple(gt + max(m, 0.0) / speed for gt, m in zip(grip, movement))
        # The exit model's time, clamped to the carry-out (None without one).
        out = min(max(exit_sum[0] / speed, 0.0), durations[1]) if exit_sum else None
        return durations, out

    @functools.cached_property
    def _terms(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """The fitted models as :func:`_task_vector`'s terms: per kind (:data:`KINDS`), then the
        exit model, its features' indices and coefficients in the mapping's order.

        None when a model uses a feature outside :data:`FITTED_FEATURES` (or for the old
        distance model): then the full :func:`geometry` serves, in Python.
        """
        if self.coefficients is None:
            return None
        exits = [] if self.exit_coefficients is None else [self.exit_coefficients]
        models = [self.coefficients[k] for k in KINDS] + exits
        if not {f for m in models for f in m} <= FITTED_FEATURES:
            return None
        width = max(len(m) for m in models)
        idx, coef = np.zeros((len(models), width), np.int64), np.zeros((len(models), width))
        for i, m in enumerate(models):
            idx[i, : len(m)] = [_VECTOR.index(f) for f in m]
            coef[i, : len(m)] = [float(v) for v in m.values()]
        return idx, coef, np.array([len(m) for m in models], np.int64)

    def shelf_exit(self, scene: Scene, robot: int, obj: int, slot: int, speed: float) -> float | None:
        """When the carried object has left the shelf, in seconds into the carry-out.

        The fitted exit model, clamped to the carry-out (:meth:`task_durations`); None
        without one (the object counts as in the shelf until the carry-out ends).

        Raises:
            ValueError: If ``obj`` is not accessible to ``robot`` under the T-graph.
        """
        return self.task_timing(scene, robot, obj, slot, speed)[1]

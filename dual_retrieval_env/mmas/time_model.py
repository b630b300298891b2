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
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from dual_retrieval_env import tgraph
from dual_retrieval_env.arm import capability
from dual_retrieval_env.arm.time_parameterisation import DEFAULT_GRIPPER_TIME, close_time, open_time
from dual_retrieval_env.world import places
from dual_retrieval_env.world.scene import Scene

#: The four actions of a task: pick, standby after the pick, place, standby after the place.
KINDS = ("pick", "standby_pick", "place", "standby_place")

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


def _angle(u: np.ndarray, v: np.ndarray) -> float:
    """Unsigned angle (rad) between two 2-D vectors."""
    cross = u[0] * v[1] - u[1] * v[0]
    return abs(math.atan2(cross, float(u @ v)))


def slot_point(scene: Scene, robot: int, k: int, obj: int) -> np.ndarray:
    """End-effector position when ``obj`` stands in place slot ``k`` of the robot."""
    x, y = places.slot_positions(scene, robot)[k % places.N_SLOTS]
    z = places.SLOT_TOP_Z + float(tgraph.DEFAULT_GEOMETRY.grasp_height(scene.heights[obj]))
    return np.array([x, y, z])


def geometry(scene: Scene, robot: int, obj: int, slot: int) -> dict[str, float]:
    """Every joint-free quantity of task (robot, obj) placing in ``slot`` (module docs).

    Raises:
        ValueError: If ``obj`` is not accessible to ``robot`` under the T-graph.
    """
    path = tgraph.access_path(scene, robot, obj)
    if path is None:
        raise ValueError(f"object {obj} is not accessible to robot {robot}")
    z = float(tgraph.DEFAULT_GEOMETRY.grasp_height(scene.heights[obj]))
    standby = places.standby_point(scene, robot)
    pts = np.column_stack([path, np.full(len(path), z)])
    base = np.asarray(scene.robots[robot], dtype=float)
    target = pts[-1, :2]
    radial = target - base
    approach = target - pts[-2, :2]
    approach = approach / max(float(np.linalg.norm(approach)), 1e-9)
    pre = np.r_[target - PRE_GRASP * approach, z]
    # The motion layer joins standby and the entry point just outside the opening in
    # joint space, then brings the hand in level along the access path.
    first = pts[1, :2] - pts[0, :2]
    entry = pts[0, :2] + (ENTRY_Y - pts[0, 1]) / first[1] * first if abs(first[1]) > 1e-9 else pts[0, :2]
    entry3 = np.r_[entry, z]
    inside = np.vstack([entry3, pts[1:]])
    side = places.outer_side(scene, robot)
    slot_pt = slot_point(scene, robot, slot, obj)
    drop, radius = float(standby[2] - z), float(scene.radii[obj])
    in_slot = [float(slot % places.N_SLOTS == k) for k in range(places.N_SLOTS)]  # one-hot
    return {
        "const": 1.0,
        "path": float(np.linalg.norm(pts[0] - standby) + np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()),
        "reach": float(np.linalg.norm(pre - standby)),
        "entry": float(np.linalg.norm(entry3 - standby)),
        "inside": float(np.linalg.norm(np.diff(inside, axis=0), axis=1).sum()),
        "bearing": _angle(radial, np.array([0.0, 1.0])),
        "outward": math.atan2(side * radial[0], radial[1]),  # signed bearing, + towards the outer side
        "yaw": _angle(approach, radial),
        "drop": drop,
        "depth": float(target[1]),
        "lateral": float(abs(target[0] - base[0])),
        "radius_xy": float(np.linalg.norm(radial)),
        "hops": float(len(path) - 1),
        "slot": math.radians(places.SLOT_ANGLES[slot % places.N_SLOTS]),
        "place_dist": float(np.linalg.norm(slot_pt - standby)),
        "radius": radius,
        **{f"slot{k}": h for k, h in enumerate(in_slot)},
        # Per-slot slopes: each slot's place is its own joint motion (module docs).
        **{f"drop{k}": h * drop for k, h in enumerate(in_slot)},
        **{f"radius{k}": h * radius for k, h in enumerate(in_slot)},
    }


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


def task_motions(scene: Scene, robot: int, obj: int) -> tuple[float | None, None, None, None]:
    """The motion payloads geometric mode gives a task's four actions: the pick's entry x
    (:func:`pick_entry_x`), nothing for the others; :func:`actions_conflict` reads them."""
    return (pick_entry_x(scene, robot, obj), None, None, None)


def actions_conflict(scene: Scene, a, b) -> bool:
    """:func:`pick_conflict` for two sequencer actions whose payloads are :func:`task_motions`'.

    Only a pick beside the other robot's place or standby can conflict; a pick without
    a payload (its entry unknown) never does.
    """
    pick, other = (a, b) if a.kind == "pick" else (b, a)
    if pick.kind != "pick" or other.kind not in ("place", "standby") or pick.motion is None:
        return False
    return pick_conflict(scene, pick.robot, other.robot, pick.motion)


def actions_conflict_at(scene: Scene, a, start_a: float, b, start_b: float) -> bool:
    """:func:`actions_conflict` as a time window: the pair conflicts only while both run.

    The asynchronous schedule's form of the rule. Each action occupies its whole
    interval (the rule says nothing about where in its motion an arm is), so a pick
    that the rule pairs with the other arm's place or return starts once that motion
    has ended, or ends before it starts.
    """
    lo, hi = max(start_a, start_b), min(start_a + a.duration, start_b + b.duration)
    return hi > lo and actions_conflict(scene, a, b)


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
    """

    coefficients: Mapping[str, Mapping[str, float]] | None = field(default_factory=lambda: DEFAULT_COEFFICIENTS)
    ee_speed: float = 0.6
    grasp_time: float = DEFAULT_GRIPPER_TIME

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
        g = geometry(scene, robot, obj, slot)
        if self.coefficients is None:  # the old distance model
            v = self.ee_speed * speed
            reach, out = g["path"], g["place_dist"]
            return (reach / v + self.grasp_time, reach / v, out / v + self.grasp_time, out / v)
        r = float(scene.radii[obj])
        grip = (close_time(r), 0.0, open_time(r), 0.0)
        # A fit is linear, so clamp far outside the data: never below the gripper time.
        return tuple(gt + max(m, 0.0) / speed for gt, m in zip(grip, self.movement(g)))

"""The time model's task geometry in numpy, as the package computed it before it moved to
Python floats and then to compiled code (:func:`dual_retrieval_env.mmas.time_model.geometry`): the reference its
test compares with, feature by feature, float for float."""

from __future__ import annotations

import math

import numpy as np

from dual_retrieval_env import tgraph
from dual_retrieval_env.mmas.time_model import ENTRY_Y, PRE_GRASP, slot_point
from dual_retrieval_env.world import places
from dual_retrieval_env.world.scene import Scene


def _angle(u: np.ndarray, v: np.ndarray) -> float:
    """Unsigned angle (rad) between two 2-D vectors."""
    cross = u[0] * v[1] - u[1] * v[0]
    return abs(math.atan2(cross, float(u @ v)))


def geometry(scene: Scene, robot: int, obj: int, slot: int) -> dict[str, float]:
    """Every feature of task (robot, obj) placing in ``slot``, in numpy."""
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
    first = pts[1, :2] - pts[0, :2]
    entry = pts[0, :2] + (ENTRY_Y - pts[0, 1]) / first[1] * first if abs(first[1]) > 1e-9 else pts[0, :2]
    entry3 = np.r_[entry, z]
    inside = np.vstack([entry3, pts[1:]])
    drop, radius = float(standby[2] - z), float(scene.radii[obj])
    in_slot = [float(slot % places.N_SLOTS == k) for k in range(places.N_SLOTS)]
    pre = np.r_[target - PRE_GRASP * approach, z]
    side = places.outer_side(scene, robot)
    slot_pt = slot_point(scene, robot, slot, obj)
    return {
        "const": 1.0,
        "entry": float(np.linalg.norm(entry3 - standby)),
        "inside": float(np.linalg.norm(np.diff(inside, axis=0), axis=1).sum()),
        "bearing": _angle(radial, np.array([0.0, 1.0])),
        "yaw": _angle(approach, radial),
        "drop": drop,
        "radius": radius,
        **{f"slot{k}": h for k, h in enumerate(in_slot)},
        **{f"drop{k}": h * drop for k, h in enumerate(in_slot)},
        **{f"radius{k}": h * radius for k, h in enumerate(in_slot)},
        "path": float(np.linalg.norm(pts[0] - standby) + np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()),
        "reach": float(np.linalg.norm(pre - standby)),
        "outward": math.atan2(side * radial[0], radial[1]),
        "depth": float(target[1]),
        "lateral": float(abs(target[0] - base[0])),
        "radius_xy": float(np.linalg.norm(radial)),
        "hops": float(len(path) - 1),
        "slot": math.radians(places.SLOT_ANGLES[slot % places.N_SLOTS]),
        "place_dist": float(np.linalg.norm(slot_pt - standby)),
    }

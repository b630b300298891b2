"""The arm's corridor surrogate: which present objects a moving arm would touch.

Pure geometry (numpy, no simulator), used by :mod:`dual_retrieval_env.tgraph`.
A corridor is the 2-D band the arm sweeps while the end-effector moves along a
segment; :func:`arm_hits` says which present objects and whether the walls it meets.

The corridor stands in for the real arm, so its width depends on what sweeps at each
height. The numbers in :class:`ArmGeometry` come from the collision meshes of
``franka_panda`` in ``pybullet_data``: ``python benchmarks/arm_bands.py`` poses the
arm in side grasps and prints every one from the mesh vertices, beside the value used.

* The hand (``hand.obj``) spans 0.104 m either side of the grasp point along the
  finger axis and 0.032 m below the grasp axis; its front face is 0.039 m behind the
  grasp point (``finger_reach``) and its back end 0.131 m behind.
* Only the fingers go further: their tips end 7 mm past the grasp point
  (``finger_tip``), each finger 0.026 m thick along the closing axis.
* The wrist (link 6) begins 0.161 m behind the grasp point and hangs to 0.138 m below
  the grasp axis, 0.05-0.08 m to either side; the forearm (link 5) behind it swings
  0.11-0.15 m to one side, depending on the pose. ``wrist_half_width`` = 0.10 m covers
  link 6 and the forearm's narrowest poses; the T-graph's precision and recall against
  the motion layer (``benchmarks/validate_tgraph.py``) are the check of that choice.

Three bands sweep each segment. Each is a swept box with flat ends (a hand's face,
not a round cap: a cap would reach 0.07 m past the hand's face and block the object
behind the one being picked):

* the fingers and the carried cylinder, the whole segment up to ``finger_tip`` past
  the grasp point: half-width carried radius + finger thickness (only the radius for
  an obstacle below the hand);
* the hand body, from its face (``finger_reach`` behind the grasp point) back to the
  start: half-width 0.104 m, for obstacles taller than the hand's lowest point
  (shorter ones pass under the hand);
* the hanging wrist, from ``wrist_setback`` behind the grasp point back: half-width
  ``wrist_half_width``, for every obstacle (it hangs lower than any object top).

The carried object on edge (i, j) is one of its endpoints, so the edge takes the
larger endpoint radius and the lower endpoint grasp height (conservative, and it
keeps the graph independent of which object is carried, so it is built once per
scene). Vacated nodes keep their former object's size for this rule, which makes
relocating an object never remove an edge. Side and back walls bound the bands on
the part of the segment inside the shelf.

Where an arm can grasp at all, and from which directions, is not a hand-set limit
here: it is the robot's measured capability map (:mod:`dual_retrieval_env.arm.capability`),
read by :func:`in_reach` and the entry fan (:mod:`~dual_retrieval_env.tgraph.entry_fan`).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from functools import cache, lru_cache
from types import ModuleType

import numpy as np

from dual_retrieval_env.arm import capability
from dual_retrieval_env.world.memo import scene_cache
from dual_retrieval_env.world.scene import Scene


@dataclass(frozen=True)
class ArmGeometry:
    """Panda dimensions used by the corridor surrogate (metres, see module docs).

    Attributes:
        hand_half_width: Half the hand's extent along the finger axis (hand.obj y).
        finger_width: A finger's thickness along the closing axis (finger.obj y).
        finger_reach: Distance from the grasp point back to the hand body
            (0.105 grasp target - 0.066 hand.obj z max); only fingers sweep there.
        wrist_drop: Lowest point of the hand below the grasp axis (hand.obj x).
        wrist_setback: Distance behind the grasp point where the hanging wrist and
            forearm begin (link 6's front).
        wrist_half_width: Half-width of the wrist and forearm (links 6 and 5).
        grasp_below_top: The grasp axis sits this far below an object's top.
        margin: Safety margin added to every clearance.
        entry_offset: The robot node lies this far in front of the opening (y < 0).
        finger_tip: How far the fingertips reach past the grasp point (m).
        max_yaw: Optional extra wrist limit (deg): approaches and hops at most this
            far off the base-to-object bearing. None (default) leaves it to the
            capability map; hand-derived tests use it to allow radial approaches only.
        max_approach: Largest angle (deg) of an entry direction from +y.
        fan_step: Angular step (deg) of the entry-direction fan.
    """

    hand_half_width: float = 0.104
    finger_width: float = 0.026
    finger_reach: float = 0.039
    wrist_drop: float = 0.032
    wrist_setback: float = 0.160
    wrist_half_width: float = 0.10
    grasp_below_top: float = 0.025
    margin: float = 0.002
    entry_offset: float = 0.10
    finger_tip: float = 0.007
    max_yaw: float | None = None
    max_approach: float = 80.0
    fan_step: float = 10.0

    def __hash__(self) -> int:
        # The dataclass's own hash (of the field tuple), computed once per instance:
        # every T-graph query keys its caches on the geometry.
        h = self.__dict__.get("_hash")
        if h is None:
            h = self.__dict__["_hash"] = hash(tuple(getattr(self, f.name) for f in fields(self)))
        return h

    def grasp_height(self, height: np.ndarray | float) -> np.ndarray | float:
        """Height of the grasp axis for an object of the given height."""
        return np.maximum(np.asarray(height) - self.grasp_below_top, 0.5 * np.asarray(height))


DEFAULT_GEOMETRY = ArmGeometry()


def in_reach(scene: Scene, robot: int, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> np.ndarray:
    """(N,) bool: objects the robot's side grasp can reach from some direction.

    From the robot's measured capability map (:mod:`dual_retrieval_env.arm.capability`):
    some yaw of the map approaches the object's grasp point straight from the opening.
    """
    return _base_in_reach(scene.base, robot, geometry)


@scene_cache(maxsize=1024)
def _base_in_reach(scene: Scene, robot: int, geometry: ArmGeometry) -> np.ndarray:
    # Keyed by the scene's geometry (every object present), so all its states share it.
    pos = scene.positions
    cmap = capability.for_robot(scene, robot)
    out = cmap.reachable(pos[:, 0] - scene.robots[robot][0], pos[:, 1], grasp_heights(scene, geometry))
    out.flags.writeable = False
    return out


def grasp_heights(scene: Scene, geometry: ArmGeometry) -> np.ndarray:
    """(N,) every object's grasp height (:meth:`ArmGeometry.grasp_height`; cached per geometry)."""
    return _grasp_heights(scene.base, geometry)


@scene_cache(maxsize=1024)
def _grasp_heights(base: Scene, geometry: ArmGeometry) -> np.ndarray:
    out = geometry.grasp_height(base.heights)
    out.flags.writeable = False  # shared through the cache
    return out


@cache
def geometry_kernels() -> ModuleType:
    """The compiled geometry (:mod:`~dual_retrieval_env.tgraph.geometry_kernels`), imported on
    first use: numba takes about 0.5 s to load, and importing the package stays light."""
    from dual_retrieval_env.tgraph import geometry_kernels as compiled

    return compiled


def objects(scene: Scene) -> tuple[np.ndarray, ...]:
    """The objects as the compiled geometry takes them: (positions, radii, heights, present)."""
    return scene.positions, scene.radii, scene.heights, scene.present_mask


def bands(scene: Scene, geometry: ArmGeometry) -> np.ndarray:
    """(9,) the bands' sizes as the compiled sweep takes them: finger width, hand and wrist
    half-widths, wrist setback, wrist drop, finger tip, margin, the shelf's half-width and depth."""
    return _bands(scene.shelf, geometry)


@lru_cache(maxsize=64)
def _bands(shelf, geometry: ArmGeometry) -> np.ndarray:
    g = geometry
    out = np.array(
        [
            g.finger_width,
            g.hand_half_width,
            g.wrist_half_width,
            g.wrist_setback,
            g.wrist_drop,
            g.finger_tip,
            g.margin,
            shelf.width / 2,
            shelf.depth,
        ]
    )
    out.flags.writeable = False  # shared through the cache
    return out


def arm_hits(
    scene: Scene, geometry: ArmGeometry, p, q, skip, carried_r, grasp_z, trim_p, trim_q
) -> tuple[np.ndarray, np.ndarray]:
    """Which present objects the arm touches sweeping each segment p[e]-q[e].

    Three bands (module docs): the fingers and the carried cylinder sweep the whole
    segment, ending ``finger_tip`` past a grasp point (only the cylinder for an
    obstacle below the hand); the hand body, which starts ``finger_reach`` behind the
    grasp point, sweeps the trimmed segment, and only where an obstacle is taller than
    the hand's lowest point; the hanging wrist trails ``wrist_setback`` behind it. Side
    and back walls bound the first two bands on the part of the segment inside the
    shelf. Compiled (:func:`~dual_retrieval_env.tgraph.geometry_kernels.arm_hits`).

    Args:
        scene: The scene (its present objects are the obstacles).
        geometry: Arm geometry.
        p, q: (E, 2) segment ends.
        skip: One or two arrays of (E,) object indices that are not obstacles of their
            edge (the endpoints themselves).
        carried_r: (E,) radius of the carried cylinder.
        grasp_z: (E,) grasp height.
        trim_p, trim_q: (E,) how far the grasp point stops short of p and of q
            (non-zero at the grasped end).

    Returns:
        ``(hits, walls)``: hits (E, N) bool over all object indices (absent objects
        never hit), walls (E,) bool, True when the bands stay off the walls.
    """
    e = len(p)
    hits, walls = np.empty((e, scene.n_objects), dtype=bool), np.empty(e, dtype=bool)
    ends = np.full((2, e), -1, dtype=np.int64)
    ends[: len(skip)] = skip
    segments = (np.ascontiguousarray(a, dtype=float) for a in (p, q, carried_r, grasp_z, trim_p, trim_q))
    p, q, carried_r, grasp_z, trim_p, trim_q = segments
    geometry_kernels().arm_hits(
        p, q, ends, carried_r, grasp_z, trim_p, trim_q, objects(scene), bands(scene, geometry), hits, walls
    )
    return hits, walls


def bearings(scene: Scene, robot: int, objs: np.ndarray) -> np.ndarray:
    """(len(objs), 2) the robot's base-to-object vectors."""
    return scene.positions[objs] - np.asarray(scene.robots[robot], dtype=float)


def within_yaw(heading: np.ndarray, bearing: np.ndarray, max_yaw: float) -> np.ndarray:
    """The one wrist-yaw limit test: ``heading`` at most ``max_yaw`` deg off ``bearing``.

    Both are 2-D vectors on the last axis (any length, broadcast over the others);
    a zero vector fails unless the other is zero too.
    """
    dot = np.einsum("...k,...k->...", heading, bearing)
    norms = np.linalg.norm(heading, axis=-1) * np.linalg.norm(bearing, axis=-1)
    return dot >= np.cos(np.deg2rad(max_yaw)) * np.maximum(norms, 1e-12)


def yaw_dev(scene: Scene, robot: int, angles: np.ndarray, objs: np.ndarray) -> np.ndarray:
    """(len(objs), F) angle between each direction and the robot's base-to-object bearing
    (in [0, pi]; compiled, :func:`~dual_retrieval_env.tgraph.geometry_kernels.yaw_dev`)."""
    out = np.empty((len(objs), len(angles)))
    geometry_kernels().yaw_dev(bearings(scene, robot, objs), np.ascontiguousarray(angles, dtype=float), out)
    return out

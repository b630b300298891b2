"""Traversability graph (T-graph) and object rearrangement planning (ORP).

Pure geometry: numpy and networkx, no simulator. The T-graph (Nam et al.) has one
node per object, relocated objects included (their spots become free waypoints),
plus one node per robot at its entry point in front of the opening. An edge (i, j)
means the end-effector, carrying an object, can move along the segment i-j without
touching any other present object or the shelf walls. A robot's relocation plan is
the path from its node to the target through the fewest present objects (ties to the
shortest Euclidean length); access means a path whose inner nodes are all vacated.

The corridor surrogate
----------------------
The corridor stands in for the real arm, so its width depends on what sweeps at each
height. The numbers in :class:`ArmGeometry` were measured from the collision meshes
of ``franka_panda`` in ``pybullet_data`` (vertex bounds of ``meshes/collision/*.obj``,
in each link's frame):

* ``hand.obj`` spans y in [-0.104, 0.100] along the finger axis, x in +-0.032 and
  z in [-0.026, 0.066]. With a horizontal side grasp the finger axis is horizontal,
  so the hand sweeps a band 2 x 0.104 m wide and 0.063 m tall at the grasp height.
* The hand's lowest point is 0.032 m below the grasp axis (hand.obj x) and its back
  end 0.131 m behind the grasp point (0.105 - (-0.026)).
* The grasp point (``panda_grasptarget``) is 0.105 m ahead of the hand frame and the
  fingertips 0.112 m, so the fingers end 7 mm past the object's axis: no clearance
  to the back wall is needed beyond the object's own radius.

Facts measured with the motion layer (``robots.py``; bases at z = -0.5): joint 6's
limit makes the wrist and forearm (links 5-6, about 0.13 m across) hang up to
0.15 m below a horizontal hand, behind it; grasps deeper than ~0.15 m into the shelf
need a grasp height of at least 0.15 m (else the wrist meets the floor); a side
grasp works from 0.40 to about 0.86 m from the base, and success falls with the
angle between the approach and the base-to-object bearing (92 % at 15 deg, 82 % at
30 deg, 54 % at 45 deg), so the surrogate allows 30 deg.

Three bands sweep each segment:

* the fingers and the carried cylinder, the whole segment: half-width carried
  radius + finger thickness (only the radius for an obstacle below the hand);
* the hand body, from ``finger_reach`` behind the grasp point back to the start:
  half-width 0.104 m, for obstacles taller than the hand's lowest point (shorter
  ones pass under the hand);
* the hanging wrist, from ``wrist_setback`` behind the grasp point back: half-width
  ``wrist_half_width``, for every obstacle (it hangs lower than any object top).

The carried object on edge (i, j) is one of its endpoints, so the edge takes the
larger endpoint radius and the lower endpoint grasp height (conservative, and it
keeps the graph independent of which object is carried, so it is built once per
scene). Vacated nodes keep their former object's size for this rule, which makes
relocating an object never remove an edge. Side and back walls bound the bands on
the part of the segment inside the shelf. A robot picks only objects between
``reach_min`` and ``reach`` from its base, and an object whose grasp height is
below ``min_grasp_z`` only within ``low_grasp_depth`` of the opening.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import networkx as nx
import numpy as np

from dual_retrieval_env.scene import Scene

#: Path cost of one present object; lengths (m) only break ties between equal counts.
OBJECT_COST = 1000.0


@dataclass(frozen=True)
class ArmGeometry:
    """Panda dimensions used by the corridor surrogate (metres, see module docs).

    Attributes:
        hand_half_width: Half the hand's extent along the finger axis (hand.obj y).
        finger_width: A finger's thickness beside the grasped object (finger.obj y).
        finger_reach: Distance from the grasp point back to the hand body
            (0.105 grasp target - 0.066 hand.obj z max); only fingers sweep there.
        wrist_drop: Lowest point of the hand below the grasp axis (hand.obj x).
        wrist_setback: Distance behind the grasp point where the hanging wrist and
            forearm begin (the hand's back end).
        wrist_half_width: Half-width of the wrist and forearm (links 5-6).
        grasp_below_top: The grasp axis sits this far below an object's top.
        min_grasp_z: Lowest grasp height that works deep in the shelf.
        low_grasp_depth: Lower grasps work only this close to the opening (m).
        margin: Safety margin added to every clearance.
        entry_offset: The robot node lies this far in front of the opening (y < 0).
        reach_min: Smallest horizontal distance from a base for a side grasp.
        reach: Largest horizontal distance from a base at which a side grasp works.
        max_yaw: Largest angle (deg) between the approach direction and the
            base-to-object bearing that the arm's wrist can take.
        max_approach: Largest angle (deg) of an entry direction from +y.
        fan_step: Angular step (deg) of the entry-direction fan.
    """

    hand_half_width: float = 0.104
    finger_width: float = 0.021
    finger_reach: float = 0.039
    wrist_drop: float = 0.032
    wrist_setback: float = 0.131
    wrist_half_width: float = 0.065
    grasp_below_top: float = 0.025
    min_grasp_z: float = 0.15
    low_grasp_depth: float = 0.15
    margin: float = 0.005
    entry_offset: float = 0.10
    reach_min: float = 0.40
    reach: float = 0.86
    max_yaw: float = 30.0
    max_approach: float = 60.0
    fan_step: float = 10.0

    def grasp_height(self, height: np.ndarray | float) -> np.ndarray | float:
        """Height of the grasp axis for an object of the given height."""
        return np.maximum(np.asarray(height) - self.grasp_below_top, 0.5 * np.asarray(height))


DEFAULT_GEOMETRY = ArmGeometry()


def robot_node(scene: Scene, robot: int) -> int:
    """Node id of a robot: robots come after the objects."""
    return scene.n_objects + robot


def entry_points(scene: Scene, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> np.ndarray:
    """(R, 2) entry points of the robots in front of the opening."""
    return np.array([[x, -geometry.entry_offset] for x, _ in scene.robots], dtype=float)


def in_reach(scene: Scene, robot: int, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> np.ndarray:
    """(N,) bool: objects the robot's side grasp can reach (distance and height)."""
    base = np.asarray(scene.robots[robot], dtype=float)
    d = np.linalg.norm(scene.positions - base, axis=1)
    low = geometry.grasp_height(scene.heights) < geometry.min_grasp_z
    shallow = scene.positions[:, 1] <= geometry.low_grasp_depth
    return (d >= geometry.reach_min) & (d <= geometry.reach) & (~low | shallow)


def _clamped_sq_distances(p, q, c, ranges) -> list[np.ndarray]:
    """Squared (E, K) distances from c[k] to sub-segments of the lines p[e]-q[e].

    Each (lo, hi) in ``ranges`` gives per-edge parameter bounds (0 = p, 1 = q);
    the projection is computed once and clamped per range.
    """
    d = q - p
    dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-12)[:, None]
    w = c[None, :, :] - p[:, None, :]
    wd = np.einsum("ekj,ej->ek", w, d)
    ww = np.einsum("ekj,ekj->ek", w, w)
    t = wd / dd
    out = []
    for lo, hi in ranges:
        tc = np.minimum(np.maximum(t, lo[:, None]), hi[:, None])  # np.clip is slower here
        out.append(ww - 2.0 * tc * wd + tc * tc * dd)
    return out


def _wall_clear(scene: Scene, p: np.ndarray, q: np.ndarray, half: np.ndarray | float) -> np.ndarray:
    """(E,) bool: a band of half-width ``half`` along p-q stays off the walls."""
    d = q - p
    norm = np.maximum(np.linalg.norm(d, axis=1), 1e-12)
    half_x, half_y = half * np.abs(d[:, 1]) / norm, half * np.abs(d[:, 0]) / norm
    # Only the part inside the shelf (y >= 0) meets the walls; clip the segment there.
    dy = np.where(np.abs(d[:, 1]) > 1e-12, d[:, 1], 1e-12)
    t0 = np.clip(-p[:, 1] / dy, 0.0, 1.0)
    p_in = np.where((p[:, 1] < 0)[:, None], p + t0[:, None] * d, p)
    q_in = np.where((q[:, 1] < 0)[:, None], p + t0[:, None] * d, q)
    hw, depth = scene.shelf.width / 2, scene.shelf.depth
    ok = np.ones(len(p), dtype=bool)
    for pt in (p_in, q_in):
        ok &= (pt[:, 0] - half_x >= -hw) & (pt[:, 0] + half_x <= hw) & (pt[:, 1] + half_y <= depth)
    return ok


def _trim_params(p: np.ndarray, q: np.ndarray, trim_p: np.ndarray, trim_q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Parameters (lo, hi) of segment p-q shortened by trim_p and trim_q at its ends.

    A segment shorter than both trims shrinks to its middle point.
    """
    length = np.maximum(np.linalg.norm(q - p, axis=1), 1e-12)
    a, b = trim_p / length, 1.0 - trim_q / length
    mid = 0.5 * (a + b)
    return np.where(a < b, a, mid), np.where(a < b, b, mid)


def _arm_clear(scene: Scene, g: ArmGeometry, p, q, skip, carried_r, grasp_z, trim_p, trim_q) -> np.ndarray:
    """(E,) bool: the arm sweeping p-q touches no present obstacle and no wall.

    Two bands: the fingers and the carried cylinder sweep the whole segment; the
    hand body, which starts ``finger_reach`` behind the grasp point, sweeps the
    trimmed segment, and only where an obstacle is taller than the hand's lowest
    point.
    """
    lo, hi = _trim_params(p, q, trim_p, trim_q)
    # The wrist trails the grasp point by wrist_setback at whichever end is grasped.
    wlo, whi = _trim_params(p, q, np.where(trim_p > 0, g.wrist_setback, 0.0), np.where(trim_q > 0, g.wrist_setback, 0.0))
    d = q - p
    hp, hq = p + lo[:, None] * d, p + hi[:, None] * d
    # Both bands against the walls in one vectorised call.
    e = len(p)
    half = np.concatenate([carried_r + g.finger_width + g.margin, np.full(e, g.hand_half_width + g.margin)])
    clear = _wall_clear(scene, np.vstack([p, hp]), np.vstack([q, hq]), half)
    walls = clear[:e] & clear[e:]
    present = np.flatnonzero(scene.present_mask)
    c, rk, hk = scene.positions[present], scene.radii[present], scene.heights[present]
    ones = np.ones(len(p))
    full, hand, wrist = _clamped_sq_distances(p, q, c, [(0 * ones, ones), (lo, hi), (wlo, whi)])
    tall = hk[None, :] >= (grasp_z - g.wrist_drop - g.margin)[:, None]
    fingers = carried_r[:, None] + np.where(tall, g.finger_width, 0.0) + g.margin + rk[None, :]
    hit = full < fingers * fingers
    hit |= tall & (hand < (g.hand_half_width + g.margin + rk[None, :]) ** 2)
    hit |= wrist < (g.wrist_half_width + g.margin + rk[None, :]) ** 2
    for col in skip:  # the endpoints themselves are not obstacles
        hit &= present[None, :] != col[:, None]
    return ~hit.any(axis=1) & walls


def _object_edges(scene: Scene, g: ArmGeometry):
    """Valid object-object edges (i, j) and their lengths."""
    n = scene.n_objects
    i, j = np.triu_indices(n, k=1)
    pos, r = scene.positions, scene.radii
    gz = g.grasp_height(scene.heights)
    p, q = pos[i], pos[j]
    reach = np.full(len(i), g.finger_reach)
    ok = _arm_clear(scene, g, p, q, (i, j), np.maximum(r[i], r[j]), np.minimum(gz[i], gz[j]), reach, reach)
    return i[ok], j[ok], np.linalg.norm(q - p, axis=1)[ok]


def _fan(scene: Scene, g: ArmGeometry, objs: np.ndarray):
    """Entry corridors of the fan into each of ``objs``: (angles, entries, back, clear).

    The corridors depend only on the object and the direction, so they are tested
    once for all robots. Shapes: angles (F,), entries (len(objs), F, 2), back and
    clear (len(objs), F).
    """
    fan = np.deg2rad(np.arange(-g.max_approach, g.max_approach + 1e-9, g.fan_step))
    pos = scene.positions
    oi, th = np.repeat(objs, len(fan)), np.tile(fan, len(objs))
    back = (pos[oi, 1] + g.entry_offset) / np.cos(th)
    entry = pos[oi] - back[:, None] * np.stack([np.sin(th), np.cos(th)], axis=1)
    # Only directions some robot's wrist can take are worth a corridor test.
    usable = np.zeros(len(oi), dtype=bool)
    for r in range(scene.num_robots):
        usable |= (_yaw_dev(scene, r, fan, objs) <= np.deg2rad(g.max_yaw)).ravel()
    k = np.flatnonzero(usable)
    clear = np.zeros(len(oi), dtype=bool)
    if len(k):
        trim = (np.zeros(len(k)), np.full(len(k), g.finger_reach))
        gz = g.grasp_height(scene.heights)
        o = oi[k]
        clear[k] = _arm_clear(scene, g, entry[k], pos[o], (o,), scene.radii[o], gz[o], *trim)
    shape = (len(objs), len(fan))
    return fan, entry.reshape(*shape, 2), back.reshape(shape), clear.reshape(shape)


def _yaw_dev(scene: Scene, robot: int, fan: np.ndarray, objs: np.ndarray) -> np.ndarray:
    """(len(objs), F) angle between each fan direction and the robot's bearing."""
    base = np.asarray(scene.robots[robot], dtype=float)
    pos = scene.positions[objs]
    bearing = np.arctan2(pos[:, 0] - base[0], pos[:, 1] - base[1])
    return np.abs(np.angle(np.exp(1j * (fan[None, :] - bearing[:, None]))))


def _robot_edges(scene: Scene, g: ArmGeometry):
    """Valid robot-object edges with the entry point of the chosen approach.

    The hand may enter the opening along any direction of a fan (VFH-like); a
    robot may use a direction within ``max_yaw`` of its base-to-object bearing,
    and keeps the clear one closest to that bearing.
    """
    n = scene.n_objects
    objs = np.arange(n)
    fan, entry, back, clear = _fan(scene, g, objs)
    out_i, out_j, out_len, out_entry = [], [], [], []
    for r in range(scene.num_robots):
        dev = _yaw_dev(scene, r, fan, objs)
        ok = clear & (dev <= np.deg2rad(g.max_yaw))
        hit = np.flatnonzero(ok.any(axis=1))
        best = np.where(ok, dev, np.inf).argmin(axis=1)[hit]
        out_i.extend(hit.tolist())
        out_j.extend([n + r] * len(hit))
        out_len.extend(back[hit, best].tolist())
        out_entry.extend(entry[hit, best])
    return out_i, out_j, out_len, out_entry


@lru_cache(maxsize=512)
def _build_cached(scene: Scene, geometry: ArmGeometry) -> nx.Graph:
    present = scene.present_mask
    cost = np.concatenate([present.astype(float), np.zeros(scene.num_robots)])
    graph = nx.Graph()
    for k in range(scene.n_objects):
        graph.add_node(k, kind="object", present=bool(present[k]))
    for r in range(scene.num_robots):
        graph.add_node(robot_node(scene, r), kind="robot", robot=r)
    # Splitting each node's cost over its two incident edges makes an undirected
    # path's weight = OBJECT_COST * (inner present objects + 1/2 target) + length.
    i, j, length = _object_edges(scene, geometry)
    w = OBJECT_COST * 0.5 * (cost[i] + cost[j]) + length
    graph.add_edges_from(
        (int(a), int(b), {"length": float(ln), "weight": float(wt)}) for a, b, ln, wt in zip(i, j, length, w)
    )
    for a, b, ln, entry in zip(*_robot_edges(scene, geometry)):
        graph.add_edge(int(a), int(b), length=ln, weight=OBJECT_COST * 0.5 * cost[a] + ln, entry=entry)
    return graph


def build(scene: Scene, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> nx.Graph:
    """Build the T-graph of a scene (cached per scene and geometry).

    Returns:
        An undirected graph: object nodes ``0..N-1`` (attribute ``present``), robot
        nodes ``N + r`` (attribute ``robot``); edges carry ``length`` (m) and
        ``weight`` (the ORP cost); robot edges also ``entry`` (the chosen entry
        point outside the opening).
        Do not mutate it: it is shared through the cache.
    """
    return _build_cached(scene, geometry)


def _robot_view(scene: Scene, robot: int, geometry: ArmGeometry) -> nx.Graph:
    """The T-graph as robot ``robot`` sees it: its own node, pickable objects only."""
    graph = build(scene, geometry)
    reach = in_reach(scene, robot, geometry)
    drop = {robot_node(scene, r) for r in range(scene.num_robots) if r != robot}
    # Present objects out of reach cannot be picked, so they cannot be on its path.
    drop |= {k for k in scene.present if not reach[k]}
    view = nx.restricted_view(graph, drop, [])
    failed = [(robot_node(scene, robot), o) for r, o in scene.failed if r == robot]
    if failed:  # the paper invalidates the robot-object edge of a failed motion
        view = nx.restricted_view(view, [], [e for e in failed if view.has_edge(*e)])
    return view


def relocation_plan(scene: Scene, robot: int, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> list[int]:
    """The robot's relocation plan O_R: present objects to relocate, target last.

    Returns:
        Object indices in path order, ending with the target; ``[]`` when the target
        is already out or the robot has no path to it.
    """
    if not scene.target_present:
        return []
    view = _robot_view(scene, robot, geometry)
    src = robot_node(scene, robot)
    if scene.target not in view:
        return []
    try:
        path = nx.dijkstra_path(view, src, scene.target, weight="weight")
    except nx.NetworkXNoPath:
        return []
    present = scene.present
    return [k for k in path[1:] if k in present]


def plans(scene: Scene, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> list[list[int]]:
    """Every robot's relocation plan, robot 0 first."""
    return [relocation_plan(scene, r, geometry) for r in range(scene.num_robots)]


def _vacated_component(scene: Scene, robot: int, geometry: ArmGeometry) -> tuple[nx.Graph, set[int]]:
    view = _robot_view(scene, robot, geometry)
    src = robot_node(scene, robot)
    free = nx.subgraph_view(view, filter_node=lambda k: k == src or k in scene.removed)
    return view, nx.node_connected_component(free, src)


def accessible(scene: Scene, robot: int, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> set[int]:
    """Present objects the robot can pick now.

    An object is accessible when a path from the robot's node reaches it whose inner
    nodes are all vacated waypoints, it is within reach, and (robot, object) has not
    failed in motion planning.
    """
    view, reached = _vacated_component(scene, robot, geometry)
    present = scene.present
    out = {k for u in reached for k in view.neighbors(u) if k in present}
    return {k for k in out if (robot, k) not in scene.failed}


def access_path(
    scene: Scene, robot: int, obj: int, geometry: ArmGeometry = DEFAULT_GEOMETRY
) -> np.ndarray | None:
    """Waypoints (K, 2) from the robot's entry point to ``obj`` through vacated spots.

    The shortest such path; the motion layer approaches along its last segment.
    None when ``obj`` is not accessible to ``robot``.
    """
    if obj not in accessible(scene, robot, geometry):
        return None
    view, reached = _vacated_component(scene, robot, geometry)
    sub = view.subgraph(reached | {obj})
    path = nx.dijkstra_path(sub, robot_node(scene, robot), obj, weight="length")
    entry = view.edges[path[0], path[1]]["entry"]
    return np.vstack([entry, scene.positions[path[1:]]])


def approach_points(
    scene: Scene, robot: int, obj: int, geometry: ArmGeometry = DEFAULT_GEOMETRY
) -> list[np.ndarray]:
    """Points the hand may approach ``obj`` from, best first (empty if not accessible).

    Every clear last hop: the entry directions straight from the robot's node and
    the vacated spots it can be approached from, ordered by how far the approach
    turns the wrist from the base-to-object bearing (the arm's success rate falls
    with that angle). The motion layer tries them in order, so a grasp that fails
    along one clear corridor can succeed along another.
    """
    path = access_path(scene, robot, obj, geometry)
    if path is None:
        return []
    view, reached = _vacated_component(scene, robot, geometry)
    src = robot_node(scene, robot)
    candidates = [path[-2]]
    if view.has_edge(src, obj):  # every clear entry of the fan, not only the chosen one
        fan, entry, _, clear = _fan(scene, geometry, np.array([obj]))
        ok = clear[0] & (_yaw_dev(scene, robot, fan, np.array([obj]))[0] <= np.deg2rad(geometry.max_yaw))
        candidates += list(entry[0][ok])
    candidates += [scene.positions[u] for u in sorted(view.neighbors(obj)) if u != src and u in reached]
    points: list[np.ndarray] = []
    for c in candidates:
        if not any(np.allclose(c, p) for p in points):
            points.append(np.asarray(c, dtype=float))
    # The wrist copes worst with approaches far off the base-to-object bearing.
    base, target = np.asarray(scene.robots[robot], dtype=float), scene.positions[obj]
    return sorted(points, key=lambda p: _yaw_deviation(p, target, base))


def _yaw_deviation(frm: np.ndarray, obj: np.ndarray, base: np.ndarray) -> float:
    """Angle (rad) between approaching ``obj`` from ``frm`` and the base's bearing."""
    d, b = obj - frm, obj - base
    cos = float(d @ b) / max(float(np.linalg.norm(d) * np.linalg.norm(b)), 1e-12)
    return float(np.arccos(np.clip(cos, -1.0, 1.0)))

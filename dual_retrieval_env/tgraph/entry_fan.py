"""The entry fan: corridors into each object along a fan of directions, and the arm at their ends.

Pure geometry (numpy), used by :mod:`dual_retrieval_env.tgraph`. The hand may come in
through the opening along any direction within ``max_approach`` of +y (VFH-like):
:func:`fan` sweeps each direction's corridor into each object once for all robots
(:func:`dual_retrieval_env.tgraph.corridor.arm_hits`), keeps the directions a robot's
capability map lets it come in along, and poses the robot's forearm at the grasp
(:func:`grasp_hits`), which no corridor band can follow (:mod:`dual_retrieval_env.arm.footprint`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dual_retrieval_env.arm import capability, footprint
from dual_retrieval_env.tgraph import corridor
from dual_retrieval_env.tgraph.corridor import ArmGeometry
from dual_retrieval_env.world.scene import Scene

__all__ = ["Fan", "fan", "grasp_hits"]


@dataclass(frozen=True)
class Fan:
    """Entry corridors into objects along a fan of directions (see :func:`fan`).

    Attributes:
        angles: (F,) directions (rad from +y).
        entries: (O, F, 2) entry points in front of the opening.
        back: (O, F) length of each corridor (m).
        by_robot: (R, O, F) which robots can come in along the direction (their
            capability maps); ``usable`` is whether any can.
        walls: (O, F) the corridor stays off the walls (False where not usable).
        hits: (O, F, N) objects the corridor touches.
        grasp_hits: (R, O, F, N) objects each robot's forearm and wrist touch while
            its hand holds the grasp at the end of the corridor (:func:`grasp_hits`;
            False where the robot cannot come in along the direction).
    """

    angles: np.ndarray
    entries: np.ndarray
    back: np.ndarray
    by_robot: np.ndarray
    walls: np.ndarray
    hits: np.ndarray
    grasp_hits: np.ndarray

    def robot_hits(self, robot: int) -> np.ndarray:
        """(O, F, N) what blocks robot ``robot`` along each corridor: the corridor's
        hits and its own arm's at the grasp."""
        return self.hits | self.grasp_hits[robot]

    def clear(self, robot: int, obj: int | slice = slice(None)) -> np.ndarray:
        """(O, F), or (F,) for one ``obj``: the strict rule's entries for ``robot``: it
        can come in along the direction, off the walls, and nothing present blocks it
        (:meth:`robot_hits`)."""
        blocked = (self.hits[obj] | self.grasp_hits[robot, obj]).any(axis=-1)
        return self.by_robot[robot, obj] & self.walls[obj] & ~blocked

    @property
    def usable(self) -> np.ndarray:
        """(O, F) some robot can come in along the direction."""
        return self.by_robot.any(axis=0)


def fan(scene: Scene, geometry: ArmGeometry, objs: np.ndarray, clear_only: bool = False) -> Fan:
    """Entry corridors of the fan of directions into each of ``objs``.

    The hand may enter the opening along any direction within ``max_approach`` of
    +y (VFH-like). The corridors depend only on the object and the direction, so
    they are tested once for all robots; only directions some robot can come in
    along (its capability map) are tested.

    Args:
        clear_only: Pose the forearm (``grasp_hits``) only where the corridor itself
            touches nothing: :meth:`Fan.clear` is unchanged, but elsewhere the
            ``grasp_hits`` are left False (so blocker counts are not). The sampler's
            trivial-draw test needs only :meth:`Fan.clear`.
    """
    angles = np.deg2rad(np.arange(-geometry.max_approach, geometry.max_approach + 1e-9, geometry.fan_step))
    pos = scene.positions
    oi, th = np.repeat(objs, len(angles)), np.tile(angles, len(objs))
    back = (pos[oi, 1] + geometry.entry_offset) / np.cos(th)
    entry = pos[oi] - back[:, None] * np.stack([np.sin(th), np.cos(th)], axis=1)
    by_robot = np.array([corridor.approach_ok(scene, r, objs, angles, geometry) for r in range(scene.num_robots)])
    if geometry.max_yaw is not None:
        heading = np.stack([np.sin(angles), np.cos(angles)], axis=1)  # (F, 2)
        by_robot &= np.array(
            [
                corridor.within_yaw(
                    heading[None, :, :], corridor.bearings(scene, r, objs)[:, None, :], geometry.max_yaw
                )
                for r in range(scene.num_robots)
            ]
        )
    usable = by_robot.any(axis=0).ravel()
    k = np.flatnonzero(usable)
    walls = np.zeros(len(oi), dtype=bool)
    hits = np.zeros((len(oi), scene.n_objects), dtype=bool)
    if len(k):
        trim = (np.zeros(len(k)), np.full(len(k), geometry.finger_reach))
        gz = geometry.grasp_height(scene.heights)
        o = oi[k]
        hits[k], walls[k] = corridor.arm_hits(scene, geometry, entry[k], pos[o], (o,), scene.radii[o], gz[o], *trim)
    shape = (len(objs), len(angles))
    walls = walls.reshape(shape)
    held = np.zeros((scene.num_robots, *shape, scene.n_objects), dtype=bool)
    posable = walls & ~hits.reshape(*shape, scene.n_objects).any(axis=-1) if clear_only else walls
    for r in range(scene.num_robots):
        oi, fi = np.nonzero(by_robot[r] & posable)  # pose only where the robot may come in
        held[r, oi, fi] = grasp_hits(scene, r, np.asarray(objs)[oi], angles[fi], geometry)
    return Fan(
        angles,
        entry.reshape(*shape, 2),
        back.reshape(shape),
        by_robot,
        walls,
        hits.reshape(*shape, scene.n_objects),
        held,
    )


def grasp_hits(scene: Scene, robot: int, objs: np.ndarray, angles: np.ndarray, geometry: ArmGeometry) -> np.ndarray:
    """(K, N) bool: objects the robot's forearm and wrist touch when it grasps ``objs[k]`` along ``angles[k]``.

    The capability map's measured posture of the grasp's cell puts surface samples of
    the forearm, wrist and flange around the grasp point
    (:func:`~dual_retrieval_env.arm.footprint.arm_points`), and an object is touched when a
    sample lies inside its cylinder (grown by ``margin``). The object grasped is never
    its own obstacle. The map was measured without side walls, so a sample inside the
    shelf's depth and beyond a side wall (less ``margin``) touches the wall: that grasp
    gets every object as a hit, i.e. it cannot be cleared. Angles are rad from +y (as
    the fan's). A grasp whose cell has no posture touches nothing.

    Only the samples of a link whose bounding circle and lowest point can reach an
    object (or a wall) are posed and tested (:meth:`footprint.Turned.link_bounds`): the
    others provably lie outside, so the answer is that of testing every sample.
    """
    o = np.asarray(objs, dtype=int)
    hit = np.zeros((len(o), scene.n_objects), dtype=bool)
    if not len(o):
        return hit
    pos, gz = scene.positions[o], geometry.grasp_height(scene.heights[o])
    cmap = capability.for_robot(scene, robot)
    fp = footprint.turned(cmap, pos[:, 0] - scene.robots[robot][0], pos[:, 1], gz, np.rad2deg(angles))
    g = fp.grasps
    origin = (pos[g, 0], pos[g, 1], gz[g])
    cx, cy, radius, low = fp.link_bounds()  # (G, L)
    cx, cy, low = cx + origin[0][:, None], cy + origin[1][:, None], low + origin[2][:, None]
    side = scene.shelf.width / 2 - geometry.margin
    wall = np.zeros(len(o), dtype=bool)
    grow = scene.radii + geometry.margin
    centres, tops = scene.positions, scene.heights + geometry.margin
    near = (
        (cx[..., None] - centres[:, 0]) ** 2 + (cy[..., None] - centres[:, 1]) ** 2 < (radius[..., None] + grow) ** 2
    ) & (low[..., None] < tops)  # (G, L, N): some sample of the link may lie inside the object
    near[np.arange(len(g)), :, o[g]] = False
    # Links that may reach past a side wall, inside the shelf's depth.
    gl, ll = np.nonzero((cy + radius > 0.0) & (np.abs(cx) + radius > side))
    if len(gl):
        x, y, _ = fp.link_axes(gl, ll, [a[gl] for a in origin])
        wall[g[gl[((y > 0.0) & (np.abs(x) > side)).any(axis=1)]]] = True
    k, link, n = np.nonzero(near)
    if len(k):
        rows, inverse = np.unique(k * footprint.LINKS + link, return_inverse=True)
        gk = rows // footprint.LINKS  # each link of a grasp is posed once, for all its objects
        x, y, z = fp.link_axes(gk, rows % footprint.LINKS, [a[gk] for a in origin])
        x, y, z = x[inverse], y[inverse], z[inverse]
        d2 = (x - centres[n, 0, None]) ** 2 + (y - centres[n, 1, None]) ** 2
        inside = ((d2 < grow[n, None] ** 2) & (z < tops[n, None])).any(axis=1)
        hit[g[k[inside]], n[inside]] = True
    hit[wall] = True
    return hit & scene.present_mask  # an absent object touches nothing

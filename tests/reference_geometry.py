"""The T-graph's geometry in numpy: the reference its compiled kernels are tested against.

The computations the kernels replaced, as they were, on whole arrays:

* :func:`lookup` and :func:`cells`: a capability map's lookups
  (:func:`dual_retrieval_env.arm.capability_kernel.lookup`, ``cells``);
* :func:`arm_hits`: the corridor bands swept along segments
  (:func:`dual_retrieval_env.tgraph.geometry_kernels.arm_hits`);
* :func:`grasp_hits`: the forearm's samples at grasps
  (:func:`dual_retrieval_env.tgraph.geometry_kernels.grasp_hits`);
* :func:`fan`: the entry fan (:func:`dual_retrieval_env.tgraph.geometry_kernels.fan`);
* :func:`hop_table`: the hops a wrist can hold
  (:func:`dual_retrieval_env.tgraph.geometry_kernels.hop_table`);
* :func:`yaw_dev`: directions' angles from a bearing
  (:func:`dual_retrieval_env.tgraph.geometry_kernels.yaw_dev`).
"""

from __future__ import annotations

import numpy as np

from dual_retrieval_env.arm import capability, footprint, kinematics
from dual_retrieval_env.arm.capability import MAJORITY, Z_TOLERANCE, CapabilityMap
from dual_retrieval_env.tgraph import corridor
from dual_retrieval_env.tgraph.corridor import ArmGeometry
from dual_retrieval_env.tgraph.entry_fan import Fan
from dual_retrieval_env.world.scene import Scene


def _index(axis: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest-cell index along a uniform axis, and whether ``v`` lies on the grid."""
    i = np.rint((v - axis[0]) / (axis[1] - axis[0])).astype(int)
    return np.clip(i, 0, len(axis) - 1), (i >= 0) & (i < len(axis))


def _yaw_index(cmap: CapabilityMap, yaw_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest yaw cell of angles wrapped to [-180, 180) deg, and whether it is on the grid."""
    return _index(cmap.yaw, (yaw_deg + 180.0) % 360.0 - 180.0)


def _z_cell(cmap: CapabilityMap, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index of the measured height nearest ``z``, and whether it is within ``Z_TOLERANCE``."""
    z = np.asarray(z, dtype=float)
    k = np.abs(z[..., None] - cmap.z).argmin(axis=-1)
    return k, (z >= cmap.z[0] - Z_TOLERANCE) & (z <= cmap.z[-1] + Z_TOLERANCE)


def _fractional(cmap: CapabilityMap, dx: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fractional grid indices of (dx, y), rounded to 6 decimals."""
    fx = np.round((dx - cmap.dx[0]) / (cmap.dx[1] - cmap.dx[0]), 6)
    fy = np.round((y - cmap.y[0]) / (cmap.y[1] - cmap.y[0]), 6)
    return fx, fy


def _neighbour(index: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """A float grid index clipped to the grid as int, and whether it lies on the grid."""
    return np.clip(index, 0, size - 1).astype(int), (index >= 0) & (index < size)


def _corners(cmap: CapabilityMap, dx: np.ndarray, y: np.ndarray):
    """The four grid cells around each (dx, y) point, as (i, j, on_grid) index arrays."""
    fx, fy = _fractional(cmap, dx, y)
    xs = [_neighbour(ix, len(cmap.dx)) for ix in (np.floor(fx), np.ceil(fx))]
    ys = [_neighbour(iy, len(cmap.y)) for iy in (np.floor(fy), np.ceil(fy))]
    for i, in_x in xs:
        for j, in_y in ys:
            yield i, j, in_x & in_y


def _majority(grid: np.ndarray) -> np.ndarray:
    """(X + 1, Y + 1, Z, T) bool: the four-corner vote of every grid square reaches ``MAJORITY``."""
    pad = np.zeros((grid.shape[0] + 2, grid.shape[1] + 2) + grid.shape[2:], dtype=np.int8)
    pad[1:-1, 1:-1] = grid
    return (pad[:-1, :-1] + pad[:-1, 1:] + pad[1:, :-1] + pad[1:, 1:]) >= MAJORITY


def lookup(cmap: CapabilityMap, name: str, dx, y, z, yaw_deg) -> np.ndarray:
    """Majority of the four cells around (dx, y) of grid ``name``, at the nearest height and yaw cell."""
    grid = getattr(cmap, name)
    dx, y, z, yaw = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (dx, y, z, yaw_deg)))
    t, in_t = _yaw_index(cmap, yaw)
    k, in_z = _z_cell(cmap, z)
    fx, fy = _fractional(cmap, dx, y)
    x0, y0 = np.floor(fx), np.floor(fy)
    nx, ny = len(cmap.dx), len(cmap.y)
    inside = (x0 >= -1) & (x0 <= nx - 1) & (y0 >= -1) & (y0 <= ny - 1)
    i = np.clip(x0, -1, nx - 1).astype(int) + 1
    j = np.clip(y0, -1, ny - 1).astype(int) + 1
    out = np.asarray(inside & _majority(grid)[i, j, k, t])
    on_line = (fx == x0) | (fy == y0)
    if on_line.any():
        kl, tl = k[on_line], t[on_line]
        votes = sum(ok & grid[a, b, kl, tl] for a, b, ok in _corners(cmap, dx[on_line], y[on_line]))
        out[on_line] = votes >= MAJORITY
    return in_t & in_z & out


def cells(cmap: CapabilityMap, dx, y, z, yaw_deg) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The nearest cell of each query (flat index), whether it lies on the x, y and yaw grid, its yaw index."""
    i, in_x = _index(cmap.dx, np.asarray(dx, dtype=float))
    j, in_y = _index(cmap.y, np.asarray(y, dtype=float))
    t, in_t = _yaw_index(cmap, np.asarray(yaw_deg, dtype=float))
    k, _ = _z_cell(cmap, z)
    return np.ravel_multi_index((i, j, k, t), cmap.pose.shape), in_x & in_y & in_t, t


def _segment_frames(p: np.ndarray, q: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each point c[k] in each segment's frame: (along (E, K) m from p, |across| (E, K) m, length (E,))."""
    d = q - p
    length = np.maximum(np.linalg.norm(d, axis=1), 1e-12)
    unit = d / length[:, None]
    w = c[None, :, :] - p[:, None, :]
    along = np.einsum("ekj,ej->ek", w, unit)
    across = np.abs(w[..., 0] * unit[:, None, 1] - w[..., 1] * unit[:, None, 0])
    return along, across, length


def _box_hits(along, across, start, end, half, rad) -> np.ndarray:
    """(E, K) bool: circles of radius ``rad`` meet the flat-ended band [start, end] x [-half, half]."""
    ex = np.maximum(np.maximum(start[:, None] - along, along - end[:, None]), 0.0)
    ey = np.maximum(across - half, 0.0)
    return ex * ex + ey * ey < rad * rad


def _wall_clear(scene: Scene, p: np.ndarray, q: np.ndarray, half: np.ndarray | float) -> np.ndarray:
    """(E,) bool: a band of half-width ``half`` along p-q stays off the walls."""
    d = q - p
    norm = np.maximum(np.linalg.norm(d, axis=1), 1e-12)
    half_x, half_y = half * np.abs(d[:, 1]) / norm, half * np.abs(d[:, 0]) / norm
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
    """Parameters (lo, hi) of segment p-q shortened by trim_p and trim_q at its ends."""
    length = np.maximum(np.linalg.norm(q - p, axis=1), 1e-12)
    a, b = trim_p / length, 1.0 - trim_q / length
    mid = 0.5 * (a + b)
    return np.where(a < b, a, mid), np.where(a < b, b, mid)


def arm_hits(
    scene: Scene, geometry: ArmGeometry, p, q, skip, carried_r, grasp_z, trim_p, trim_q
) -> tuple[np.ndarray, np.ndarray]:
    """Which present objects the arm touches sweeping each segment p[e]-q[e], and the walls."""
    lo, hi = _trim_params(p, q, trim_p, trim_q)
    setback = geometry.wrist_setback
    wlo, whi = _trim_params(p, q, np.where(trim_p > 0, setback, 0.0), np.where(trim_q > 0, setback, 0.0))
    d = q - p
    hp, hq = p + lo[:, None] * d, p + hi[:, None] * d
    e = len(p)
    margin = geometry.margin
    half = np.concatenate([carried_r + geometry.finger_width + margin, np.full(e, geometry.hand_half_width + margin)])
    clear = _wall_clear(scene, np.vstack([p, hp]), np.vstack([q, hq]), half)
    walls = clear[:e] & clear[e:]
    present = np.flatnonzero(scene.present_mask)
    c, rk, hk = scene.positions[present], scene.radii[present], scene.heights[present]
    along, across, length = _segment_frames(p, q, c)
    tall = hk[None, :] >= (grasp_z - geometry.wrist_drop - margin)[:, None]
    tip = np.where(trim_q > 0, geometry.finger_tip, 0.0)
    tip_p = np.where(trim_p > 0, geometry.finger_tip, 0.0)
    fingers = carried_r[:, None] + np.where(tall, geometry.finger_width, 0.0)
    clearance = margin + rk[None, :]
    hit = _box_hits(along, across, -tip_p, length + tip, fingers, clearance)
    hit |= tall & _box_hits(along, across, lo * length, hi * length, geometry.hand_half_width, clearance)
    hit |= _box_hits(along, across, wlo * length, whi * length, geometry.wrist_half_width, clearance)
    for col in skip:
        hit &= present[None, :] != col[:, None]
    hits = np.zeros((e, scene.n_objects), dtype=bool)
    hits[:, present] = hit
    return hits, walls


def _posed(fp: footprint.Turned, rel: tuple, g, origin) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stored offsets ``rel`` of grasps ``g`` turned to their yaws, plus ``origin``."""
    rx, ry, rz = (a.astype(float) for a in rel)
    c, s = fp.cos[g][:, None], fp.sin[g][:, None]
    out = [c * rx - s * ry, s * rx + c * ry, rz]
    for a, o in zip(out, origin):
        a += np.asarray(o, dtype=float)[:, None]
    return out[0], out[1], out[2]


def _link_axes(fp: footprint.Turned, g: np.ndarray, link: np.ndarray, origin) -> tuple[np.ndarray, ...]:
    """(len(g), per-link samples) per axis: link ``link[m]``'s samples of grasp ``g[m]``."""
    rows = fp.rows[g] * footprint.LINKS + link
    n = kinematics.POINTS_PER_LINK
    return _posed(fp, tuple(a.reshape(-1, n)[rows] for a in fp.store.points), g, origin)


def _link_bounds(fp: footprint.Turned) -> tuple[np.ndarray, ...]:
    """(G, LINKS) each: every link's bounding circle turned, with ``BOUND_SLACK``, and its lowest z."""
    b = fp.store.bounds[fp.rows]
    c, s = fp.cos[:, None], fp.sin[:, None]
    cx, cy = b[..., 0], b[..., 1]
    return c * cx - s * cy, s * cx + c * cy, b[..., 2] + footprint.BOUND_SLACK, b[..., 3]


def grasp_hits(scene: Scene, robot: int, objs: np.ndarray, angles: np.ndarray, geometry: ArmGeometry) -> np.ndarray:
    """(K, N) bool: objects the robot's forearm and wrist touch when it grasps ``objs[k]`` along ``angles[k]``."""
    o = np.asarray(objs, dtype=int)
    hit = np.zeros((len(o), scene.n_objects), dtype=bool)
    if not len(o):
        return hit
    pos, gz = scene.positions[o], geometry.grasp_height(scene.heights[o])
    cmap = capability.for_robot(scene, robot)
    fp = footprint.turned(cmap, pos[:, 0] - scene.robots[robot][0], pos[:, 1], gz, np.rad2deg(angles))
    g = fp.grasps
    origin = (pos[g, 0], pos[g, 1], gz[g])
    cx, cy, radius, low = _link_bounds(fp)
    cx, cy, low = cx + origin[0][:, None], cy + origin[1][:, None], low + origin[2][:, None]
    side = scene.shelf.width / 2 - geometry.margin
    wall = np.zeros(len(o), dtype=bool)
    grow = scene.radii + geometry.margin
    centres, tops = scene.positions, scene.heights + geometry.margin
    near = (
        (cx[..., None] - centres[:, 0]) ** 2 + (cy[..., None] - centres[:, 1]) ** 2 < (radius[..., None] + grow) ** 2
    ) & (low[..., None] < tops)
    near[np.arange(len(g)), :, o[g]] = False
    gl, ll = np.nonzero((cy + radius > 0.0) & (np.abs(cx) + radius > side))
    if len(gl):
        x, y, _ = _link_axes(fp, gl, ll, [a[gl] for a in origin])
        wall[g[gl[((y > 0.0) & (np.abs(x) > side)).any(axis=1)]]] = True
    k, link, n = np.nonzero(near)
    if len(k):
        rows, inverse = np.unique(k * footprint.LINKS + link, return_inverse=True)
        gk = rows // footprint.LINKS
        x, y, z = _link_axes(fp, gk, rows % footprint.LINKS, [a[gk] for a in origin])
        x, y, z = x[inverse], y[inverse], z[inverse]
        d2 = (x - centres[n, 0, None]) ** 2 + (y - centres[n, 1, None]) ** 2
        inside = ((d2 < grow[n, None] ** 2) & (z < tops[n, None])).any(axis=1)
        hit[g[k[inside]], n[inside]] = True
    hit[wall] = True
    return hit & scene.present_mask


def approach_ok(scene: Scene, robot: int, objs: np.ndarray, angles: np.ndarray, geometry: ArmGeometry) -> np.ndarray:
    """(len(objs), F) bool: the robot can come straight in along each direction (rad from +y)."""
    cmap = capability.for_robot(scene, robot)
    pos = scene.positions[objs]
    gz = geometry.grasp_height(scene.heights[objs])
    dx = (pos[:, 0] - scene.robots[robot][0])[:, None]
    return lookup(cmap, "approach", dx, pos[:, 1][:, None], gz[:, None], np.rad2deg(angles)[None, :])


def fan(scene: Scene, geometry: ArmGeometry, objs: np.ndarray, clear_only: bool = False) -> Fan:
    """Entry corridors of the fan of directions into each of ``objs``, on whole arrays."""
    angles = np.deg2rad(np.arange(-geometry.max_approach, geometry.max_approach + 1e-9, geometry.fan_step))
    pos = scene.positions
    oi, th = np.repeat(objs, len(angles)), np.tile(angles, len(objs))
    back = (pos[oi, 1] + geometry.entry_offset) / np.cos(th)
    entry = pos[oi] - back[:, None] * np.stack([np.sin(th), np.cos(th)], axis=1)
    by_robot = np.array([approach_ok(scene, r, objs, angles, geometry) for r in range(scene.num_robots)])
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
        hits[k], walls[k] = arm_hits(scene, geometry, entry[k], pos[o], (o,), scene.radii[o], gz[o], *trim)
    shape = (len(objs), len(angles))
    walls = walls.reshape(shape)
    held = np.zeros((scene.num_robots, *shape, scene.n_objects), dtype=bool)
    posable = walls & ~hits.reshape(*shape, scene.n_objects).any(axis=-1) if clear_only else walls
    for r in range(scene.num_robots):
        oi, fi = np.nonzero(by_robot[r] & posable)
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


def hop_table(scene: Scene, robot: int, geometry: ArmGeometry) -> np.ndarray:
    """(N, N) bool: the hand can hold hop u -> v's yaw at u, half-way and at v."""
    pos = scene.positions
    gz = geometry.grasp_height(scene.heights)
    layout = capability.layout_key(scene, robot)
    cmap = capability.for_layout(layout)
    base = (layout.base_x, layout.mount.base_y)
    d = pos[None, :, :] - pos[:, None, :]  # d[u, v] = pos[v] - pos[u]
    yaw = np.rad2deg(np.arctan2(d[..., 0], d[..., 1]))
    z = np.broadcast_to(gz[None, :], yaw.shape)
    ok = np.ones(yaw.shape, dtype=bool)
    for s in (0.0, 0.5, 1.0):
        pt = pos[:, None, :] + s * d
        ok &= lookup(cmap, "pose", pt[..., 0] - base[0], pt[..., 1], z, yaw)
    if geometry.max_yaw is not None:
        bearing = pos - np.asarray(base, dtype=float)
        ok &= corridor.within_yaw(d, bearing[None, :, :], geometry.max_yaw)
        ok &= corridor.within_yaw(d, bearing[:, None, :], geometry.max_yaw)
    return ok


def yaw_dev(scene: Scene, robot: int, angles: np.ndarray, objs: np.ndarray) -> np.ndarray:
    """(len(objs), F) angle between each direction and the robot's base-to-object bearing."""
    vec = corridor.bearings(scene, robot, objs)
    bearing = np.arctan2(vec[:, 0], vec[:, 1])
    return np.abs(np.angle(np.exp(1j * (angles[None, :] - bearing[:, None]))))
